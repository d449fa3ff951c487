"""Parallel sweep speed-up (not in CI): one lockstep sweep serial and on N workers.

    python benchmarks/sweep_speedup.py                  # 40 PID points of 20 s, 1 vs 2 workers
    python benchmarks/sweep_speedup.py --seeds 10 --workers 2

Flies the sweep with `--workers 1` (in this process, one point after another) and with
`--workers N` (an embedded Dask LocalCluster), each from scratch, and prints both wall times
(the whole `rig sweep` command, cluster start-up included), the speed-up, and whether the two
results.csv are identical (a lockstep row has no wall-clock column). `--controller mpc`
flies the MPC (q 50, Ts 20/30 ms) instead, on the lockstep compute model.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rig.analysis.sweep import load_sweep, point_profile, points, prepare_point


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(open(path)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds (x Ts 20 and 30 ms) (default 20: 40 points)")
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds per point")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--controller", choices=["pid", "mpc"], default="pid")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        sweep = tmp / "speedup.yaml"
        sweep.write_text(f"name: speedup\nbase: {REPO / f'profiles/step_{args.controller}.yaml'}\nmode: lockstep\n"
                         f"set: [duration_s={args.duration}]\ngrid:\n  seed: {list(range(1, args.seeds + 1))}\n"
                         f"  nodes.companion.ts_s: [0.02, 0.03]\n")
        cfg = load_sweep(sweep)
        for p in points(cfg)[:2]:  # the MPC's models, built before anything is timed
            prepare_point(point_profile(cfg, p), print)
        walls = {}
        for n in (1, args.workers):
            t0 = time.monotonic()
            subprocess.run([sys.executable, "-m", "rig.cli", "sweep", sweep, "--out", tmp / f"w{n}", "--workers",
                            str(n), "--quiet"], check=True, cwd=REPO, stdout=subprocess.DEVNULL)
            walls[n] = time.monotonic() - t0
        same = _rows(tmp / "w1/speedup/results.csv") == _rows(tmp / f"w{args.workers}/speedup/results.csv")
        load = os.getloadavg()
        print(f"{2 * args.seeds} points of {args.duration:g} s: serial {walls[1]:.1f} s, {args.workers} workers "
              f"{walls[args.workers]:.1f} s: speed-up {walls[1] / walls[args.workers]:.2f}x; results.csv "
              f"{'identical' if same else 'DIFFERENT'}; load average after "
              f"{load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} CPUs")
        sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
