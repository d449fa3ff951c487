"""The summary of a run: metrics, verdict, resources, delivery; `summary.json` and a table.

    s = analyze_recording("recordings/<run>")        # a dict, JSON-ready
    print(format_summary(s))

Used by `rig up` at the end of every run and by `rig analyze` on any recording (also a
recovered one).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from rig.analysis.extract import clean_json, recorded_profile, state_to_actuator_latency_s, trace_from_recording
from rig.analysis.runtime_metrics import compute_metrics, resource_metrics, topic_metrics
from rig.analysis.verdict import verdict, verdict_matches
from rig.mavlink.summary import link_summary
from rig.profile import Profile
from rig.record import Recording, load_recording

EXIT_OK, EXIT_VERDICT = 0, 1


def _pct_ms(x: np.ndarray, q: float) -> float | None:
    return float(np.percentile(x, q) * 1e3) if x.size else None


def analyze_recording(path: str | Path, profile: Profile | None = None) -> dict[str, Any]:
    rec = load_recording(path)
    return summarize(rec, profile)


def summarize(rec: Recording, profile: Profile | None = None) -> dict[str, Any]:
    prof = profile or recorded_profile(rec)
    tr = trace_from_recording(rec, prof)
    cm = compute_metrics(tr.solve_s, tr.deadline_met, tr.period_s, tr.ts_s)
    v = verdict(tr, compute=cm, flyaway_m=prof.expect.flyaway_m)
    res = resource_metrics(tr.cpu_percent, tr.ram_percent, tr.rss_bytes)
    topics = topic_metrics(tr.seq, tr.latency_s, tr.topic_duration_s)
    s2a = state_to_actuator_latency_s(rec)
    clock = rec.get("sim/clock")
    events = [{"t_s": e.stamp_ns / 1e9, "node": e.node, "kind": e.kind, "detail": e.detail}
              for topic, msgs in rec.topics.items() if topic.endswith("/event") for e in msgs]
    status = rec.get("fc/status")
    stats = rec.get("companion/stats")
    expected = prof.expect.verdict
    ok = verdict_matches(v.label, expected, crashed=v.lost)
    summary = {
        "recording": str(rec.path),
        "profile": prof.name,
        "controller": prof.nodes.companion.controller,
        "ts_s": prof.nodes.companion.ts_s,
        "sim_time_s": tr.duration_s,
        "realtime_factor": clock[-1].realtime_factor if clock else None,
        "verdict": v.label,
        "verdict_reasons": v.reasons,
        "expected_verdict": expected,
        "verdict_as_expected": ok,
        "crashed": v.crashed,
        "lost": v.lost,
        "step": dataclasses.asdict(v.step) if v.step else None,
        "swing": dataclasses.asdict(v.swing) if v.swing else None,
        "compute": dataclasses.asdict(cm),
        "fallbacks": tr.fallbacks,
        "controller_overruns": stats[-1].overruns if stats else 0,
        "resources": {k: dataclasses.asdict(r) for k, r in res.items()},
        "topics": {k: dataclasses.asdict(t) for k, t in topics.items()},
        "state_to_actuator_ms": {"p50": _pct_ms(s2a, 50), "p99": _pct_ms(s2a, 99),
                                 "max": float(s2a.max() * 1e3) if s2a.size else None,
                                 "n": int(s2a.size)},
        "fc": {"rejected_setpoints": status[-1].rejected_setpoints if status else 0,
               "bad_messages": status[-1].bad_messages if status else 0,
               "failsafe_seen": any(s.failsafe for s in status),
               "modes": sorted({s.nav_state for s in status})},
        "events": events,
        "undecodable": rec.undecodable,
        "quarantined": rec.quarantined,
        "bad_input": bad_input(rec),
        "link": link_summary(rec),
        "metadata": {k: v for k, v in rec.metadata.items() if k != "profile"},
    }
    return clean_json(summary)


def bad_input(rec: Recording) -> dict[str, Any]:
    """Bad messages dropped, per node and key: the nodes' last `bad_input` events, the
    recorder's count (metadata) and its quarantine channels."""
    out: dict[str, Any] = {}
    for topic, msgs in rec.topics.items():
        if topic.endswith("/event"):
            for e in msgs:
                if e.kind == "bad_input":
                    try:
                        out[e.node] = json.loads(e.detail)
                    except ValueError:
                        out[e.node] = e.detail
    md = rec.metadata.get("bad_input")
    if md:
        out["recorder"] = {k: (int(v) if str(v).isdigit() else v) for k, v in md.items()}
    return out


def _f(x: Any, fmt: str = ".2f", unit: str = "") -> str:
    return "-" if x is None else f"{x:{fmt}}{unit}"


