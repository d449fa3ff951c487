"""The payload's damping, measured: the cable (default), the thesis's joint damping, a hook.

    python benchmarks/payload_damping.py            # ~1 min on 2 cores (lockstep)

Each case flies profiles/length_probe.yaml in lockstep with instant compute: hover, a North
acceleration pulse (the kick), then a zero acceleration setpoint (the frame force-driven, the
attitude loop holding it level), for `--duration` s. The swing's envelope growth rate is a
least-squares line through ln(half-cycle amplitude) (rig/analysis/metrics.growth_rate):

- small amplitude (linear): the half cycles between `--floor-deg` (0.3 deg: below it the
  vehicle's own jitter, from the other sensors' noise, sets a floor) and `--small-deg`
  (5 deg), after a kick of 2-5 deg (pulse 0.3 m/s^2 for 0.5 s);
- averaged over the way to the limit cycle: the half cycles above the floor from 6 s to 60 s
  after a 1 m/s^2 kick (the docs' earlier "+0.024 1/s" was this fit on the joint-damped
  payload);
- the limit cycle's amplitude: the mean half-cycle amplitude over the last 10 s.

Also the PID velocity step (profiles/step_pid.yaml, lockstep) on each payload: the swing's
damping ratio from the log decrement after the step (rig/analysis/metrics.swing_metrics).
Prints a Markdown table; docs/thesis.md quotes one run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rig.analysis.extract import trace_from_recording
from rig.analysis.metrics import find_extrema
from rig.analysis.verdict import verdict
from rig.fly import fly
from rig.profile import load_profile
from rig.record import load_recording

PAYLOADS = {
    "cable: air drag 0.012 N s/m (default)": [],
    "joint damping 0.003 N m s (step_mpc_joint_damped)": ["payload.damping_nms=0.003",
                                                           "payload.drag_ns_m=0"],
    "no damping": ["payload.drag_ns_m=0"],
    "cable, hook 2 cm below the CoM": ["payload.hook_below_m=0.02"],
    "joint damping, hook 2 cm below the CoM": ["payload.damping_nms=0.003", "payload.drag_ns_m=0",
                                               "payload.hook_below_m=0.02"],
}
KICKS = {"small": ["scenario.pulse_mps2=0.3"], "large": ["scenario.pulse_mps2=1.0"]}


def envelope(sets: list[str], out: Path, duration: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(half-cycle times after the kick, amplitudes in deg, kick end time) of a free swing."""
    prof = load_profile(REPO / "profiles" / "length_probe.yaml",
                        [f"duration_s={duration}", "noise.swing_rad=0", *sets])
    tr = trace_from_recording(load_recording(fly(prof, out, "lockstep", analyze=False,
                                                 compute_delay=False).mcap))
    t0 = prof.scenario.step_time_s + prof.scenario.pulse_s
    sel = tr.t >= t0
    ext = find_extrema(tr.t[sel], np.degrees(tr.swing_n[sel]), 0.02)
    tm, amp = ext.half_amplitudes()
    return tm - t0, amp, t0


def rate(tm: np.ndarray, amp: np.ndarray, keep: np.ndarray) -> float:
    return float(np.polyfit(tm[keep], np.log(amp[keep]), 1)[0]) if keep.sum() >= 3 else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=90.0, help="s of each kick flight")
    ap.add_argument("--small-deg", type=float, default=5.0)
    ap.add_argument("--floor-deg", type=float, default=0.3)
    args = ap.parse_args()
    print("| payload | small kick: amplitude, rate in 0.3-5 deg | large kick: amplitude 6 s -> "
          "60 s after it, rate over it | limit cycle | PID step: swing damping ratio, settles |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="payload_damping_") as tmp:
        d = Path(tmp)
        for k, (name, sets) in enumerate(PAYLOADS.items()):
            tm, amp, _ = envelope(sets + KICKS["small"], d / f"s{k}", args.duration)
            small = rate(tm, amp, (amp < args.small_deg) & (amp > args.floor_deg))
            a0 = amp[0] if amp.size else float("nan")
            tl, al, _ = envelope(sets + KICKS["large"], d / f"l{k}", args.duration)
            late = (tl >= 6.0) & (tl <= 60.0)
            over = rate(tl, al, late & (al > args.floor_deg))
            tail = al[tl >= tl[-1] - 10.0] if al.size else al
            lc = f"{tail.mean():.1f} deg" if over > 0 and tail.size else "decays"
            pid = load_profile(REPO / "profiles" / "step_pid.yaml", sets)
            rec = fly(pid, d / f"p{k}", "lockstep", analyze=False, compute_delay=False).mcap
            v = verdict(trace_from_recording(load_recording(rec)))
            sw = v.swing
            zeta = "-" if sw.damping_ratio is None else f"{sw.damping_ratio:.3f}"
            sst = "never" if sw.settling_time_s is None else f"{sw.settling_time_s:.1f} s"
            a6 = al[late][0] if late.any() else float("nan")
            a60 = al[late][-1] if late.any() else float("nan")
            print(f"| {name} | {a0:.1f} deg, {small:+.3f} 1/s | {a6:.1f} -> {a60:.1f} deg, "
                  f"{over:+.3f} 1/s | {lc} | {zeta} ({v.label}), {sst} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
