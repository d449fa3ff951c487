"""What limits the DMDc model's held-out swing error: sensor noise, or the plant itself?

    python benchmarks/sysid_noise.py                 # training seeds 7..10, ~4 min on 2 cores
    python benchmarks/sysid_noise.py --seeds 7 8
    python benchmarks/sysid_noise.py --cases default  # the identification bar on the default plant only

For each training seed, profiles/train_pid.yaml is flown in lockstep (deterministic, sim
time) four times: with the default sensor noise, without the measurement noise on what the
model is fitted to (velocity and cable angle; attitude and gyro noise stay, so the vehicle
jitters the same way), without any sensor noise, and with the default noise on the thesis's
joint-damped payload (the same fixed-pivot damping as the default cable's air drag, but joint
friction's reaction on the frame feeds the swing, see docs/thesis.md). Each flight is identified at q = 50,
Ts = 30 ms (DMDc full rank, and HAVOKc p = 60) on its first 70 s and scored open loop on its
last 50 s (NMAE, the thesis's metric). Prints a Markdown table, and the identification bar (both outputs
< 5 %, HAVOKc within 1.5x of DMDc, swing mode within 2 % of the free-floating pendulum) per
case; docs/thesis.md quotes one run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rig.fly import fly
from rig.profile import load_profile
from rig.sysid.data import load_id_data
from rig.sysid.dmdc import fit_dmdc
from rig.sysid.havokc import fit_havokc
from rig.sysid.length import free_floating_omega
from rig.sysid.metrics import evaluate
from rig.sysid.workflow import swing_frequency_hz

NOISE_CASES = {
    "default": [],
    "no velocity / cable-angle noise": ["noise.vel_mps=0", "noise.swing_rad=0"],
    "no sensor noise": ["noise.vel_mps=0", "noise.swing_rad=0", "noise.att_rad=0",
                        "noise.rate_radps=0", "noise.pos_m=0"],
    "joint-damped payload, default noise": ["payload.damping_nms=0.003", "payload.drag_ns_m=0"],
}


def score(seed: int, sets: list[str], out: Path) -> list[tuple[str, float, float, float, float]]:
    """Per method: (method, NMAE v_n %, NMAE swing %, swing mode Hz, max |swing| deg)."""
    prof = load_profile(REPO / "profiles" / "train_pid.yaml", [f"seed={seed}", *sets])
    rec = fly(prof, out, "lockstep", analyze=False, compute_delay=False).mcap
    data = load_id_data([rec], ts_s=0.03)
    train, test = data.split(50.0)
    peak = float(np.degrees(np.abs(data.y[:, 1]).max()))
    rows = []
    for method, model in (("DMDc", fit_dmdc(train.y, train.u, 50, None, ts_s=0.03)),
                          ("HAVOKc p=60", fit_havokc(train.y, train.u, 50, 60, ts_s=0.03))):
        nmae = evaluate(model, test.y, test.u)["nmae"]
        rows.append((method, 100 * nmae["v_n"], 100 * nmae["swing_n"],
                     swing_frequency_hz(model) or float("nan"), peak))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[7, 8, 9, 10])
    ap.add_argument("--cases", nargs="+", default=list(NOISE_CASES), choices=list(NOISE_CASES),
                    metavar="CASE", help=f"cases to fly (default all: {', '.join(NOISE_CASES)})")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="sysid_noise_") as tmp:
        for case, sets in ((c, NOISE_CASES[c]) for c in args.cases):
            for seed in args.seeds:
                for method, v, sw, f, peak in score(seed, sets, Path(tmp) / f"{len(rows)}"):
                    rows.append((case, seed, method, v, sw, f, peak))
                    print(f"  {case}, seed {seed}, {method}: v {v:.1f} %, swing {sw:.1f} %",
                          file=sys.stderr)
    print("| training flight | seed | method | NMAE v_n | NMAE swing | swing mode | max swing |")
    print("|---|---|---|---|---|---|---|")
    for case, seed, method, v, sw, f, peak in rows:
        print(f"| {case} | {seed} | {method} | {v:.1f} % | {sw:.1f} % | {f:.4f} Hz | {peak:.0f} deg |")
    f_true = free_floating_omega(0.5, 0.66, 0.2) / (2 * np.pi)
    print(f"\nthe identification bar (free-floating swing {f_true:.4f} Hz):")
    for case in args.cases:
        ok = 0
        for seed in args.seeds:
            d = [r for r in rows if r[0] == case and r[1] == seed and r[2] == "DMDc"][0]
            h = [r for r in rows if r[0] == case and r[1] == seed and r[2] != "DMDc"][0]
            ok += (d[3] < 5 and d[4] < 5 and (h[3] + h[4]) <= 1.5 * (d[3] + d[4])
                   and abs(d[5] / f_true - 1) < 0.02)
        print(f"  {case}: {ok} of {len(args.seeds)} training seeds")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
