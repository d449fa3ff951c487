"""What the numba kernels cost at start-up (not in CI): the one-time compile and the cached load.

    python benchmarks/numba_startup.py            # 3 rounds of each

Each round runs three fresh processes:
- cold: `rig.jit.warm()` with an empty NUMBA_CACHE_DIR (a fresh clone's first `rig up` or
  suite run: every kernel compiles);
- cached: the same with the cache that round just wrote (every later run);
- floor: the same imports with nothing warmed (`import rig.fly`: numba's import included,
  since the plant imports its kernels).
Prints medians of wall and CPU (the child's user + system) time; the kernels' own cost is the
difference to the floor.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

WARM = "from rig.jit import warm; import rig.fly; warm()"
FLOOR = "import rig.fly"


def _run(code: str, cache: Path) -> tuple[float, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(REPO)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=REPO)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    res: dict[str, list[tuple[float, float]]] = {"cold": [], "cached": [], "floor": []}
    for _ in range(args.rounds):
        with tempfile.TemporaryDirectory(prefix="rig-numba-cache-") as tmp:
            cache = Path(tmp)
            res["cold"].append(_run(WARM, cache))
            res["cached"].append(_run(WARM, cache))
            res["floor"].append(_run(FLOOR, cache))
    med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v)) for k, v in res.items()}
    print(f"numba kernel start-up, fresh processes, median of {args.rounds} (wall / CPU s)")
    print(f"floor: import rig.fly (numba imported)          {med['floor'][0]:.2f} / {med['floor'][1]:.2f}")
    print(f"cold cache: warm() compiles every kernel        {med['cold'][0]:.2f} / {med['cold'][1]:.2f}"
          f"  (+{med['cold'][0] - med['floor'][0]:.2f} s over the floor: the one-time compile)")
    print(f"warm cache: warm() loads every kernel           {med['cached'][0]:.2f} / {med['cached'][1]:.2f}"
          f"  (+{med['cached'][0] - med['floor'][0]:.2f} s over the floor: every run)")


if __name__ == "__main__":
    main()
