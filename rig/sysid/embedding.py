"""Time-delay embedding and the snapshot matrices of DMDc / HAVOKc.

Indexing (0-based sample index k, y of shape (N, ny), u of shape (N, nu)):

- The delay state at time k is x_k = [y_k; y_{k-1}; ...; y_{k-q+1}] (newest first, n = q*ny).
  It exists for k = q-1 .. N-1.
- `delay_embed(y, q)` returns X of shape (N-q+1, q*ny) whose row j is x_{j+q-1}, i.e.
  [y_{j+q-1}; y_{j+q-2}; ...; y_j]. Block i of a row (columns i*ny:(i+1)*ny) is the output
  delayed by i samples.
- `snapshots(y, u, q)` returns the matrices of the regression x_{k+1} = A x_k + B u_k with
  *columns* as snapshots (the DMD convention): column j is time k = q-1+j, for
  k = q-1 .. N-2, so there are m = N-q columns:
  X[:, j] = x_k, X_next[:, j] = x_{k+1}, U[:, j] = u_k, Y_next[:, j] = y_{k+1}.

Example (ny = 1, q = 2, y = [0, 1, 2, 3]):
  delay_embed -> [[1, 0], [2, 1], [3, 2]];
  snapshots   -> X = [[1, 2], [0, 1]], X_next = [[2, 3], [1, 2]], U = [[u_1, u_2]].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Snapshots", "as_2d", "delay_embed", "hankel", "snapshots", "stack_state"]


def as_2d(a: ArrayLike, name: str) -> NDArray[np.float64]:
    """`a` as a float (N, k) array; a 1-D array becomes one column."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name}: expected shape (N,) or (N, k), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def delay_embed(y: ArrayLike, q: int) -> NDArray[np.float64]:
    """Rows are delay states, newest first: row j = [y_{j+q-1}; ...; y_j], shape (N-q+1, q*ny)."""
    y2 = as_2d(y, "y")
    n_samples, ny = y2.shape
    if q < 1:
        raise ValueError(f"q: expected an integer >= 1, got {q}")
    if n_samples < q:
        raise ValueError(f"y: {n_samples} samples are fewer than q = {q}")
    rows = n_samples - q + 1
    out = np.empty((rows, q * ny))
    for lag in range(q):
        # block `lag` of row j is y_{j+q-1-lag}
        out[:, lag * ny : (lag + 1) * ny] = y2[q - 1 - lag : n_samples - lag]
    return out


def hankel(y: ArrayLike, q: int) -> NDArray[np.float64]:
    """The Hankel matrix of delay states as columns: shape (q*ny, N-q+1), column j = x_{j+q-1}."""
    return delay_embed(y, q).T


def stack_state(y_hist: ArrayLike, q: int) -> NDArray[np.float64]:
    """x from the q most recent rows of a chronological history (oldest first): shape (q*ny,)."""
    y2 = as_2d(y_hist, "y_hist")
    if y2.shape[0] < q:
        raise ValueError(f"y_hist: {y2.shape[0]} samples are fewer than q = {q}")
    return y2[::-1][:q].reshape(-1)


@dataclass(frozen=True)
class Snapshots:
    """Snapshot matrices, columns = time. Column j is sample k = k0 + j (k0 = q-1).

    X (n, m): x_k; X_next (n, m): x_{k+1}; U (nu, m): u_k; Y_next (ny, m): y_{k+1}.
    """

    X: NDArray[np.float64]
    X_next: NDArray[np.float64]
    U: NDArray[np.float64]
    Y_next: NDArray[np.float64]
    q: int
    ny: int
    nu: int
    k0: int

    @property
    def m(self) -> int:
        """Number of snapshot pairs (N - q)."""
        return int(self.X.shape[1])


def snapshots(y: ArrayLike, u: ArrayLike, q: int) -> Snapshots:
    """(X, X', U) for x_{k+1} = A x_k + B u_k over k = q-1 .. N-2 (see the module docstring)."""
    y2 = as_2d(y, "y")
    u2 = as_2d(u, "u")
    if y2.shape[0] != u2.shape[0]:
        raise ValueError(f"y has {y2.shape[0]} samples but u has {u2.shape[0]}")
    if y2.shape[0] < q + 1:
        raise ValueError(f"y: {y2.shape[0]} samples are too few for q = {q} (need q + 1)")
    ny = y2.shape[1]
    hank = hankel(y2, q)  # columns k = q-1 .. N-1
    X = hank[:, :-1]
    X_next = hank[:, 1:]
    U = u2[q - 1 : -1].T.copy()
    return Snapshots(
        X=X, X_next=X_next, U=U, Y_next=X_next[:ny], q=q, ny=ny, nu=u2.shape[1], k0=q - 1
    )
