"""`rig bench mavlink`: what MAVLink 2 signing costs (rig/mavlink/trust.py), measured.

    rig bench mavlink [--duration 20]

1. per frame, in a hot loop on this machine: packing a SET_POSITION_TARGET_LOCAL_NED and an
   ODOMETRY unsigned and signed, and the trust gate admitting them without and with a key
   (the receive side's extra cost is one SHA-256 over the frame);
2. a real-time step_mpc over MAVLink, signed and unsigned, alternating (signed, unsigned,
   signed, unsigned) so that the machine's drift falls on both: state -> actuator latency
   p50/p99, fc and companion %CPU, per condition the median of its runs.
The machine is shared: read the ratios of the side-by-side runs, not the absolute numbers.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from rig.bench import REPO_ROOT, _print, _write  # rig.mavlink may use the rest of rig
from rig.fly import fly
from rig.mavlink.px4 import mavlink
from rig.mavlink.trust import TrustGate, sign_outgoing
from rig.profile import load_profile

KEY = bytes(range(32))


def _messages() -> dict[str, Any]:
    sp = mavlink.MAVLink_set_position_target_local_ned_message(
        1, 1, 1, 1, 3135, 0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0)
    odo = mavlink.MAVLink_odometry_message(1, 1, 8, 0, 0, -2, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                           [0.0] * 21, [0.0] * 21, 0, 0, 100)
    return {"setpoint": sp, "odometry": odo}


def _us(fn: Any, n: int) -> float:
    """Median over 5 batches of n calls, microseconds a call."""
    out = []
    for _ in range(5):
        t0 = time.perf_counter_ns()
        for _ in range(n):
            fn()
        out.append((time.perf_counter_ns() - t0) / n / 1e3)
    return statistics.median(out)


def per_frame(n: int = 3000) -> dict[str, float]:
    res: dict[str, float] = {}
    for name, msg in _messages().items():
        plain = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        signed = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        sign_outgoing(signed, KEY, 3)
        res[f"{name}_pack_us"] = _us(lambda m=msg, p=plain: m.pack(p, force_mavlink1=False), n)
        res[f"{name}_pack_signed_us"] = _us(lambda m=msg, p=signed: m.pack(p, force_mavlink1=False), n)
        frame = bytes(msg.pack(plain))
        gate = TrustGate({(1, 191)})
        res[f"{name}_gate_us"] = _us(lambda f=frame, g=gate: g.admit(f), n)
        sgate = TrustGate({(1, 191)}, KEY)
        frames = [bytes(msg.pack(signed)) for _ in range(5 * n)]
        it = iter(frames)
        res[f"{name}_gate_signed_us"] = _us(lambda g=sgate, nxt=it.__next__: g.admit(nxt()), n)
        parser = mavlink.MAVLink(None)
        res[f"{name}_parse_us"] = _us(lambda f=frame, p=parser: p.parse_buffer(f), n)
    return res


def _flight(duration_s: float, signing: bool) -> dict[str, float]:
    prof = load_profile(REPO_ROOT / "profiles" / "step_mpc.yaml",
                        [f"duration_s={duration_s}", "link.mode=mavlink", f"link.signing={str(signing).lower()}"])
    run_dir = Path(tempfile.mkdtemp(prefix="rig-bench-mavlink-"))
    res = fly(prof, run_dir, "realtime", ns=f"bm{int(time.time() * 1000) % 10**7}")
    s = res.summary or {}
    sta = s.get("state_to_actuator_ms", {})
    r = s.get("resources", {})
    return {"p50_ms": sta.get("p50"), "p99_ms": sta.get("p99"),
            "fc_cpu": r.get("fc", {}).get("cpu_mean"), "companion_cpu": r.get("companion", {}).get("cpu_mean"),
            "exit_code": res.exit_code}


def bench_mavlink(duration_s: float = 20.0, rounds: int = 2, out: Path | None = None) -> dict[str, Any]:
    frame = per_frame()
    runs: dict[str, list[dict[str, float]]] = {"signed": [], "unsigned": []}
    for _ in range(rounds):
        for cond in ("signed", "unsigned"):
            runs[cond].append(_flight(duration_s, cond == "signed"))

    def med(cond: str, k: str) -> float:
        vals = [r[k] for r in runs[cond] if r.get(k) is not None]
        return statistics.median(vals) if vals else float("nan")

    keys = ("p50_ms", "p99_ms", "fc_cpu", "companion_cpu")
    flights = {c: {k: med(c, k) for k in keys} for c in runs}
    result = {"per_frame_us": frame, "flights": flights, "runs": runs, "duration_s": duration_s,
              "rounds": rounds}
    rows = []
    for name in _messages():
        rows.append((f"{name}: pack unsigned / signed",
                     f"{frame[f'{name}_pack_us']:.1f} / {frame[f'{name}_pack_signed_us']:.1f} us"))
        rows.append((f"{name}: gate unsigned / signed (pymavlink parse after it)",
                     (f"{frame[f'{name}_gate_us']:.1f} / {frame[f'{name}_gate_signed_us']:.1f} us "
                      f"({frame[f'{name}_parse_us']:.1f} us)")))
    for k, label in (("p50_ms", "state -> actuator p50"), ("p99_ms", "state -> actuator p99"),
                     ("fc_cpu", "fc %CPU"), ("companion_cpu", "companion %CPU")):
        a, b = flights["signed"][k], flights["unsigned"][k]
        rows.append((f"step_mpc over MAVLink, {label}: signed / unsigned",
                     (f"{a:.3f} / {b:.3f} ({a / b:.2f}x)" if not math.isnan(b) and b else f"{a} / {b}")))
    _print(result, rows)
    _write(out, "bench_mavlink.json", result)
    return result
