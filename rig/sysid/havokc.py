"""HAVOKc: Hankel alternative view of Koopman with control, in the thesis's form.

    model = fit_havokc(y, u, q=50, p=60, ts_s=0.03)

Method (means removed as in rig.sysid.dmdc):
1. Omega = [H; Upsilon], H the Hankel matrix of delay states x_k (columns k = q-1 .. N-1)
   and Upsilon the aligned inputs u_k. Truncated SVD Omega ~ W_p S_p V_p^T; the v
   coordinates of a snapshot are v_k = S_p^-1 W_p^T [x_k; u_k] (the columns of V_p^T).
2. Regression in v: G = V2 pinv(V1) (p x p), V1/V2 the v columns at k and k+1.
3. Eigenvalues of G with |lambda| >= 1 are pulled inside the unit circle
   (`stabilise="scale"`: lambda -> radius * lambda/|lambda|, the phase and so the frequency
   are kept; `"reflect"`: lambda -> 1/conj(lambda), capped at `radius`); G is rebuilt from
   its eigenvectors.
4. Mapped back: M = (W_p S_p) G (S_p^-1 W_p^T) on [x; u]; the top ny rows give A_y = M[:ny, :n]
   and B_y = M[:ny, n:]; the lower rows of A are reset to the shift, B to zero there.
5. Resetting rows can move eigenvalues again, so the final A is checked; any |lambda| >= 1
   is moved to the same target by an exact partial pole placement that changes only the
   top ny rows (the shift structure and every other eigenvalue are kept). If that fails
   numerically, all top-row delay blocks i are scaled by r^(i+1), which scales every
   eigenvalue by r (exact, structure-preserving). What was done is in fit["train"].
At full rank (p = n + nu) and without stabilisation this equals DMDc.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rig.sysid.dmdc import _centre, _model, delay_form, numerical_rank
from rig.sysid.embedding import as_2d, hankel
from rig.sysid.model import LinearModel

__all__ = ["HavokcProblem", "fit_havokc", "pull_inside", "stabilise_delay_form"]

Stabilise = Literal["scale", "reflect"]


def pull_inside(lam: NDArray[np.complex128], radius: float, mode: Stabilise) -> NDArray:
    """Targets for eigenvalues on or outside the unit circle (others unchanged)."""
    lam = np.asarray(lam, dtype=np.complex128)
    mag = np.abs(lam)
    out = lam.copy()
    bad = mag >= 1.0
    if mode == "scale":
        out[bad] = radius * lam[bad] / mag[bad]
    elif mode == "reflect":
        refl = 1.0 / np.conj(lam[bad])
        too_big = np.abs(refl) > radius
        refl[too_big] = radius * refl[too_big] / np.abs(refl[too_big])
        out[bad] = refl
    else:
        raise ValueError(f"stabilise: expected 'scale' or 'reflect', got {mode!r}")
    return out


def _stabilise_dense(G: NDArray[np.float64], radius: float, mode: Stabilise) -> tuple[NDArray, int]:
    lam, V = np.linalg.eig(G)
    bad = np.abs(lam) >= 1.0
    if not bad.any():
        return G, 0
    new = pull_inside(lam, radius, mode)
    try:
        G2 = np.real(np.linalg.solve(V.T, (V * new).T).T)  # V diag(new) V^-1
    except np.linalg.LinAlgError:
        G2 = G * (radius / np.max(np.abs(lam)))  # defective G: scale the whole spectrum
    return G2, int(bad.sum())


def _partial_placement(
    A: NDArray[np.float64], ny: int, radius: float, mode: Stabilise
) -> NDArray | None:
    """Move |lambda| >= 1 of a delay-form A by changing its top ny rows only; None on failure."""
    import scipy.linalg  # noqa: PLC0415 - HAVOK's fit only: scipy.linalg costs ~0.1 s of every run's start-up

    lam, vl = scipy.linalg.eig(A, left=True, right=False)
    idx = np.flatnonzero(np.abs(lam) >= 1.0)
    if idx.size == 0:
        return A
    lam_s = lam[idx]
    mu = pull_inside(lam_s, radius, mode)
    R = vl[:, idx].conj().T  # rows r_i with r_i A = lambda_i r_i
    diffs = lam_s[:, None] - lam_s[None, :]
    np.fill_diagonal(diffs, 1.0)
    if np.min(np.abs(diffs)) < 1e-9:
        return None  # repeated unstable eigenvalues: the rank-one formula does not apply
    best: tuple[float, NDArray] | None = None
    for b in [*np.eye(ny), np.ones(ny) / np.sqrt(ny)]:
        c = R[:, :ny] @ b
        score = float(np.min(np.abs(c)))
        if best is None or score > best[0]:
            best = (score, b)
    assert best is not None
    score, b = best
    if score < 1e-12:
        return None
    c = R[:, :ny] @ b
    # A' = A + (E1 b)(g R): on the left-invariant rows, Lambda + c g has eigenvalues mu
    g = -np.prod(lam_s[:, None] - mu[None, :], axis=1) / (c * np.prod(diffs, axis=1))
    A2 = A.copy()
    A2[:ny] += np.outer(b, np.real(g @ R))
    if not np.all(np.isfinite(A2)) or np.max(np.abs(np.linalg.eigvals(A2))) >= 1.0:
        return None
    return A2


def stabilise_delay_form(
    A: NDArray[np.float64], q: int, ny: int, radius: float = 0.999, mode: Stabilise = "scale"
) -> tuple[NDArray[np.float64], dict[str, object]]:
    """Return A (delay form) with all |lambda| < 1, changing only its top ny rows, and a report."""
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    if rho < 1.0:
        return A, {"final_moved": 0, "final_scale": None}
    n_bad = int(np.count_nonzero(np.abs(np.linalg.eigvals(A)) >= 1.0))
    placed = _partial_placement(A, ny, radius, mode)
    if placed is not None:
        return placed, {"final_moved": n_bad, "final_scale": None}
    r = radius / rho
    A2 = A.copy()
    for i in range(q):
        A2[:ny, i * ny : (i + 1) * ny] *= r ** (i + 1)
    return A2, {"final_moved": n_bad, "final_scale": r}


class HavokcProblem:
    """One SVD of [H; Upsilon] for a given q; `solve(p)` is then cheap."""

    def __init__(self, y_c: NDArray[np.float64], u_c: NDArray[np.float64], q: int) -> None:
        y2, u2 = as_2d(y_c, "y"), as_2d(u_c, "u")
        if y2.shape[0] < q + 2:
            raise ValueError(f"y: {y2.shape[0]} samples are too few for q = {q}")
        H = hankel(y2, q)
        omega = np.vstack([H, u2[q - 1 :].T])
        self.q, self.ny, self.nu = q, y2.shape[1], u2.shape[1]
        self.m = omega.shape[1] - 1
        self.W, self.s, self.Vt = np.linalg.svd(omega, full_matrices=False)
        self.rank = numerical_rank(self.s, omega.shape)

    def solve(
        self, p: int | None, radius: float = 0.999, stabilise: Stabilise = "scale"
    ) -> tuple[NDArray, NDArray, int, dict[str, object]]:
        """(A, B, p_used, report) in delay form with every eigenvalue inside the unit circle."""
        p_used = self.rank if p is None else int(p)
        if not 1 <= p_used <= self.rank:
            raise ValueError(
                f"p = {p_used} is outside 1 .. {self.rank} (the rank of [H; U] for q = {self.q})"
            )
        if not 0.0 < radius < 1.0:
            raise ValueError(f"radius: expected 0 < radius < 1, got {radius}")
        Z = self.Vt[:p_used]
        G = np.linalg.lstsq(Z[:, :-1].T, Z[:, 1:].T, rcond=None)[0].T
        G, v_moved = _stabilise_dense(G, radius, stabilise)
        Wp, sp = self.W[:, :p_used], self.s[:p_used]
        n, ny = self.q * self.ny, self.ny
        top = ((Wp[:ny] * sp) @ G) @ (Wp.T / sp[:, None])  # top ny rows of M
        A, B = delay_form(top[:, :n], top[:, n:], self.q)
        A, report = stabilise_delay_form(A, self.q, ny, radius, stabilise)
        return A, B, p_used, {"v_moved": v_moved, **report}


def fit_havokc(
    y: ArrayLike,
    u: ArrayLike,
    q: int,
    p: int | None,
    *,
    ts_s: float,
    radius: float = 0.999,
    stabilise: Stabilise = "scale",
    output_names: Sequence[str] | None = None,
    input_names: Sequence[str] | None = None,
    y_mean: ArrayLike | None = None,
    u_mean: ArrayLike | None = None,
    sources: list[dict[str, str]] | None = None,
) -> LinearModel:
    """HAVOKc of order q and SVD rank p (None: numerical rank); see the module docstring."""
    data = _centre(y, u, y_mean, u_mean)
    problem = HavokcProblem(data.y, data.u, q)
    A, B, p_used, report = problem.solve(p, radius, stabilise)
    return _model(problem, A[: problem.ny], B[: problem.ny], p_used, data, ts_s, output_names,
                  input_names, sources, "havokc", {**report, "radius": radius,
                  "stabilise": stabilise}, A=A, B=B)  # fmt: skip
