"""QP builders for the swing-damping MPC: condensed (inputs only) and sparse (states + inputs).

Both build the same cost for the delay-embedded model ``x+ = A x + B u + E d`` (model
coordinates: means removed) over a prediction horizon of ``Np`` steps with ``Nc`` free input
moves (move blocking: ``u_i = u_{Nc-1}`` for ``i >= Nc``):

    J(U) = sum_{i=1..Np} || Cz x_i - z_ref ||^2
         + w_u^2  sum_{i=0..Np-1} || u_i - u_ss ||^2
         + w_du^2 sum_{i=0..Nc-1} || u_i - u_{i-1} ||^2          (u_{-1} = u_prev)

``Cz`` holds the weighted cost outputs (rows already multiplied by their weight), ``z_ref`` the
weighted reference (``z_ref = zv * r + zc``: velocity reference ``r`` plus a constant part).
The solvers minimise ``1/2 U' P U + q' U``; with ``P`` and ``q`` as built here
``J = 2 * obj + c0``.

Solvers (rig/control/qp_solvers.py): the condensed QP is solved by DAQP (default; exact, dual
active set) or OSQP; the sparse QP by OSQP only (DAQP is a dense solver: it would factor the
whole (Np*n + Nc*nu)-square Hessian). Per tick only vectors change: ``q`` (through ``x0, d,
r, u_ss, u_prev``) and, for the sparse form, the equality bounds carrying ``x0`` and ``d``.
Nothing here imports zenoh or sleeps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from rig.control.qp_solvers import DaqpSolver, OsqpSolver, SolverRun

__all__ = [
    "QpProblem",
    "QpResult",
    "CondensedQp",
    "SparseQp",
    "blocking_matrix",
    "difference_matrix",
    "prediction_matrices",
]


@dataclass
class QpProblem:
    """Everything both formulations need (model coordinates, weights folded into ``Cz``)."""

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, nu)
    E: np.ndarray  # (n, nd) disturbance directions (entries of the newest output block)
    Cz: np.ndarray  # (nz, n) weighted cost outputs
    zv: np.ndarray  # (nz,) weighted reference per unit velocity reference
    zc: np.ndarray  # (nz,) weighted constant reference
    w_input: float
    w_input_rate: float
    n_pred: int  # Np
    n_ctrl: int  # Nc
    u_lo: np.ndarray  # (nu,) model-coordinate lower bound
    u_hi: np.ndarray  # (nu,) model-coordinate upper bound


@dataclass
class QpResult:
    """One QP solve. ``U`` is the (Nc, nu) input plan in model coordinates (None if no x)."""

    U: np.ndarray | None
    status: str  # OSQP's status string ("solved", "run time limit reached", ...) or DAQP's
    status_val: int  # the solver's own status code (DAQP: its exit flag)
    iterations: int
    objective: float  # the cost J (weights squared), including the constant part
    solve_wall_s: float
    solve_cpu_s: float
    solver_time_s: float  # the solver's own solve time
    solver: str = "osqp"  # "daqp" or "osqp"


def blocking_matrix(n_pred: int, n_ctrl: int) -> np.ndarray:
    """(Np, Nc) map from the Nc free inputs to the Np horizon inputs (last one held)."""
    T = np.zeros((n_pred, n_ctrl))
    T[np.arange(n_ctrl), np.arange(n_ctrl)] = 1.0
    T[n_ctrl:, n_ctrl - 1] = 1.0
    return T


def difference_matrix(n_ctrl: int) -> np.ndarray:
    """(Nc, Nc) first differences ``D U``: row 0 is ``u_0`` (``u_prev`` enters via ``q``)."""
    return np.eye(n_ctrl) - np.eye(n_ctrl, k=-1)


def prediction_matrices(
    A: np.ndarray, B: np.ndarray, E: np.ndarray, Cz: np.ndarray, n_pred: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stacked predictions of ``z_i = Cz x_i`` for i = 1..Np.

    Returns ``(Psi, Gamma, Gd)`` with ``Z = Psi x0 + Gamma u_full + Gd d``: ``Psi`` (Np*nz, n),
    ``Gamma`` (Np*nz, Np*nu) block lower-triangular Toeplitz of the Markov parameters
    ``Cz A^m B``, ``Gd`` (Np*nz, nd) the response to a constant disturbance ``d`` (sums of
    ``Cz A^m E``). Cost: Np*nz*n^2 flops (powers of A are never formed).
    """
    nz, n = Cz.shape
    nu = B.shape[1]
    E = E.reshape(n, -1)
    nd = E.shape[1]
    Psi = np.empty((n_pred * nz, n))
    markov = np.empty((n_pred, nz, nu))
    gd_step = np.empty((n_pred, nz, nd))
    M = Cz.copy()  # Cz A^m
    for m in range(n_pred):
        markov[m] = M @ B
        gd_step[m] = M @ E
        M = M @ A
        Psi[m * nz : (m + 1) * nz] = M  # Cz A^(m+1)
    Gamma = np.zeros((n_pred * nz, n_pred * nu))
    for i in range(n_pred):  # output step i+1
        for j in range(i + 1):  # input step j
            Gamma[i * nz : (i + 1) * nz, j * nu : (j + 1) * nu] = markov[i - j]
    Gd = np.cumsum(gd_step, axis=0).reshape(n_pred * nz, nd)
    return Psi, Gamma, Gd


