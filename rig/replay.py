"""Replay a recording: republish it over Zenoh with its timing, or feed it to a controller.

    stats = replay_bus("run.mcap", bus, speed=1.0, topics=None)     # live tools, analysis nodes
    bench = replay_open_loop("run.mcap", profile)                    # a companion on fixed inputs

`replay_bus` sends each message at `t0 + (log_time - first_log_time) / speed` on the
monotonic clock (absolute deadlines, so errors do not accumulate) and reports how far each
send was from its schedule and how well the inter-message intervals were reproduced.

`replay_open_loop` drives the profile's companion controller (e.g. the MPC) with the
recorded odometry at its own Ts on sim time, in one process: the same inputs every run, so
solve time and CPU can be compared across machines, q, formulations or emulation settings.
"""

from __future__ import annotations

import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rig.control.compute import ComputeModel
from rig.cores.companion import make_controller
from rig.errors import RecordingError
from rig.fly import fly
from rig.models import ensure_model
from rig.record import iter_raw, load_recording, read_profile
from rig.scenario import make_reference
from rig.viz.live import FoxgloveBridge
from rig.viz.scene import SceneBuilder, scene_params


@dataclass
class ReplayStats:
    messages: int
    duration_s: float
    send_error_p50_ms: float
    send_error_p99_ms: float
    interval_error_p50_ms: float
    interval_error_p99_ms: float
    loops: int


TOPIC = re.compile(r"^[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*$")
"""A rig topic: key segments under rig/<ns>/, no leading `/`, no wildcard (`*`, `$`)."""

MAX_REPLAY_BYTES = 1 << 30
"""Most payload bytes held in memory for one replay (the schedule is kept whole to loop)."""


def load_schedule(path: str | Path, topics: list[str] | None = None, *,
                  rig_topics: bool = True) -> list[tuple[str, int, bytes]]:
    """Every message to replay, (topic, log time ns, payload), checked: a RecordingError names
    the file and the first topic that cannot be published under rig/<ns>/ (`rig_topics`; a
    Foxglove stream takes any channel name)."""
    path = Path(path)
    msgs, size = [], 0
    for topic, m in iter_raw(path, topics):
        if rig_topics and not TOPIC.match(topic):
            raise RecordingError(f"{path}: topic {topic!r} is not a rig topic (key segments like "
                                 "fc/odometry); choose others with --topics")
        size += len(m.data)
        if size > MAX_REPLAY_BYTES:
            raise RecordingError(f"{path}: more than {MAX_REPLAY_BYTES >> 20} MiB of messages; "
                                 "choose fewer with --topics")
        msgs.append((topic, m.log_time, bytes(m.data)))
    if not msgs:
        raise RecordingError(f"{path}: no messages to replay" + (f" on {', '.join(topics)}" if topics else ""))
    return msgs


def replay_bus(path: str | Path, bus: Any, *, speed: float = 1.0, topics: list[str] | None = None,
               loop: bool = False, max_loops: int = 1000, stop: Any = None,
               schedule: list[tuple[str, int, bytes]] | None = None) -> ReplayStats:
    """Publish the recording on `bus` (a rig.bus.Bus) with its original timing / speed
    (`schedule`: what load_schedule gave, if the caller checked the input first)."""
    if not (math.isfinite(speed) and speed > 0):
        raise RecordingError(f"--speed: expected a number > 0, got {speed!r}")
    msgs = schedule if schedule is not None else load_schedule(path, topics)
    t_first = msgs[0][1]
    # Zenoh's threads take the GIL to deliver samples; by default a thread waits up to 5 ms
    # to get it back, which would show up as whole-period send errors. 0.2 ms keeps the
    # schedule; restored on return.
    old_switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0002)
    try:
        return _replay(msgs, t_first, bus, speed, loop, max_loops, stop)
    finally:
        sys.setswitchinterval(old_switch)


def _replay(msgs: list[tuple[str, int, bytes]], t_first: int, bus: Any, speed: float, loop: bool,
            max_loops: int, stop: Any) -> ReplayStats:
    errors: list[int] = []
    sent_at: list[int] = []
    sched: list[int] = []
    loops = 0
    while True:
        t0 = time.monotonic_ns() + 50_000_000  # 50 ms to settle
        for topic, log_time, data in msgs:
            due = t0 + int((log_time - t_first) / speed)
            while True:
                now = time.monotonic_ns()
                remaining = due - now
                if remaining <= 0:
                    break
                # Sleep until 1.5 ms before, then yield-spin: time.sleep overshoots.
                time.sleep((remaining - 1_500_000) / 1e9 if remaining > 2_000_000 else 0)
            bus.put_raw(topic, data)
            now = time.monotonic_ns()
            errors.append(now - due)
            sent_at.append(now)
            sched.append(due)
            if stop is not None and stop():
                break
        loops += 1
        if not loop or loops >= max_loops or (stop is not None and stop()):
            break
    err = np.abs(np.asarray(errors, dtype=float)) / 1e6
    d_sent = np.diff(np.asarray(sent_at, dtype=float))
    d_sched = np.diff(np.asarray(sched, dtype=float))
    ierr = np.abs(d_sent - d_sched) / 1e6 if len(d_sent) else np.zeros(1)
    return ReplayStats(messages=len(errors), duration_s=(sent_at[-1] - sent_at[0]) / 1e9,
                       send_error_p50_ms=float(np.percentile(err, 50)),
                       send_error_p99_ms=float(np.percentile(err, 99)),
                       interval_error_p50_ms=float(np.percentile(ierr, 50)),
                       interval_error_p99_ms=float(np.percentile(ierr, 99)), loops=loops)


