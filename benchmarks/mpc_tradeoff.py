"""Rise time against swing RMS: a family of MPC tunings and a family of PID velocity gains.

    python benchmarks/mpc_tradeoff.py        # ~6 min on 2 cores (lockstep, instant compute)
    python benchmarks/mpc_tradeoff.py --train-seeds 7 --seeds 1

The tuning bars ask the MPC for both a rise time within 1.5x the PID's and a swing RMS (10 s
after the step) within 0.5x. Where they cannot both hold, the trade-off says more than one
point: each controller family traces a curve in the (rise time, swing RMS) plane, and one
controller dominates where its curve lies below the other's.

- MPC: profiles/step_mpc.yaml with w_velocity in `--w-velocity` (the other weights as
  shipped, or as `--mpc-set KEY=VALUE` under nodes.companion.mpc sets them), on DMDc q = 50
  models from each training seed (profiles/train_pid.yaml, lockstep).
- PID: profiles/step_pid.yaml with PX4's MPC_XY_VEL_P_ACC in `--vel-p` (MPC_XY_VEL_I_ACC and
  MPC_XY_VEL_D_ACC scaled with it, so the loop's shape stays PX4's).

Every flight: lockstep, `--no-compute-delay` (the dynamics only), on each flight seed. Prints
the table (mean over the flights, and the range) and writes docs/mpc_pid_tradeoff.png. The
shipped PNG: `--train-seeds 7 8 --seeds 1 2 --w-velocity 1.5 2.5 3.5 5 8 --vel-p 0.9 1.2 1.8
2.4 3.0 --mpc-set w_input_rate=15` (the shipped 3.75 at input rate 10 lies on that curve:
rise 1.46-1.49 s, RMS 1.59-1.61 deg).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import rig.cores.fc as fc_core
from rig.analysis.extract import trace_from_recording
from rig.analysis.verdict import Verdict, verdict
from rig.fly import fly as fly_profile
from rig.profile import load_profile
from rig.record import load_recording
from rig.sysid.workflow import identify

_FC_PARAMS = fc_core.fc_params


def fly(name: str, sets: list[str], out: Path, vel_p_scale: float = 1.0) -> Verdict:
    """One lockstep flight; vel_p_scale multiplies the fc's horizontal velocity PID gains."""
    def params(prof):  # type: ignore[no-untyped-def]  # a script's helper
        p = _FC_PARAMS(prof)
        return dataclasses.replace(p, xy_vel_p=p.xy_vel_p * vel_p_scale, xy_vel_i=p.xy_vel_i * vel_p_scale,
                                   xy_vel_d=p.xy_vel_d * vel_p_scale)

    fc_core.fc_params = params  # the benchmark's only way in: the gains are not profile keys
    try:
        rec = fly_profile(load_profile(REPO / "profiles" / f"{name}.yaml", sets), out, "lockstep",
                          analyze=False, compute_delay=False).mcap
    finally:
        fc_core.fc_params = _FC_PARAMS
    tr = trace_from_recording(load_recording(rec))
    return verdict(dataclasses.replace(tr, deadline_met=np.ones_like(tr.deadline_met)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train-seeds", type=int, nargs="+", default=[7, 8, 9, 10])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--w-velocity", type=float, nargs="+", default=[1.5, 2.0, 2.5, 3.0, 3.5, 4.5, 6.0, 9.0])
    ap.add_argument("--vel-p", type=float, nargs="+", default=[0.6, 0.9, 1.2, 1.8, 2.4, 3.0],
                    help="MPC_XY_VEL_P_ACC values (PX4 default 1.8)")
    ap.add_argument("--mpc-set", action="append", default=[], metavar="KEY=VALUE",
                    help="another MPC weight for every MPC flight (key under nodes.companion.mpc)")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "mpc_pid_tradeoff.png")
    args = ap.parse_args()
    rows: list[tuple[str, float, list[float], list[float], list[str]]] = []
    with tempfile.TemporaryDirectory(prefix="mpc_tradeoff_") as tmp:
        d = Path(tmp)
        models = []
        for ts in args.train_seeds:
            rec = fly_profile(load_profile(REPO / "profiles" / "train_pid.yaml", [f"seed={ts}"]),
                              d / f"train{ts}", "lockstep", analyze=False, compute_delay=False).mcap
            models.append(d / f"model{ts}.npz")
            identify([rec], method="dmdc", q=50, p=None, ts_s=0.03, out=models[-1], plot=False)
        for kp in args.vel_p:
            vs = [fly("step_pid", [f"seed={s}"], d / f"pid{kp}_{s}", kp / 1.8) for s in args.seeds]
            rows.append(("PID", kp, [v.step.rise_time_s for v in vs], [v.swing.rms_deg for v in vs],
                         [v.label for v in vs]))
            print(f"  PID MPC_XY_VEL_P_ACC {kp}: {rows[-1][2]} {rows[-1][3]}", file=sys.stderr, flush=True)
        for wv in args.w_velocity:
            vs = [fly("step_mpc", [f"seed={s}", f"nodes.companion.mpc.model={m}",
                                   f"nodes.companion.mpc.w_velocity={wv}",
                                   *(f"nodes.companion.mpc.{x}" for x in args.mpc_set)], d / f"mpc{wv}_{k}_{s}")
                  for k, m in enumerate(models) for s in args.seeds]
            rows.append(("MPC", wv, [v.step.rise_time_s for v in vs], [v.swing.rms_deg for v in vs],
                         [v.label for v in vs]))
            print(f"  MPC w_velocity {wv}: rise {np.mean(rows[-1][2]):.2f} rms {np.mean(rows[-1][3]):.2f}",
                  file=sys.stderr, flush=True)
    print("| controller | gain | rise time (s) | swing RMS, 10 s after the step (deg) | verdicts |")
    print("|---|---|---|---|---|")
    for ctl, g, rise, rms, labels in rows:
        name = "MPC_XY_VEL_P_ACC" if ctl == "PID" else "w_velocity"
        verdicts = ", ".join(f"{labels.count(k)} {k}" for k in ("stable", "marginal", "unstable") if labels.count(k))
        print(f"| {ctl} | {name} {g:g} | {np.mean(rise):.2f} ({min(rise):.2f}-{max(rise):.2f}) "
              f"| {np.mean(rms):.2f} ({min(rms):.2f}-{max(rms):.2f}) | {verdicts} |")
    plot(rows, args.out)
    print(f"\nwrote {args.out}")
    return 0


