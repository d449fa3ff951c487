"""Time system identification on a 3-minute recording's worth of data.

    python benchmarks/bench_sysid.py [--q 50] [--samples 6000] [--repeats 5]

6000 samples at Ts = 0.03 s (3 minutes), 2 outputs (velocity, swing angle), 1 input
(acceleration setpoint), synthetic and seeded. Prints the median wall time of fit_dmdc (and
fit_havokc at p = 2q) over the repeats. Requirement: well under 2 s at q = 50.
On a busy machine multithreaded OpenBLAS spins and times scatter by 10x; run with
OPENBLAS_NUM_THREADS=1 for a steady figure (the matrices are only 101 x 5950).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import scipy.linalg

from rig.sysid import fit_dmdc, fit_havokc

TS = 0.03


def synthetic(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Velocity with drag and a 0.805 Hz damped swing, driven by random acceleration steps."""
    rng = np.random.default_rng(seed)
    w0 = 2 * np.pi * 0.805
    Ac = np.array([[-0.5, 0, 0], [0, 0, 1], [0, -(w0**2), -0.1 * w0]])
    Bc = np.array([[1.0], [0.0], [-0.5]])
    big = np.zeros((4, 4))
    big[:3, :3], big[:3, 3:] = Ac * TS, Bc * TS
    E = scipy.linalg.expm(big)
    u = np.repeat(rng.uniform(-2, 2, n // 50 + 1), 50)[:n] + 0.2 * rng.standard_normal(n)
    x, y = np.zeros(3), np.zeros((n, 2))
    for k in range(n):
        y[k] = x[:2]
        x = E[:3, :3] @ x + E[:3, 3] * u[k]
    y += 0.01 * y.std(axis=0) * rng.standard_normal(y.shape)
    return y, u[:, None]


def timings(fn, repeats: int) -> list[float]:
    fn()  # warm-up (BLAS threads, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q", type=int, default=50)
    ap.add_argument("--samples", type=int, default=6000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    y, u = synthetic(args.samples)
    t_dmdc = timings(lambda: fit_dmdc(y, u, args.q, ts_s=TS), args.repeats)
    t_hav = timings(lambda: fit_havokc(y, u, args.q, 2 * args.q, ts_s=TS), args.repeats)
    print(f"fit_dmdc   q={args.q} N={args.samples}: "
          f"median {statistics.median(t_dmdc) * 1e3:.1f} ms, "
          f"min {min(t_dmdc) * 1e3:.1f} ms over {args.repeats} runs (requirement < 2000 ms)")
    print(f"fit_havokc q={args.q} p={2 * args.q} N={args.samples}: median "
          f"{statistics.median(t_hav) * 1e3:.1f} ms, min {min(t_hav) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
