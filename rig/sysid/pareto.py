"""Grid search over (q, p), the Pareto front of model size against error, and its knee.

    points = pareto_search(y_tr, u_tr, y_te, u_te, qs=range(2, 71, 4),
                           ps=lambda q: range(2, 4 * q + 2, 4), method="dmdc", ts_s=0.03)
    front = pareto_front(points)            # size = n_states (q*ny) by default
    best = knee(front)
    plot_pareto(points, front, best, "pareto.png")

One SVD per q (DmdcProblem / HavokcProblem), then every p of that q is a cheap solve. p values
above the numerical rank of the data matrix for that q (at most q*ny + nu) are skipped. Each
point is scored by the open-loop NMAE on the test data (rig.sysid.metrics.evaluate); a model
whose prediction diverges scores inf and never enters the front.

Model size: `n_states` = q*ny (what the MPC's cost grows with, the default axis), `p` (the
SVD rank) or `n_params` = ny*(q*ny + nu) (the free entries of [A_y | B_y]).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rig.sysid.dmdc import DmdcProblem, _centre, _model
from rig.sysid.havokc import HavokcProblem
from rig.sysid.metrics import evaluate

__all__ = ["ParetoPoint", "knee", "pareto_front", "pareto_search", "plot_pareto",
           "plot_prediction"]  # fmt: skip

SizeKey = Literal["n_states", "p", "n_params"]


@dataclass(frozen=True)
class ParetoPoint:
    """One identified model: order q, rank p, sizes, test NMAE per output, fit time (s)."""

    q: int
    p: int
    n_states: int
    n_params: int
    nmae: tuple[float, ...]
    nmae_mean: float
    fit_time_s: float
    method: str

    def size(self, key: SizeKey = "n_states") -> int:
        """The model-size axis named by key."""
        return int(getattr(self, key))


def pareto_search(
    y_train: ArrayLike,
    u_train: ArrayLike,
    y_test: ArrayLike,
    u_test: ArrayLike,
    qs: Iterable[int],
    ps: Iterable[int] | Callable[[int], Iterable[int]],
    method: Literal["dmdc", "havokc"] = "dmdc",
    *,
    ts_s: float,
    progress: Callable[[ParetoPoint], None] | None = None,
) -> list[ParetoPoint]:
    """Fit every (q, p) of the grid (ps a list for all q, or a function of q), score on test."""
    if method not in ("dmdc", "havokc"):
        raise ValueError(f"method: expected 'dmdc' or 'havokc', got {method!r}")
    data = _centre(y_train, u_train, None, None)
    points: list[ParetoPoint] = []
    for q in qs:
        q = int(q)
        t0 = time.perf_counter()
        problem: DmdcProblem | HavokcProblem = (
            DmdcProblem(data.y, data.u, q) if method == "dmdc" else HavokcProblem(data.y, data.u, q)
        )
        svd_time = time.perf_counter() - t0
        p_list = ps(q) if callable(ps) else ps
        for p in sorted({int(p) for p in p_list}):
            if not 1 <= p <= problem.rank:
                continue
            t1 = time.perf_counter()
            if isinstance(problem, DmdcProblem):
                A_y, B_y, p_used = problem.solve(p)
                model = _model(problem, A_y, B_y, p_used, data, ts_s, None, None, None, "dmdc", {})
            else:
                A, B, p_used, rep = problem.solve(p)
                model = _model(problem, A[: problem.ny], B[: problem.ny], p_used, data, ts_s,
                               None, None, None, "havokc", rep, A=A, B=B)  # fmt: skip
            fit_time = svd_time + (time.perf_counter() - t1)
            metrics = evaluate(model, y_test, u_test)
            err = tuple(float(v) for v in metrics["nmae"].values())
            mean = float(np.mean(err)) if all(math.isfinite(e) for e in err) else math.inf
            point = ParetoPoint(
                q=q, p=p_used, n_states=model.n, n_params=model.ny * (model.n + model.nu),
                nmae=err, nmae_mean=mean, fit_time_s=fit_time, method=method,
            )  # fmt: skip
            points.append(point)
            if progress is not None:
                progress(point)
    return points


def pareto_front(points: Sequence[ParetoPoint], size: SizeKey = "n_states") -> list[ParetoPoint]:
    """Non-dominated points in (size, nmae_mean), both minimised; sorted by size.

    Of points with equal size and error only the first is kept; non-finite errors are dropped.
    """
    finite = [pt for pt in points if math.isfinite(pt.nmae_mean)]
    ordered = sorted(finite, key=lambda pt: (pt.size(size), pt.nmae_mean))
    front: list[ParetoPoint] = []
    best = math.inf
    for pt in ordered:
        if pt.nmae_mean < best:
            front.append(pt)
            best = pt.nmae_mean
    return front


def knee(front: Sequence[ParetoPoint], size: SizeKey = "n_states") -> ParetoPoint:
    """The front point farthest from the line joining its ends, in axes normalised to [0, 1].

    With fewer than three points there is no bend: the lowest-error point is returned.
    """
    if not front:
        raise ValueError("knee: the front is empty")
    pts = sorted(front, key=lambda pt: pt.size(size))
    if len(pts) < 3:
        return min(pts, key=lambda pt: pt.nmae_mean)
    xy = np.array([[pt.size(size), pt.nmae_mean] for pt in pts], dtype=np.float64)
    span = xy.max(axis=0) - xy.min(axis=0)
    span[span == 0] = 1.0
    z = (xy - xy.min(axis=0)) / span
    a, b = z[0], z[-1]
    d = b - a
    dist = np.abs(d[0] * (z[:, 1] - a[1]) - d[1] * (z[:, 0] - a[0])) / np.hypot(*d)
    return pts[int(np.argmax(dist))]


def _save(fig: object, path: str | os.PathLike[str]) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415 - matplotlib only when a plot is asked for

    FigureCanvasAgg(fig)  # type: ignore[arg-type]  # attaches itself to fig
    fig.savefig(os.fspath(path), dpi=120)  # type: ignore[attr-defined]  # matplotlib's Figure, typed as object here to keep the import lazy


def plot_pareto(
    points: Sequence[ParetoPoint],
    front: Sequence[ParetoPoint],
    knee_point: ParetoPoint | None,
    path: str | os.PathLike[str],
    size: SizeKey = "n_states",
) -> None:
    """Scatter of all models (mean test NMAE, log scale, against size), front and knee, as PNG."""
    from matplotlib.figure import Figure  # noqa: PLC0415 - Agg canvas, no pyplot global state

    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    ok = [pt for pt in points if math.isfinite(pt.nmae_mean)]
    if ok:
        ax.scatter([pt.size(size) for pt in ok], [pt.nmae_mean for pt in ok], s=10,
                   c=[pt.p for pt in ok], cmap="viridis", label="models (colour = p)")  # fmt: skip
    if front:
        ax.plot([pt.size(size) for pt in front], [pt.nmae_mean for pt in front], "r.-",
                label="Pareto front")  # fmt: skip
    if knee_point is not None:
        ax.plot([knee_point.size(size)], [knee_point.nmae_mean], "k*", ms=14,
                label=f"knee q={knee_point.q}, p={knee_point.p}")  # fmt: skip
    ax.set_yscale("log")
    labels = {"n_states": "states n = q ny", "p": "SVD rank p", "n_params": "parameters"}
    ax.set_xlabel(labels[size])
    ax.set_ylabel("mean test NMAE")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def plot_prediction(
    t: ArrayLike,
    y_true: ArrayLike,
    y_pred: ArrayLike,
    names: Sequence[str],
    path: str | os.PathLike[str],
    title: str | None = None,
) -> None:
    """Measured against open-loop predicted outputs, one panel per output (seed Fig. 7.18)."""
    from matplotlib.figure import Figure  # noqa: PLC0415 - matplotlib only when a plot is asked for

    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    yt: NDArray[np.float64] = np.asarray(y_true, dtype=np.float64).reshape(tt.size, -1)
    yp: NDArray[np.float64] = np.asarray(y_pred, dtype=np.float64).reshape(tt.size, -1)
    ny = yt.shape[1]
    fig = Figure(figsize=(8, 2.4 * ny + 0.6))
    axes = [fig.add_subplot(ny, 1, i + 1) for i in range(ny)]
    for i, ax in enumerate(axes):
        ax.plot(tt, yt[:, i], "b-", lw=1.0, label="measured")
        ax.plot(tt, yp[:, i], "r--", lw=1.0, label="model (open loop)")
        ax.set_ylabel(names[i] if i < len(names) else f"y{i}")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    _save(fig, path)