def plot(rows: list, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for ctl, color, fmt in (("PID", "tab:red", "s-"), ("MPC", "tab:blue", "o-")):
        pts = [(np.mean(r), np.mean(s), g, min(r), max(r), min(s), max(s)) for c, g, r, s, _ in rows if c == ctl]
        pts.sort()
        x, y = [p[0] for p in pts], [p[1] for p in pts]
        ax.plot(x, y, fmt, color=color, label=f"{ctl} ({'MPC_XY_VEL_P_ACC' if ctl == 'PID' else 'w_velocity'})")
        for p in pts:
            ax.plot([p[3], p[4]], [p[1], p[1]], color=color, lw=0.8)
            ax.plot([p[0], p[0]], [p[5], p[6]], color=color, lw=0.8)
            ax.annotate(f"{p[2]:g}", (p[0], p[1]), textcoords="offset points", xytext=(5, 4), fontsize=8,
                        color=color)
    ref = [(np.mean(r), np.mean(s)) for c, g, r, s, _ in rows if c == "PID" and g == 1.8]
    if ref:
        r0, s0 = ref[0]
        ax.axvline(1.5 * r0, color="gray", ls="--", lw=0.8)
        ax.axhline(0.5 * s0, color="gray", ls="--", lw=0.8)
        ax.fill_between([0, 1.5 * r0], 0, 0.5 * s0, color="tab:green", alpha=0.12,
                        label="the tuning bars (against the PX4-default PID)")
    ax.set_xlabel("velocity rise time 10-90 % (s)")
    ax.set_ylabel("payload swing RMS, 10 s after the step (deg)")
    ax.set_title("1 m/s North step, default plant (cable), lockstep")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    raise SystemExit(main())
