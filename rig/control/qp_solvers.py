"""The QP solvers behind the MPC, one persistent workspace each, updated in place per tick.

    s = DaqpSolver(H, q0, lo, hi, settings)        # dense H, box lo <= x <= hi (condensed QP)
    s = OsqpSolver(P, q0, A, l, u, settings)       # sparse P, l <= A x <= u (either QP)
    sol = s.solve(q)                               # -> SolverRun: x, status, iterations, times
    s.update_settings(time_limit=0.015, max_iter=50)

Both minimise ``1/2 x' H x + q' x`` and set up once; a tick changes only vectors.

- DAQP (dual active-set, exact: it stops at the optimum of the active set it finds, like the
  thesis's MATLAB KWIK solver) keeps its workspace (``daqp.Model``): ``update(f=q)`` reuses
  the factorisation of H and starts from the previous solve's active set (its warm start; a
  cold solve passes all-inactive constraint senses). Exit flags: 1 optimal, 2 soft optimal,
  -1 infeasible, -2 cycling, -3 unbounded, -4 iteration limit, -5 non-convex, -6
  overdetermined initial active set, -7 time limit. It checks its ``time_limit`` (wall time)
  every few dozen iterations, so a solve that ends in fewer is never cut short.
- OSQP (ADMM, stops on residuals eps_abs/eps_rel) warm-starts from a given primal point.
  OSQP 1.x counts the setup time against the first solve's ``time_limit``, so it is set up
  without a limit, solved once and only then given its limit.

Status strings are the MPC's: ``solved``, ``solved_inaccurate``, ``time_limit``, ``max_iter``,
``infeasible``, ... (OSQP's own strings are mapped by ``mpc_status``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import daqp
import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = ["DAQP_STATUS", "OSQP_STATUS", "SOLVED", "DaqpSolver", "OsqpSolver", "SolverRun", "SOLVERS",
           "mpc_status"]

SOLVERS = ("daqp", "osqp")

DAQP_STATUS = {
    1: "solved",
    2: "solved",  # soft optimal (no soft constraints here)
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "max_iter",
    -5: "non_convex",
    -6: "overdetermined_initial",
    -7: "time_limit",
}
_DAQP_NO_LIMIT = 0.0  # DAQP: time_limit <= 0 means none


OSQP_STATUS = {
    "solved": "solved",
    "solved inaccurate": "solved_inaccurate",
    "run time limit reached": "time_limit",
    "maximum iterations reached": "max_iter",
    "primal infeasible": "infeasible",
    "primal infeasible inaccurate": "infeasible",
    "dual infeasible": "infeasible",
    "dual infeasible inaccurate": "infeasible",
    "problem non convex": "non_convex",
    "interrupted": "interrupted",
    "unsolved": "unsolved",
}
SOLVED = {"solved", "solved_inaccurate"}
"""The statuses whose solution the MPC applies."""


def mpc_status(osqp_status: str) -> str:
    """A solver's status string as the MPC's (OSQP's "run time limit reached" -> "time_limit")."""
    return OSQP_STATUS.get(osqp_status.strip().lower(), osqp_status.strip().lower().replace(" ", "_"))


@dataclass
class SolverRun:
    """One solve: ``x`` is None unless finite and of the right size."""

    x: np.ndarray | None
    status: str
    status_val: int
    iterations: int
    obj: float  # 1/2 x' H x + q' x (nan if unknown)
    wall_s: float  # around the solver call
    cpu_s: float  # thread CPU time of the solver call
    solver_time_s: float  # the solver's own solve time


def _finite(x: object, n: int) -> np.ndarray | None:
    if x is None:
        return None
    a = np.asarray(x, dtype=float)
    return a.copy() if a.size == n and np.all(np.isfinite(a)) else None


class DaqpSolver:
    """A persistent DAQP model of a box-constrained dense QP (the condensed MPC QP)."""

    name = "daqp"

    def __init__(self, H: np.ndarray, q0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 settings: dict) -> None:
        self.n_var = int(H.shape[0])
        self.model = daqp.Model()
        self.warm_start = bool(settings.get("warm_starting", True))
        self._cold = np.zeros(self.n_var, dtype=np.int32)  # all bounds inactive
        t0 = time.perf_counter()
        # DAQP reads the box as simple bounds: bupper/blower longer than A's (zero) rows.
        flag, _ = self.model.setup(np.ascontiguousarray(H, dtype=float), np.asarray(q0, dtype=float),
                                   np.zeros((0, self.n_var)), np.asarray(hi, dtype=float).copy(),
                                   np.asarray(lo, dtype=float).copy())
        self.setup_s = time.perf_counter() - t0
        if flag < 0:
            raise ValueError(f"DAQP setup failed (exit flag {flag}): is H positive definite?")
        self.update_settings(time_limit=settings.get("time_limit", 0.0),
                             max_iter=settings.get("max_iter", 10_000))

    def update_settings(self, **settings: float) -> None:
        """``time_limit`` (s; <= 0 or inf: none) and ``max_iter``; other keys are refused."""
        new: dict = {}
        for key, value in settings.items():
            if key == "time_limit":
                tl = float(value)
                new["time_limit"] = tl if 0 < tl < math.inf else _DAQP_NO_LIMIT
            elif key == "max_iter":
                new["iter_limit"] = int(value)
            else:
                raise ValueError(f"DAQP: unknown setting {key!r} (time_limit, max_iter)")
        self.model.settings = new

    def solve(self, q: np.ndarray, x_warm: np.ndarray | None = None) -> SolverRun:
        """``x_warm`` is not used: DAQP warm-starts from its previous active set."""
        del x_warm
        if self.warm_start:
            self.model.update(f=q)
        else:
            self.model.update(f=q, sense=self._cold)
        w0 = time.perf_counter()
        c0 = time.thread_time()
        x, fval, flag, info = self.model.solve()
        cpu = time.thread_time() - c0
        wall = time.perf_counter() - w0
        flag = int(flag)
        status = DAQP_STATUS.get(flag, f"daqp_{flag}")
        return SolverRun(x=_finite(x, self.n_var), status=status, status_val=flag,
                         iterations=int(info["iterations"]),
                         obj=float(fval) if status == "solved" else math.nan,
                         wall_s=wall, cpu_s=cpu, solver_time_s=float(info["solve_time"]))


class OsqpSolver:
    """A persistent OSQP workspace: set up once, per tick new vectors, warm start, solve."""

    name = "osqp"

    def __init__(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray,
                 u: np.ndarray, settings: dict) -> None:
        self.n_var = int(P.shape[0])
        self.settings = dict(settings)
        self.time_limit_s = float(self.settings.get("time_limit", 0.0))
        # imported here, not at the top: osqp and scipy.sparse cost ~0.2 s of start-up that a
        # run on the default solver (DAQP) never needs
        import osqp  # noqa: PLC0415 - start-up cost, see above

        self.solver = osqp.OSQP()
        t0 = time.perf_counter()
        s = dict(self.settings)
        s["time_limit"] = 1e10  # see the module docstring
        self.solver.setup(P, q, A, l, u, **s)
        self.setup_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        self.solver.solve(raise_error=False)
        self.warmup_s = time.perf_counter() - t0
        if self.time_limit_s > 0:
            self.solver.update_settings(time_limit=self.time_limit_s)

    def update_settings(self, **settings: float) -> None:
        """OSQP settings in place; ``time_limit`` <= 0 or inf: none."""
        if "time_limit" in settings:
            tl = float(settings["time_limit"])
            settings["time_limit"] = tl if 0 < tl < math.inf else 1e10  # OSQP's "no limit"
        self.solver.update_settings(**settings)

    def solve(self, q: np.ndarray, l: np.ndarray | None = None, u: np.ndarray | None = None,
              x_warm: np.ndarray | None = None) -> SolverRun:
        kw: dict = {"q": q}
        if l is not None:
            kw["l"] = l
            kw["u"] = u
        self.solver.update(**kw)
        if x_warm is not None:
            self.solver.warm_start(x=x_warm)
        w0 = time.perf_counter()
        c0 = time.thread_time()
        res = self.solver.solve(raise_error=False)
        cpu = time.thread_time() - c0
        wall = time.perf_counter() - w0
        info = res.info
        return SolverRun(x=_finite(res.x, self.n_var), status=str(info.status),
                         status_val=int(info.status_val), iterations=int(info.iter),
                         obj=float(info.obj_val), wall_s=wall, cpu_s=cpu,
                         solver_time_s=float(info.solve_time))
