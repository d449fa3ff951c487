"""MPC tuning against the tuning bars (docs/thesis.md), over training flights and flight seeds (lockstep).

    python benchmarks/mpc_tuning.py          # ~3 min on 2 cores (idle)
    python benchmarks/mpc_tuning.py --train-seeds 7 --seeds 1 2
    python benchmarks/mpc_tuning.py --set payload.damping_nms=0.003 --set payload.drag_ns_m=0 \
        --tuning "w_velocity 2:w_velocity=2" --tuning "default:"     # another plant, own tunings

For each training seed, profiles/train_pid.yaml is flown in lockstep and identified (DMDc,
q = 50, Ts = 30 ms). Each MPC tuning then flies profiles/step_mpc.yaml on every flight seed
against profiles/step_pid.yaml on the same seed, with instant compute (the dynamics only:
deadlines are a real-time matter). Prints, per tuning, the range over all (training, flight)
pairs of: rise time / PID's (bar <= 1.5), swing RMS over the 10 s after the step / PID's
(bar <= 0.5), peak swing, swing settling below 1 deg and its ratio to the PID's (bar <= 0.4),
velocity settling, the verdicts (bar: every flight stable), and how many flights held all four
bars, each against the PID on the same flight seed. `--set` changes every flight (training,
PID and MPC: the plant); `--tuning "label:key=value,key=value"` (keys under
nodes.companion.mpc) replaces the built-in list.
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

from rig.analysis.extract import trace_from_recording
from rig.analysis.verdict import Verdict, verdict
from rig.fly import fly as fly_profile
from rig.profile import load_profile
from rig.record import load_recording
from rig.sysid.workflow import identify

BAR_RISE, BAR_RMS, BAR_SETTLE = 1.5, 0.5, 0.4  # the tuning bars, each flight against the PID

TUNINGS = {
    "rig default (step_mpc: w_velocity 3.75)": [],
    "w_velocity 3.5, input rate 15": ["w_velocity=3.5", "w_input_rate=15"],
    "thesis (step_mpc_thesis)": ["w_velocity=1.5", "proc_std=[0.002,0.001]"],
}


def fly(name: str, sets: list[str], out: Path) -> Verdict:
    rec = fly_profile(load_profile(REPO / "profiles" / f"{name}.yaml", sets), out, "lockstep", analyze=False,
                      compute_delay=False).mcap
    tr = trace_from_recording(load_recording(rec))
    return verdict(dataclasses.replace(tr, deadline_met=np.ones_like(tr.deadline_met)))


def span(xs: list[float], fmt: str) -> str:
    lo, hi = f"{min(xs):{fmt}}", f"{max(xs):{fmt}}"
    return lo if lo == hi else f"{lo}-{hi}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train-seeds", type=int, nargs="+", default=[7, 8, 9, 10])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="profile override for every flight (repeatable)")
    ap.add_argument("--tuning", action="append", default=[], metavar="LABEL:K=V,K=V",
                    help="an MPC tuning to fly instead of the built-in list (repeatable)")
    args = ap.parse_args()
    tunings = TUNINGS
    if args.tuning:
        tunings = {}
        for t in args.tuning:
            label, _, kv = t.partition(":")
            tunings[label] = [x for x in kv.split(",") if x]
    plant = list(args.sets)
    with tempfile.TemporaryDirectory(prefix="mpc_tuning_") as tmp:
        d = Path(tmp)
        models = []
        for ts in args.train_seeds:
            rec = fly_profile(load_profile(REPO / "profiles" / "train_pid.yaml", [f"seed={ts}", *plant]),
                               d / f"train{ts}", "lockstep", analyze=False, compute_delay=False).mcap
            models.append(d / f"model{ts}.npz")
            identify([rec], method="dmdc", q=50, p=None, ts_s=0.03, out=models[-1], plot=False)
        pid = {s: fly("step_pid", [f"seed={s}", *plant], d / f"pid{s}") for s in args.seeds}
        print("| tuning | rise / PID | swing RMS / PID | peak swing | swing settles | settling / PID "
              "| velocity settles | verdicts | bars held |")
        print("|---|---|---|---|---|---|---|---|---|")
        for name, extra in tunings.items():
            rise, rms, peak, sst, vst, labels, ssr, ok = [], [], [], [], [], [], [], 0
            for m in models:
                for s in args.seeds:
                    sets = [f"seed={s}", *plant, f"nodes.companion.mpc.model={m}",
                            *(f"nodes.companion.mpc.{x}" for x in extra)]
                    v, p = fly("step_mpc", sets, d / f"mpc{len(labels)}"), pid[s]
                    rise.append(v.step.rise_time_s / p.step.rise_time_s)
                    rms.append(v.swing.rms_deg / p.swing.rms_deg)
                    peak.append(v.swing.peak_deg)
                    sst.append(v.swing.settling_time_s or np.inf)
                    ssr.append(sst[-1] / (p.swing.settling_time_s or np.inf))
                    ok += (rise[-1] <= BAR_RISE and rms[-1] <= BAR_RMS and ssr[-1] <= BAR_SETTLE
                           and v.label == "stable")
                    print(f"  {name}, model {m.stem}, seed {s}: rise {rise[-1]:.3f}, RMS {rms[-1]:.3f}, "
                          f"settling {ssr[-1]:.3f} of the PID's, {v.label}", file=sys.stderr, flush=True)
                    vst.append(v.step.settling_time_s if v.step.settled else np.inf)
                    labels.append(v.label)
            verdicts = ", ".join(f"{labels.count(k)} {k}" for k in ("stable", "marginal", "unstable")
                                 if labels.count(k))
            print(f"| {name} | {span(rise, '.2f')} | {span(rms, '.2f')} | {span(peak, '.1f')} deg "
                  f"| {span(sst, '.1f')} s | {span(ssr, '.2f')} | {span(vst, '.1f')} s | {verdicts} "
                  f"| {ok} of {len(labels)} |", flush=True)
        print(f"\nPID: rise {span([p.step.rise_time_s for p in pid.values()], '.2f')} s, swing RMS "
              f"{span([p.swing.rms_deg for p in pid.values()], '.2f')} deg, peak "
              f"{span([p.swing.peak_deg for p in pid.values()], '.1f')} deg, swing settles: "
              f"{span([p.swing.settling_time_s or np.inf for p in pid.values()], '.1f')} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