class _FoxgloveSink:
    """`put_raw` for `_replay`: into the Foxglove bridge, stamped with the send time."""

    def __init__(self, bridge: Any) -> None:
        self.bridge = bridge

    def put_raw(self, topic: str, data: bytes) -> None:
        self.bridge.on_raw(topic, data, time.time_ns())


def replay_foxglove(path: str | Path, *, port: int = 8765, speed: float = 1.0,
                    topics: list[str] | None = None, loop: bool = False, max_loops: int = 1000,
                    stop: Any = None, say: Any = None, on_ready: Any = None) -> ReplayStats:
    """Stream a recording to Foxglove (the SDK's WebSocket server on 127.0.0.1:`port`) at its
    recorded timing / `speed`. The rig topics go out as recorded; the 3D scene is rebuilt from
    them, stamped with the send time (so a live viewer's transforms and timeline agree)."""
    if speed <= 0:
        raise RecordingError(f"--speed: expected a number > 0, got {speed:g}")
    p = Path(path)
    msgs = [m for m in load_schedule(p, topics, rig_topics=False) if not m[0].startswith("viz/")]
    prof = read_profile(p)
    fox = prof.get("foxglove", {})
    hz = float(fox.get("scene_hz", 30.0)) or 30.0
    scene = SceneBuilder(scene_params(str(prof.get("vehicle", {}).get("name", ""))), rate_hz=hz)
    bridge = FoxgloveBridge.serve(port, scene, name=f"hitl-rig replay {p.parent.name}")
    try:
        if say is not None:
            say(f"streaming {p} to Foxglove on {bridge.url} (layout docs/foxglove/layout.json)")
        if on_ready is not None:
            on_ready(bridge)
        return _replay(msgs, msgs[0][1], _FoxgloveSink(bridge), speed, loop, max_loops, stop)
    finally:
        bridge.close()


@dataclass
class OpenLoopBench:
    ticks: int
    solve_p50_ms: float
    solve_p99_ms: float
    solve_max_ms: float
    cpu_percent: float  # CPU time of the controller / (ticks * Ts) * 100
    fallbacks: int
    statuses: dict[str, int]


def replay_open_loop(path: str | Path, profile: Any, run_dir: Path | None = None) -> OpenLoopBench:
    """Feed the recorded fc/odometry to the profile's companion controller at its Ts."""
    rec = load_recording(path, topics=["fc/odometry"])
    odom = rec.get("fc/odometry")
    if len(odom) < 10:
        raise RecordingError(f"{path}: no fc/odometry to feed the controller")
    model = ensure_model(profile, fly, say=lambda s: None)
    ctl = make_controller(profile, model, ComputeModel.from_profile(profile, lockstep=False))
    ref = make_reference(profile.scenario, seed=profile.seed, duration_s=profile.duration_s)
    ts_ns = round(profile.nodes.companion.ts_s * 1e9)
    stamps = np.array([m.stamp_ns for m in odom])
    solves, statuses = [], {}
    cpu0 = time.process_time()
    fallbacks = 0
    for t_ns in range(int(stamps[0]), int(stamps[-1]), ts_ns):
        i = int(np.searchsorted(stamps, t_ns, side="right")) - 1
        out = ctl.update(odom[max(0, i)], ref(t_ns / 1e9), t_ns / 1e9)
        solves.append(out.solve_wall_s)
        statuses[out.status] = statuses.get(out.status, 0) + 1
        fallbacks = out.fallbacks
    cpu = time.process_time() - cpu0
    s = np.asarray(solves) * 1e3
    return OpenLoopBench(ticks=len(solves), solve_p50_ms=float(np.percentile(s, 50)),
                         solve_p99_ms=float(np.percentile(s, 99)), solve_max_ms=float(s.max()),
                         cpu_percent=100.0 * cpu / (len(solves) * profile.nodes.companion.ts_s),
                         fallbacks=fallbacks, statuses=statuses)