def format_summary(s: dict[str, Any]) -> str:
    lines = [f"== {s['profile']} ({s['controller']}, Ts {s['ts_s'] * 1e3:.0f} ms): "
             f"verdict {s['verdict'].upper()}"
             + ("" if s["verdict_as_expected"] in (True, None) else f"  (expected {s['expected_verdict']})")]
    lines += [f"   {r}" for r in s["verdict_reasons"]]
    st, sw = s.get("step"), s.get("swing")
    if st:
        lines.append(f"step        rise {_f(st['rise_time_s'], '.2f', ' s')}  overshoot "
                     f"{_f(st['overshoot_pct'], '.1f', ' %')}  settling {_f(st['settling_time_s'], '.2f', ' s')}"
                     f"  rms error after settling {_f(st.get('rms_error_after_settling'), '.3f', ' m/s')}")
    if sw:
        lines.append(f"payload     peak {_f(sw['peak_deg'], '.2f', ' deg')}  rms {_f(sw['rms_deg'], '.2f', ' deg')}"
                     f"  settling(<1 deg) {_f(sw['settling_time_s'], '.2f', ' s')}  damping ratio "
                     f"{_f(sw['damping_ratio'], '.3f')}  log-dec {_f(sw['log_decrement'], '.3f')}"
                     f"  before the step {_f(sw.get('residual_deg'), '.2f', ' deg')}")
    c = s["compute"]
    if c["n_ticks"]:
        lines.append(f"controller  {c['n_ticks']} ticks  solve p50 {_f(c['solve_p50_ms'], '.3f', ' ms')}  p99 "
                     f"{_f(c['solve_p99_ms'], '.3f', ' ms')}  max {_f(c['solve_max_ms'], '.3f', ' ms')}  "
                     f"deadline misses {c['deadline_misses']}  fallbacks {s['fallbacks']}  "
                     f"period p99 {_f(c['period_p99_ms'], '.2f', ' ms')}")
    lines.append(f"sim         {s['sim_time_s']:.2f} s  real-time factor {_f(s['realtime_factor'], '.4f')}  "
                 f"state->actuator p50 {_f(s['state_to_actuator_ms']['p50'], '.3f', ' ms')} p99 "
                 f"{_f(s['state_to_actuator_ms']['p99'], '.3f', ' ms')}")
    lines.append("node        %CPU mean  %CPU max  %RAM max  RSS max")
    for node, r in sorted(s["resources"].items()):
        lines.append(f"  {node:10s} {_f(r['cpu_mean'], '8.1f')}  {_f(r['cpu_max'], '8.1f')}  "
                     f"{_f(r['ram_max_percent'], '8.3f')}  {_f(r['rss_max_mb'], '6.1f', ' MB')}")
    lines.append("topic                   count   rate Hz  gaps  latency p50/p99 ms")
    for topic, t in sorted(s["topics"].items()):
        if topic.endswith("/heartbeat") or topic == "ctl":
            continue
        lines.append(f"  {topic:20s} {t['count']:6d}  {_f(t['rate_hz'], '8.1f')}  {t['gaps']:4d}  "
                     f"{_f(t['latency_p50_ms'], '.3f')} / {_f(t['latency_p99_ms'], '.3f')}")
    fc = s["fc"]
    lines.append(f"fc          modes {', '.join(fc['modes'])}  failsafe {'yes' if fc['failsafe_seen'] else 'no'}"
                 f"  rejected setpoints {fc['rejected_setpoints']}  bad messages {fc['bad_messages']}")
    link = s.get("link") or {}
    if link.get("mode", "zenoh") != "zenoh":
        lines.append(f"link        {link.get('mode')} " + "; ".join(link.get("reasons", [])))
    if s.get("bad_input"):
        total = sum(sum(v.values()) if isinstance(v, dict) and all(isinstance(x, int) for x in v.values())
                    else 0 for node in s["bad_input"].values() if isinstance(node, dict) for v in [node])
        lines.append(f"bad input  dropped and counted: {json.dumps(s['bad_input'])[:300]}"
                     + (f" (total {total})" if total else ""))
    for e in s["events"][:10]:
        lines.append(f"  event t={e['t_s']:.2f} s {e['node']}: {e['kind']} {e['detail']}")
    return "\n".join(lines)


def write_plots(rec: Path | Recording, out_dir: Path) -> list[Path]:
    """The run's PNG plots, from a recording's path or an already loaded recording."""
    from rig.analysis.plots import plot_run  # noqa: PLC0415 - matplotlib only when asked

    if not isinstance(rec, Recording):
        rec = load_recording(rec)
    return plot_run(trace_from_recording(rec), out_dir)


def analyze_path(path: Path, plots: bool = False, as_json: bool = False) -> int:
    s = analyze_recording(path)
    run_dir = path if path.is_dir() else path.parent
    rec_path = path / "run.mcap" if path.is_dir() else path
    (run_dir / "summary.json").write_text(json.dumps(s, indent=2))
    if plots:
        for p in write_plots(rec_path, run_dir / "plots"):
            print(f"plot: {p}")
    print(json.dumps(s, indent=2) if as_json else format_summary(s))
    return EXIT_OK if s["verdict_as_expected"] else EXIT_VERDICT
