"""Benchmark the swing-damping MPC core: solve time, iterations and %CPU versus model size q.

For q in (10, 20, ..., 70), the condensed QP with both solvers (DAQP, the default, and OSQP)
and the sparse QP (OSQP), a delay-embedded model is fitted (DMDc:
truncated-SVD least squares, as in the thesis) to noisy data from a linear cart-pendulum-like
plant (Ts = 30 ms, swing at 0.805 Hz, damping ratio 0.02, actuator lag 50 ms), then the MPC
(thesis horizons 8 s / 4 s -> 267 / 133 steps, weights 1.5 / 15 / 0.1 / 10) runs a closed loop
on the plant (not the model) for a 1 m/s North velocity step.

%CPU is the process CPU time spent in ``MpcController.update`` divided by the paced wall time
the ticks would take (ticks * Ts): the load an MPC node would show at Ts pacing. No sleeping.
Solve times are the solver call's wall time (as ``companion/stats`` reports it). A last table
puts DAQP beside OSQP on the condensed QP: p50 and p99 and their ratio DAQP/OSQP, and the CPU
per iteration and per solve (the compute emulation's calibration, rig/control/emulation.py).
The solvers alternate per q, so both see the same machine load.

    python benchmarks/bench_mpc.py            # ~2-3 min
    python benchmarks/bench_mpc.py --quick    # fewer q and ticks, < 1 min
    python benchmarks/bench_mpc.py --recorded RUN_DIR   # + the QPs of a recorded MPC flight

``--recorded``: a recorded MPC flight (e.g. ``rig up profiles/step_mpc.yaml --lockstep``; its
run directory holds model.npz and run.mcap) is replayed tick by tick into two controllers
with the flight's profile config, one per solver, each fed the recorded measurement,
reference and applied input: the same QPs the flight solved, so the solve times compare the
solvers on the rig's real problems (the synthetic loop above rarely hits a bound).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from dataclasses import dataclass

# one BLAS thread: a control node should not spread a 133x140 mat-vec over cores, and process
# CPU time would otherwise count idle spinning BLAS threads
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from scipy.linalg import expm

from rig.control.mpc import MpcController
from rig.control.mpc_config import MpcConfig

G = 9.81
TS = 0.03


@dataclass
class SyntheticDelayModel:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    ts_s: float
    q: int
    ny: int
    nu: int
    y_mean: np.ndarray
    u_mean: np.ndarray
    output_names: tuple = ("v_n", "swing_n")
    input_names: tuple = ("acc_sp_n",)


class Plant:
    """Linear cart-pendulum-like plant, s = [a, v, theta, theta_dot], ZOH at ts."""

    def __init__(self, ts: float = TS, f_hz: float = 0.805, zeta: float = 0.02,
                 tau: float = 0.05, kappa: float = 0.2) -> None:
        w = 2 * np.pi * f_hz
        Ac = np.array([[-1 / tau, 0, 0, 0], [1, 0, kappa * G, 0], [0, 0, 0, 1],
                       [-w**2 / G, 0, -w**2, -2 * zeta * w]])
        Bc = np.array([[1 / tau], [0], [0], [0]])
        M = np.zeros((5, 5))
        M[:4, :4], M[:4, 4:] = Ac, Bc
        Md = expm(M * ts)
        self.Ad, self.Bd = Md[:4, :4], Md[:4, 4]
        self.s = np.zeros(4)

    def y(self) -> np.ndarray:
        return self.s[[1, 2]].copy()

    def step(self, u: float) -> None:
        self.s = self.Ad @ self.s + self.Bd * u


def fit_dmdc(q: int, n: int = 6000, seed: int = 0, rank: int | None = None) -> SyntheticDelayModel:
    """DMDc with time-delay embedding from a noisy random-step run (PID-free, open loop)."""
    rng = np.random.default_rng(seed)
    p = Plant()
    u = np.repeat(rng.uniform(-2, 2, n // 15 + 1), 15)[:n]
    Y = np.empty((n + 1, 2))
    Y[0] = p.y()
    for k in range(n):
        p.step(u[k])
        Y[k + 1] = p.y()
    Y += rng.standard_normal(Y.shape) * np.array([0.005, 0.001])
    y_mean, u_mean = Y.mean(axis=0), np.array([u.mean()])
    Yc, uc = Y - y_mean, u - u_mean
    X = np.hstack([Yc[q - 1 - i : n - i] for i in range(q)])
    Om = np.hstack([X, uc[q - 1 : n, None]])
    Yn = Yc[q : n + 1]
    Us, s, Vt = np.linalg.svd(Om, full_matrices=False)
    r = rank if rank is not None else Om.shape[1]
    Th = Vt[:r].T @ ((Us[:, :r].T @ Yn) / s[:r, None])
    ny, nn = 2, 2 * q
    A = np.zeros((nn, nn))
    A[:ny] = Th[:nn].T
    A[ny:, :-ny] = np.eye(nn - ny)
    B = np.zeros((nn, 1))
    B[:ny] = Th[nn:].T
    return SyntheticDelayModel(A, B, np.eye(ny, nn), TS, q, ny, 1, y_mean, u_mean)


@dataclass
class Row:
    q: int
    formulation: str
    solver: str
    n_var: int
    setup_s: float
    p50_ms: float
    p99_ms: float
    max_ms: float
    iters_median: float
    fallbacks: int
    deadline_misses: int
    cpu_pct: float
    v_err_end: float
    swing_rms: float
    cpu_per_iter_us: float  # median over solves with iterations > 0
    cpu_per_solve_us: float  # median


def run(q: int, formulation: str, ticks: int, solver: str = "daqp") -> Row:
    model = fit_dmdc(q, rank=min(2 * q + 1, 40))
    t0 = time.perf_counter()
    ctrl = MpcController(model, MpcConfig(formulation=formulation, solver=solver))  # type: ignore[arg-type]  # formulation and solver come from the command line's choices
    setup_s = time.perf_counter() - t0
    plant = Plant()
    walls = np.empty(ticks)
    iters = np.empty(ticks)
    ys = np.empty((ticks, 2))
    solve_cpu = np.empty(ticks)
    cpu = 0.0
    for k in range(ticks):
        y = plant.y()
        c0 = time.process_time()
        out = ctrl.update(k * 30_000_000, y, 1.0)
        cpu += time.process_time() - c0
        walls[k] = out.solve_wall_s
        iters[k] = out.iterations
        solve_cpu[k] = out.solve_cpu_s
        ys[k] = y
        plant.step(out.u)
    return Row(
        q=q, formulation=formulation, solver=solver, n_var=ctrl.qp.n_var, setup_s=setup_s,
        p50_ms=1e3 * float(np.percentile(walls, 50)), p99_ms=1e3 * float(np.percentile(walls, 99)),
        max_ms=1e3 * float(walls.max()), iters_median=float(np.median(iters)),
        fallbacks=ctrl.stats.fallbacks, deadline_misses=ctrl.stats.deadline_misses,
        cpu_pct=100.0 * cpu / (ticks * TS), v_err_end=float(abs(ys[-1, 0] - 1.0)),
        swing_rms=float(np.sqrt(np.mean(ys[:, 1] ** 2))),
        cpu_per_iter_us=1e6 * float(np.median(solve_cpu[iters > 0] / iters[iters > 0])),
        cpu_per_solve_us=1e6 * float(np.median(solve_cpu)),
    )


def recorded(run_dir: str) -> None:
    """Solve a recorded flight's QPs with both solvers; print p50/p99 and their ratio."""
    from pathlib import Path

    from rig.analysis.extract import recorded_profile
    from rig.control.mpc_companion import mpc_config
    from rig.record import load_recording
    from rig.sysid.model import LinearModel

    d = Path(run_dir)
    mcap = d / "run.mcap" if d.is_dir() else d
    rec = load_recording(mcap)
    prof = recorded_profile(rec)
    model = LinearModel.load(mcap.parent / "model.npz")
    odo, stats = rec.topics["fc/odometry"], rec.topics["companion/stats"]
    t_odo = np.array([m.stamp_ns for m in odo])
    res: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    ctrls = {s: MpcController(model, dataclasses.replace(mpc_config(prof), solver=s))
             for s in ("daqp", "osqp")}
    walls = {s: np.empty(len(stats)) for s in ctrls}
    iters = {s: np.empty(len(stats)) for s in ctrls}
    du = np.empty(len(stats))
    for k, st in enumerate(stats):
        o = odo[np.searchsorted(t_odo, st.stamp_ns, side="right") - 1]
        outs = {}
        for s, c in ctrls.items():  # alternate per tick: both see the same machine load
            out = c.update(st.stamp_ns, [o.velocity[0], o.swing_n], st.reference_velocity,
                           u_applied=st.u[0])
            walls[s][k], iters[s][k], outs[s] = out.solve_wall_s, out.iterations, out
        both = not (outs["daqp"].used_fallback or outs["osqp"].used_fallback)
        du[k] = abs(outs["daqp"].u - outs["osqp"].u) if both else 0.0
    for s in ctrls:
        res[s] = (np.percentile(walls[s], [50, 99]) * 1e3, iters[s])
    (dp50, dp99), (op50, op99) = res["daqp"][0], res["osqp"][0]
    print()
    print(f"recorded QPs of {mcap} ({len(stats)} ticks, q = {model.q}, Np {ctrls['daqp'].n_pred}, "
          f"Nc {ctrls['daqp'].n_ctrl}); fallbacks daqp {ctrls['daqp'].stats.fallbacks}, "
          f"osqp {ctrls['osqp'].stats.fallbacks}; max |u0 daqp - u0 osqp| "
          f"{du.max():.2e} m/s^2 (ticks where neither fell back; OSQP eps {ctrls['osqp'].config.eps_abs:g})")
    print()
    print("| solver | p50 ms | p99 ms | iters median | iters max |")
    print("|---|---|---|---|---|")
    for s, ((p50, p99), it) in res.items():
        print(f"| {s} | {p50:.4f} | {p99:.4f} | {np.median(it):.0f} | {it.max():.0f} |")
    print(f"| DAQP/OSQP | {dp50 / op50:.3f} | {dp99 / op99:.3f} | | |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="q in (10, 50, 70), 100 ticks")
    ap.add_argument("--ticks", type=int, default=None)
    ap.add_argument("--formulations", default="condensed,sparse")
    ap.add_argument("--solvers", default="daqp,osqp", help="for the condensed QP (sparse: osqp)")
    ap.add_argument("--recorded", default=None, help="also: a recorded MPC flight's run dir")
    args = ap.parse_args(argv)
    qs = (10, 50, 70) if args.quick else (10, 20, 30, 40, 50, 60, 70)
    ticks = args.ticks or (100 if args.quick else 300)
    cfg = MpcConfig()
    np_steps, nc_steps = round(cfg.horizon_s / cfg.ts_s), round(cfg.control_horizon_s / cfg.ts_s)
    print(f"# MPC benchmark: Ts {1e3 * cfg.ts_s:.0f} ms, horizons {cfg.horizon_s} s / "
          f"{cfg.control_horizon_s} s -> Np {np_steps} / Nc {nc_steps} steps "
          f"(thesis: 266 / 133), time limit {1e3 * cfg.solve_time_limit_frac * cfg.ts_s:.0f} ms, "
          f"{ticks} ticks, OSQP eps {cfg.eps_abs:g}, python {sys.version.split()[0]}")
    print()
    print("| q | form | solver | vars | setup s | p50 ms | p99 ms | max ms | iters med | fallbacks | "
          "deadline misses | %CPU | |v-r| end | swing rms rad | CPU/iter us | CPU/solve us |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    t_all = time.perf_counter()
    rows: dict[tuple[str, str, int], Row] = {}
    for form in args.formulations.split(","):
        solvers = args.solvers.split(",") if form == "condensed" else ["osqp"]
        for q in qs:
            for solver in solvers:
                r = run(q, form, ticks, solver)
                rows[(form, solver, q)] = r
                print(f"| {r.q} | {r.formulation} | {r.solver} | {r.n_var} | {r.setup_s:.3f} | "
                      f"{r.p50_ms:.3f} | {r.p99_ms:.3f} | {r.max_ms:.2f} | {r.iters_median:.0f} | "
                      f"{r.fallbacks} | {r.deadline_misses} | {r.cpu_pct:.1f} | {r.v_err_end:.3f} | "
                      f"{r.swing_rms:.4f} | {r.cpu_per_iter_us:.2f} | {r.cpu_per_solve_us:.1f} |",
                      flush=True)
    pairs = [q for q in qs if ("condensed", "daqp", q) in rows and ("condensed", "osqp", q) in rows]
    if pairs:
        print()
        print("condensed QP, DAQP beside OSQP (same ticks, same plant, alternating per q):")
        print()
        print("| q | DAQP p50 ms | OSQP p50 ms | p50 DAQP/OSQP | DAQP p99 ms | OSQP p99 ms | "
              "p99 DAQP/OSQP | DAQP %CPU | OSQP %CPU |")
        print("|---|---|---|---|---|---|---|---|---|")
        for q in pairs:
            d, o = rows[("condensed", "daqp", q)], rows[("condensed", "osqp", q)]
            print(f"| {q} | {d.p50_ms:.3f} | {o.p50_ms:.3f} | {d.p50_ms / o.p50_ms:.3f} | "
                  f"{d.p99_ms:.3f} | {o.p99_ms:.3f} | {d.p99_ms / o.p99_ms:.3f} | "
                  f"{d.cpu_pct:.1f} | {o.cpu_pct:.1f} |")
    if args.recorded:
        recorded(args.recorded)
    print()
    print(f"total {time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