def _result(run: SolverRun, solver: str, c0: float) -> QpResult:
    obj = run.obj
    return QpResult(U=None, status=run.status, status_val=run.status_val, iterations=run.iterations,
                    objective=2.0 * obj + c0 if math.isfinite(obj) else float("nan"),
                    solve_wall_s=run.wall_s, solve_cpu_s=run.cpu_s,
                    solver_time_s=run.solver_time_s, solver=solver)


class CondensedQp:
    """Inputs-only QP: ``Nc*nu`` variables, dense ``P``, box constraints (``A = I``).

    ``q = F x0 + Fd d + fr r + fc + Fus u_ss + Fup u_prev`` with every matrix precomputed, so a
    tick costs one (Nc*nu, n) matrix-vector product plus a few vector operations.
    ``solver``: "daqp" (a persistent DAQP model) or "osqp".
    """

    def __init__(self, prob: QpProblem, settings: dict, solver: str = "daqp") -> None:
        t0 = time.perf_counter()
        Np, Nc = prob.n_pred, prob.n_ctrl
        nu = prob.B.shape[1]
        self.nu = nu
        self.n_var = Nc * nu
        Psi, Gamma, Gd = prediction_matrices(prob.A, prob.B, prob.E, prob.Cz, Np)
        Iu = np.eye(nu)
        Tb = np.kron(blocking_matrix(Np, Nc), Iu)  # (Np*nu, Nc*nu)
        D = np.kron(difference_matrix(Nc), Iu)  # (Nc*nu, Nc*nu)
        Theta = Gamma @ Tb  # (Np*nz, Nc*nu)
        nz = prob.Cz.shape[0]
        Zv = np.tile(prob.zv, Np)
        Zc = np.tile(prob.zc, Np)
        wu2, wdu2 = prob.w_input**2, prob.w_input_rate**2
        ones_u = np.kron(np.ones((Np, 1)), Iu)  # (Np*nu, nu)
        e1 = np.zeros((Nc * nu, nu))
        e1[:nu] = Iu
        H = Theta.T @ Theta + wu2 * (Tb.T @ Tb) + wdu2 * (D.T @ D)
        self.H = 0.5 * (H + H.T)
        self.F = Theta.T @ Psi  # (Nc*nu, n)
        self.Fd = Theta.T @ Gd  # (Nc*nu, nd)
        self.fr = -(Theta.T @ Zv)
        self.fc = -(Theta.T @ Zc)
        self.Fus = -wu2 * (Tb.T @ ones_u)  # (Nc*nu, nu)
        self.Fup = -wdu2 * (D.T @ e1)  # (Nc*nu, nu)
        # constant part of J: ||Psi x0 + G c||^2 + wu2*Np*||u_ss||^2 + wdu2*||u_prev||^2,
        # G = [Gd, -Zv, -Zc], c = [d; r; 1]
        G = np.column_stack([Gd, -Zv, -Zc])
        self.Qxx = Psi.T @ Psi
        self.PG = Psi.T @ G
        self.GG = G.T @ G
        self.wu2, self.wdu2, self.Np = wu2, wdu2, Np
        self.nz = nz
        self.lo = np.tile(prob.u_lo, Nc)
        self.hi = np.tile(prob.u_hi, Nc)
        self.build_s = time.perf_counter() - t0
        q0 = self.fc.copy()
        self.solver_name = solver
        self.solver: DaqpSolver | OsqpSolver
        if solver == "daqp":
            self.solver = DaqpSolver(self.H, q0, self.lo, self.hi, settings)
        elif solver == "osqp":
            import scipy.sparse as sp  # noqa: PLC0415 - only OSQP takes sparse matrices (see OsqpSolver: ~0.2 s)

            P = sp.csc_matrix(np.triu(self.H))
            self.solver = OsqpSolver(P, q0, sp.identity(self.n_var, format="csc"), self.lo,
                                     self.hi, settings)
        else:
            raise ValueError(f"CondensedQp: solver {solver!r} is not 'daqp' or 'osqp'")

    def linear_term(self, x0: np.ndarray, d: np.ndarray, r: float, u_ss: np.ndarray,
                    u_prev: np.ndarray) -> np.ndarray:
        return self.F @ x0 + self.Fd @ d + self.fr * r + self.fc + self.Fus @ u_ss + self.Fup @ u_prev

    def constant_term(self, x0: np.ndarray, d: np.ndarray, r: float, u_ss: np.ndarray,
                      u_prev: np.ndarray) -> float:
        c = np.concatenate([np.asarray(d, dtype=float).reshape(-1), [r, 1.0]])
        return float(x0 @ self.Qxx @ x0 + 2.0 * (x0 @ (self.PG @ c)) + c @ self.GG @ c
                     + self.wu2 * self.Np * (u_ss @ u_ss) + self.wdu2 * (u_prev @ u_prev))

    def solve(self, x0: np.ndarray, d: np.ndarray, r: float, u_ss: np.ndarray,
              u_prev: np.ndarray, U_warm: np.ndarray | None) -> QpResult:
        q = self.linear_term(x0, d, r, u_ss, u_prev)
        c0 = self.constant_term(x0, d, r, u_ss, u_prev)
        xw = None if U_warm is None else np.asarray(U_warm, dtype=float).reshape(-1)
        run = self.solver.solve(q, x_warm=xw)
        res = _result(run, self.solver_name, c0)
        if run.x is not None:
            res.U = run.x.reshape(-1, self.nu)
        return res

    def unconstrained(self, x0: np.ndarray, d: np.ndarray, r: float, u_ss: np.ndarray,
                      u_prev: np.ndarray) -> np.ndarray:
        """Closed-form minimiser without bounds: ``H U = -q`` (numpy)."""
        q = self.linear_term(x0, d, r, u_ss, u_prev)
        return np.linalg.solve(self.H, -q).reshape(-1, self.nu)


