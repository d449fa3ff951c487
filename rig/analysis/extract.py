"""From a recording to a `Trace`: the arrays the metrics and the verdict work on.

    rec = load_recording("recordings/<run>/run.mcap")
    tr = trace_from_recording(rec)

Dynamics come from the sim's ground truth (`sim/state`, `sim/payload`) on sim time
(`stamp_ns`); compute and latency from wall times (`sent_ns`, MCAP log time). Resource
samples are kept only while the sim was running (from its first state to its last), so
start-up imports and shutdown do not count in %CPU means.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rig.analysis.trace import Trace
from rig.errors import RecordingError
from rig.messages import ProcessStats
from rig.profile import Profile, profile_from_dict
from rig.record import Recording
from rig.scenario import make_reference


def recorded_profile(rec: Recording) -> Profile:
    """The resolved profile stored in the recording's metadata."""
    data = rec.profile
    if not data:
        raise RecordingError(f"{rec.path}: no profile in the metadata (not a rig recording?)")
    return profile_from_dict(data, source=f"{rec.path} (metadata)")


def _tilt_deg(q: np.ndarray) -> np.ndarray:
    # Angle between body z and world z: cos(tilt) = 1 - 2 (x^2 + y^2).
    c = np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def trace_from_recording(rec: Recording, profile: Profile | None = None) -> Trace:
    prof = profile or recorded_profile(rec)
    states = rec.get("sim/state")
    if not states:
        raise RecordingError(f"{rec.path}: no sim/state messages: nothing to analyze")
    t = np.array([m.stamp_ns for m in states], dtype=float) / 1e9
    pos = np.array([m.position for m in states], dtype=float)
    vel = np.array([m.velocity for m in states], dtype=float)
    q = np.array([m.q for m in states], dtype=float)
    payload = rec.get("sim/payload")
    if payload:
        tp = np.array([m.stamp_ns for m in payload], dtype=float) / 1e9
        sw = np.array([m.swing_n for m in payload], dtype=float)
        swing = np.interp(t, tp, sw)
    else:
        swing = np.zeros_like(t)
    ref_fn = make_reference(prof.scenario, seed=prof.seed, duration_s=prof.duration_s)
    vel_ref = np.array([ref_fn(x) for x in t])
    step = prof.scenario.kind == "step"

    acc = rec.get("fc/acc_setpoint")
    t_acc = np.array([m.stamp_ns for m in acc], dtype=float) / 1e9
    acc_n = np.array([m.acceleration[0] for m in acc], dtype=float)

    stats = rec.get("companion/stats")
    solve = np.array([s.solve_wall_s for s in stats], dtype=float)
    met = np.array([s.deadline_met for s in stats], dtype=bool)
    period = np.array([s.period_s for s in stats[1:]], dtype=float)
    t_tick = np.array([s.stamp_ns for s in stats], dtype=float) / 1e9

    t0_wall = int(rec.log_times["sim/state"][0])
    t1_wall = int(rec.log_times["sim/state"][-1])
    cpu: dict[str, np.ndarray] = {}
    ram: dict[str, np.ndarray] = {}
    rss: dict[str, np.ndarray] = {}
    rt: dict[str, np.ndarray] = {}
    for topic, msgs in rec.topics.items():
        if not topic.startswith("monitor/") or not msgs or not isinstance(msgs[0], ProcessStats):
            continue
        lt = rec.log_times[topic]
        keep = (lt >= t0_wall) & (lt <= t1_wall)
        node = topic.split("/", 1)[1]
        cpu[node] = np.array([m.cpu_percent for m in msgs])[keep]
        ram[node] = np.array([m.ram_percent for m in msgs])[keep]
        rss[node] = np.array([m.rss_bytes for m in msgs], dtype=float)[keep]
        rt[node] = (lt[keep] - t0_wall) / 1e9

    seq: dict[str, np.ndarray] = {}
    lat: dict[str, np.ndarray] = {}
    dur: dict[str, float] = {}
    for topic, msgs in rec.topics.items():
        lt = rec.log_times[topic]
        seq[topic] = np.array([m.seq for m in msgs], dtype=np.int64)
        sent = np.array([m.sent_ns for m in msgs], dtype=np.int64)
        lat[topic] = (lt - sent) / 1e9
        dur[topic] = (lt[-1] - lt[0]) / 1e9 * len(msgs) / max(1, len(msgs) - 1) if len(msgs) > 1 else 0.0

    return Trace(
        t=t, vel_n=vel[:, 0], vel_ref=vel_ref, alt=-pos[:, 2], tilt_deg=_tilt_deg(q), swing_n=swing,
        pos_n=pos[:, 0], pos_e=pos[:, 1],
        t_acc=t_acc, acc_sp_n=acc_n,
        step_time_s=prof.scenario.step_time_s if step else None,
        step_from=0.0 if step else None,
        step_to=prof.scenario.step_velocity_mps if step else None,
        expected_end_s=prof.duration_s,
        solve_s=solve, deadline_met=met, period_s=period, t_tick=t_tick,
        fallbacks=stats[-1].fallbacks if stats else 0,
        ts_s=prof.nodes.companion.ts_s if stats else None,
        cpu_percent=cpu, ram_percent=ram, rss_bytes=rss, resource_t=rt,
        seq=seq, latency_s=lat, topic_duration_s=dur,
    )


def state_to_actuator_latency_s(rec: Recording) -> np.ndarray:
    """Wall time from the sim publishing a state to the fc publishing the motors for it."""
    states = rec.get("sim/state")
    acts = rec.get("fc/actuators")
    if not states or not acts:
        return np.zeros(0)
    sent = {m.seq: m.sent_ns for m in states}
    out = [a.sent_ns - sent[a.state_seq] for a in acts if a.state_seq in sent]
    return np.asarray(out, dtype=float) / 1e9


def _clean(x: Any) -> Any:
    """JSON-safe: NaN/inf -> None, numpy -> python."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


clean_json = _clean
