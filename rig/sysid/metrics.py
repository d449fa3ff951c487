"""Prediction-error metrics: NMAE and the open-loop evaluation of a model on a test window.

    pred = open_loop(model, y_test, u_test)    # OpenLoopPrediction (t index, truth, prediction)
    metrics = evaluate(model, y_test, u_test)  # {"nmae": {"v_n": ..}, "nmae_mean": .., ...}

The prediction is open loop, as in the thesis: the initial state is built from the first q
samples of the window (x_{q-1}), then only the input drives the model; y_{q} .. y_{N-1} are
predicted from u_{q-1} .. u_{N-2} and compared with the measurement.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rig.sysid.embedding import as_2d
from rig.sysid.model import LinearModel

__all__ = ["OpenLoopPrediction", "evaluate", "nmae", "open_loop"]


def nmae(y_true: ArrayLike, y_pred: ArrayLike) -> NDArray[np.float64]:
    """Mean |error| / (max - min of y_true), per output column: shape (ny,).

    An output with zero range gives NaN; a non-finite prediction gives inf.
    """
    yt = np.asarray(y_true, dtype=np.float64)
    yp = np.asarray(y_pred, dtype=np.float64)
    if yt.ndim == 1:
        yt, yp = yt[:, None], yp.reshape(-1, 1)
    if yt.shape != yp.shape:
        raise ValueError(f"y_true has shape {yt.shape} but y_pred has {yp.shape}")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        err = np.abs(yt - yp)
        mae = np.where(np.all(np.isfinite(yp), axis=0), err.mean(axis=0), np.inf)
        span = yt.max(axis=0) - yt.min(axis=0)
        return np.where(span > 0, mae / np.where(span > 0, span, 1.0), np.nan)


@dataclass(frozen=True)
class OpenLoopPrediction:
    """Open-loop prediction over a window. index: sample indices (into the window) of rows."""

    index: NDArray[np.int64]
    y_true: NDArray[np.float64]
    y_pred: NDArray[np.float64]


def open_loop(model: LinearModel, y: ArrayLike, u: ArrayLike) -> OpenLoopPrediction:
    """Predict y[q:] from the first q samples of y and the inputs u[q-1:-1] (physical units)."""
    y2, u2 = as_2d(y, "y"), as_2d(u, "u")
    if y2.shape[0] != u2.shape[0]:
        raise ValueError(f"y has {y2.shape[0]} samples but u has {u2.shape[0]}")
    q = model.q
    if y2.shape[0] < q + 1:
        raise ValueError(f"y: {y2.shape[0]} samples are too few for q = {q}")
    x0 = model.initial_state(y2[:q])
    y_pred = model.predict(x0, u2[q - 1 : -1])
    return OpenLoopPrediction(index=np.arange(q, y2.shape[0]), y_true=y2[q:], y_pred=y_pred)


def evaluate(model: LinearModel, y: ArrayLike, u: ArrayLike) -> dict[str, Any]:
    """Open-loop NMAE on (y, u): {"nmae": {name: value}, "nmae_mean", "n_predicted"}."""
    pred = open_loop(model, y, u)
    err = nmae(pred.y_true, pred.y_pred)
    return {
        "nmae": {name: float(v) for name, v in zip(model.output_names, err)},
        "nmae_mean": float(np.mean(err)),
        "n_predicted": int(pred.y_true.shape[0]),
    }