class SparseQp:
    """States + inputs QP: variables ``[x_1..x_Np, U]`` (``Np*n + Nc*nu``), dynamics as equality
    constraints ``x_{i+1} - A x_i - B u_i = E d`` (the first row block carries ``A x0 + E d``).
    This is where the model size ``q`` enters the problem size. Solved by OSQP.
    """

    solver_name = "osqp"

    def __init__(self, prob: QpProblem, settings: dict) -> None:
        import scipy.sparse as sp  # noqa: PLC0415 - the sparse formulation's own (see OsqpSolver: ~0.2 s)

        t0 = time.perf_counter()
        A, B, E, Cz = prob.A, prob.B, prob.E, prob.Cz
        Np, Nc = prob.n_pred, prob.n_ctrl
        n, nu = B.shape
        self.n, self.nu, self.Np, self.Nc = n, nu, Np, Nc
        self.nx = Np * n
        self.n_var = self.nx + Nc * nu
        self.A, self.B, self.E = A, B, E.reshape(n, -1)
        Iu = np.eye(nu)
        Tb = np.kron(blocking_matrix(Np, Nc), Iu)
        D = np.kron(difference_matrix(Nc), Iu)
        wu2, wdu2 = prob.w_input**2, prob.w_input_rate**2
        self.wu2, self.wdu2 = wu2, wdu2
        Qs = Cz.T @ Cz
        Px = sp.kron(sp.identity(Np), sp.csc_matrix(Qs))
        Pu = sp.csc_matrix(wu2 * (Tb.T @ Tb) + wdu2 * (D.T @ D))
        P = sp.block_diag([Px, Pu], format="csc")
        self.P = P
        # linear term blocks
        self.qx_r = -np.tile(Cz.T @ prob.zv, Np)
        self.qx_c = -np.tile(Cz.T @ prob.zc, Np)
        ones_u = np.kron(np.ones((Np, 1)), Iu)
        e1 = np.zeros((Nc * nu, nu))
        e1[:nu] = Iu
        self.Fus = -wu2 * (Tb.T @ ones_u)
        self.Fup = -wdu2 * (D.T @ e1)
        zv, zc = prob.zv, prob.zc
        self.zz = np.array([[zv @ zv, zv @ zc], [zc @ zv, zc @ zc]]) * Np
        # equality: [I - S(x)A, -Tb(x)B]
        S = sp.eye(Np, k=-1)
        Ax = sp.identity(self.nx) - sp.kron(S, sp.csr_matrix(A))
        TbB = sp.kron(sp.csr_matrix(blocking_matrix(Np, Nc)), sp.csr_matrix(B))
        Aeq = sp.hstack([Ax, -TbB])
        Abox = sp.hstack([sp.csr_matrix((Nc * nu, self.nx)), sp.identity(Nc * nu)])
        Acon = sp.vstack([Aeq, Abox], format="csc")
        Acon.eliminate_zeros()
        self.Acon = Acon
        self.lo_u = np.tile(prob.u_lo, Nc)
        self.hi_u = np.tile(prob.u_hi, Nc)
        self.build_s = time.perf_counter() - t0
        l0, u0 = self._bounds(np.zeros(n), np.zeros(self.E.shape[1]))
        q0 = np.concatenate([self.qx_c, np.zeros(Nc * nu)])
        self.solver = OsqpSolver(P, q0, Acon, l0, u0, settings)

    def _bounds(self, x0: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        beq = np.tile(self.E @ d, self.Np)
        beq[: self.n] += self.A @ x0
        lo = np.concatenate([beq, self.lo_u])
        hi = np.concatenate([beq, self.hi_u])
        return lo, hi

    def solve(self, x0: np.ndarray, d: np.ndarray, r: float, u_ss: np.ndarray,
              u_prev: np.ndarray, U_warm: np.ndarray | None,
              X_warm: np.ndarray | None = None) -> QpResult:
        q = np.concatenate([self.qx_r * r + self.qx_c, self.Fus @ u_ss + self.Fup @ u_prev])
        lo, hi = self._bounds(x0, d)
        c = np.array([r, 1.0])
        c0 = float(c @ self.zz @ c + self.wu2 * self.Np * (u_ss @ u_ss)
                   + self.wdu2 * (u_prev @ u_prev))
        xw = None
        if U_warm is not None:
            Uw = np.asarray(U_warm, dtype=float).reshape(-1, self.nu)
            if X_warm is None:
                X_warm = self.simulate(x0, d, Uw)
            xw = np.concatenate([np.asarray(X_warm).reshape(-1), Uw.reshape(-1)])
        run = self.solver.solve(q, lo, hi, x_warm=xw)
        res = _result(run, "osqp", c0)
        if run.x is not None:
            res.U = run.x[self.nx :].reshape(-1, self.nu)
        return res

    def simulate(self, x0: np.ndarray, d: np.ndarray, U: np.ndarray) -> np.ndarray:
        """States x_1..x_Np under the (Nc, nu) plan U with the last input held: (Np, n)."""
        X = np.empty((self.Np, self.n))
        x = x0
        Ed = self.E @ d
        for i in range(self.Np):
            u = U[min(i, self.Nc - 1)]
            x = self.A @ x + self.B @ u + Ed
            X[i] = x
        return X
