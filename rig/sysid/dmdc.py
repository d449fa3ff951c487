"""DMDc with time-delay embedding (Proctor, Brunton and Kutz 2016), as in the thesis.

    model = fit_dmdc(y, u, q=50, p=None, ts_s=0.03)   # y (N, ny), u (N, nu), resampled to ts_s

Method. x_k = [y_k; ...; y_{k-q+1}] (n = q*ny), Omega = [X; U] with snapshots as columns
(see rig.sysid.embedding). Omega = W S V^T is truncated at rank p (p=None: the numerical
rank, i.e. full rank), and only the newest-output rows are regressed:

    [A_y | B_y] = Y' V_p S_p^-1 W_p^T,   Y' = [y_q .. y_{N-1}] (the newest block of X').

A = [A_y; I_{n-ny} 0] (shift structure: the delayed blocks move down one), B = [B_y; 0].

Means. The model works in deviation coordinates. By default the means of the training y and
u are removed inside and stored in the model (y_mean, u_mean); pass `y_mean`/`u_mean`
(e.g. zeros for data that is already centred, or an operating point) to override. If the data
means are not an equilibrium of the plant, the missing affine term leaves a small bias; the
thesis has the same behaviour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rig.sysid.embedding import as_2d, snapshots
from rig.sysid.metrics import evaluate, nmae
from rig.sysid.model import LinearModel, output_selector

__all__ = ["DmdcProblem", "default_names", "delay_form", "evaluate", "fit_dmdc", "nmae",
           "numerical_rank"]  # fmt: skip


def numerical_rank(s: NDArray[np.float64], shape: tuple[int, int]) -> int:
    """Rank from singular values with NumPy's matrix_rank tolerance (s_max * max(shape) * eps)."""
    if s.size == 0 or s[0] == 0:
        return 0
    tol = s[0] * max(shape) * np.finfo(np.float64).eps
    return int(np.count_nonzero(s > tol))


def default_names(ny: int, nu: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The rig's names for the 1-axis form, or y0.. / u0.. otherwise."""
    outputs = ("v_n", "swing_n") if ny == 2 else tuple(f"y{i}" for i in range(ny))
    inputs = ("acc_sp_n",) if nu == 1 else tuple(f"u{i}" for i in range(nu))
    return outputs, inputs


def delay_form(
    A_y: NDArray[np.float64], B_y: NDArray[np.float64], q: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Full (A, B) from the regressed top rows: shift structure below, B zero below the top."""
    ny = A_y.shape[0]
    n = q * ny
    A = np.zeros((n, n))
    A[:ny] = A_y
    A[ny:, : n - ny] = np.eye(n - ny)
    B = np.zeros((n, B_y.shape[1]))
    B[:ny] = B_y
    return A, B


@dataclass
class _Centred:
    y: NDArray[np.float64]
    u: NDArray[np.float64]
    y_mean: NDArray[np.float64]
    u_mean: NDArray[np.float64]


def _centre(
    y: ArrayLike, u: ArrayLike, y_mean: ArrayLike | None, u_mean: ArrayLike | None
) -> _Centred:
    y2, u2 = as_2d(y, "y"), as_2d(u, "u")
    if y2.shape[0] != u2.shape[0]:
        raise ValueError(f"y has {y2.shape[0]} samples but u has {u2.shape[0]}")
    ym = y2.mean(axis=0) if y_mean is None else np.asarray(y_mean, dtype=np.float64).reshape(-1)
    um = u2.mean(axis=0) if u_mean is None else np.asarray(u_mean, dtype=np.float64).reshape(-1)
    if ym.shape != (y2.shape[1],) or um.shape != (u2.shape[1],):
        raise ValueError(f"y_mean/u_mean: expected shapes ({y2.shape[1]},)/({u2.shape[1]},)")
    return _Centred(y=y2 - ym, u=u2 - um, y_mean=ym, u_mean=um)


class DmdcProblem:
    """One SVD of Omega for a given q; `solve(p)` is then cheap (used by the Pareto search)."""

    def __init__(self, y_c: NDArray[np.float64], u_c: NDArray[np.float64], q: int) -> None:
        snap = snapshots(y_c, u_c, q)
        omega = np.vstack([snap.X, snap.U])
        self.q, self.ny, self.nu, self.m = q, snap.ny, snap.nu, snap.m
        self.W, self.s, Vt = np.linalg.svd(omega, full_matrices=False)
        self.rank = numerical_rank(self.s, omega.shape)
        self._YV = snap.Y_next @ Vt.T  # (ny, r): Y' V, so Y' pinv_p = (YV_p / s_p) W_p^T

    def solve(self, p: int | None) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
        """(A_y, B_y, p_used) for rank p (None: the numerical rank)."""
        p_used = self.rank if p is None else int(p)
        if not 1 <= p_used <= self.rank:
            raise ValueError(
                f"p = {p_used} is outside 1 .. {self.rank} (the rank of Omega for q = {self.q})"
            )
        G = (self._YV[:, :p_used] / self.s[:p_used]) @ self.W[:, :p_used].T
        n = self.q * self.ny
        return G[:, :n], G[:, n:], p_used


def fit_dmdc(
    y: ArrayLike,
    u: ArrayLike,
    q: int,
    p: int | None = None,
    *,
    ts_s: float,
    output_names: Sequence[str] | None = None,
    input_names: Sequence[str] | None = None,
    y_mean: ArrayLike | None = None,
    u_mean: ArrayLike | None = None,
    sources: list[dict[str, str]] | None = None,
) -> LinearModel:
    """DMDc of order q (n = q*ny) and SVD rank p from y (N, ny) and u (N, nu) sampled at ts_s."""
    data = _centre(y, u, y_mean, u_mean)
    problem = DmdcProblem(data.y, data.u, q)
    A_y, B_y, p_used = problem.solve(p)
    return _model(problem, A_y, B_y, p_used, data, ts_s, output_names, input_names, sources,
                  "dmdc", {})  # fmt: skip


def _model(
    problem: Any,
    A_y: NDArray[np.float64],
    B_y: NDArray[np.float64],
    p_used: int,
    data: _Centred,
    ts_s: float,
    output_names: Sequence[str] | None,
    input_names: Sequence[str] | None,
    sources: list[dict[str, str]] | None,
    method: str,
    extra_fit: dict[str, Any],
    A: NDArray[np.float64] | None = None,
    B: NDArray[np.float64] | None = None,
) -> LinearModel:
    q, ny, nu = problem.q, problem.ny, problem.nu
    if A is None or B is None:
        A, B = delay_form(A_y, B_y, q)
    outs, ins = default_names(ny, nu)
    return LinearModel(
        A=A,
        B=B,
        C=output_selector(ny, q),
        ts_s=ts_s,
        q=q,
        p=p_used,
        ny=ny,
        nu=nu,
        method=method,
        output_names=tuple(output_names) if output_names is not None else outs,
        input_names=tuple(input_names) if input_names is not None else ins,
        y_mean=data.y_mean,
        u_mean=data.u_mean,
        fit={"train": {"n_snapshots": problem.m, "omega_rank": problem.rank, **extra_fit}},
        sources=list(sources or []),
    )
