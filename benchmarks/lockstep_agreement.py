"""How well lockstep predicts real time: the six CI stability points, each flown once in
lockstep (its verdict is exact) and N times in real time; in how many real-time runs the
verdict equals lockstep's. A benchmark, not a test: the real-time side depends on the
machine's noise, which is what this measures.

    python benchmarks/lockstep_agreement.py [--runs 10] [--duration 20]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rig.fly import fly
from rig.profile import load_profile

POINTS = [(base, ts) for base in ("step_mpc", "companion_slow") for ts in (0.02, 0.03, 0.04)]
POINTS.append(("step_mpc_seed_design", 0.02))  # the design failure: marginal with instant compute


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10, help="real-time runs per point")
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="rig-agreement-"))
    rows = []
    for base, ts in POINTS:
        prof = load_profile(REPO / "profiles" / f"{base}.yaml",
                            [f"nodes.companion.ts_s={ts}", f"duration_s={args.duration}"])
        label = f"{base} Ts={ts * 1e3:.0f} ms"
        lock = fly(prof, out / f"{base}_{ts}_lockstep", "lockstep", say=lambda m: None).verdict
        real = [fly(prof, out / f"{base}_{ts}_rt{i}", "realtime", say=lambda m: None).verdict
                for i in range(args.runs)]
        agree = sum(v == lock for v in real)
        rows.append((label, lock, agree, Counter(real)))
        print(f"{label}: lockstep {lock}; real time {dict(Counter(real))}; agree {agree}/{args.runs}",
              flush=True)
    print()
    print(f"| point | lockstep verdict | real-time verdicts ({args.runs} runs) | agree |")
    print("|---|---|---|---|")
    for label, lock, agree, real in rows:
        verdicts = ", ".join(f"{v} {n}" for v, n in sorted(real.items()))
        print(f"| {label} | {lock} | {verdicts} | {agree}/{args.runs} |")
    total = sum(r[2] for r in rows)
    print(f"\nagreement over all points: {total}/{args.runs * len(rows)} real-time runs")


if __name__ == "__main__":
    main()
