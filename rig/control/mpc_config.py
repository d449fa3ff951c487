"""The swing-damping MPC's configuration: its settings, the model it needs, and their checks.

    cfg = MpcConfig(ts_s=0.03, horizon_s=8.0)
    validate(model, cfg)          # raises MpcConfigError naming the field
    n = horizon_steps(cfg.horizon_s, cfg.ts_s, "horizon_s")

``MpcConfig``'s fields are explained in rig/control/mpc.py (cost, offset-free scheme, Kalman
estimator, solver, deadline discipline); ``MpcController`` calls ``validate`` before it builds
anything. Pure: no zenoh, no sleeping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

from rig.control.qp_solvers import SOLVERS
from rig.errors import RigError

__all__ = ["DelayModel", "MpcConfig", "MpcConfigError", "horizon_steps", "validate"]


class MpcConfigError(RigError, ValueError):
    """An MPC configuration (or model) that cannot work: the message names the field."""


class DelayModel(Protocol):
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    ts_s: float
    q: int
    ny: int
    nu: int
    y_mean: np.ndarray
    u_mean: np.ndarray
    output_names: Any
    input_names: Any


@dataclass
class MpcConfig:
    ts_s: float = 0.03
    horizon_s: float = 8.0  # prediction horizon
    control_horizon_s: float = 4.0  # free moves; the input is held for the rest
    w_velocity: float = 1.5
    w_swing_rate: float = 15.0
    w_swing: float = 0.0
    w_input: float = 0.1
    w_input_rate: float = 10.0  # on the rate du/dt, stated as its weight on Du at rate_ref_ts_s
    rate_ref_ts_s: float = 0.03  # the sample time the input-rate weight is stated at (<= 0: per step)
    u_max: float = 5.0  # MPC_ACC_HOR_MAX, m/s^2, on the absolute input u + u_mean
    formulation: Literal["condensed", "sparse"] = "condensed"
    solver: Literal["daqp", "osqp"] = "daqp"  # daqp: condensed only
    solve_time_limit_frac: float = 0.5  # solver time_limit = frac * Ts (<= 0: no limit)
    warm_start: bool = True
    offset_free: bool = True
    disturbance_gain: float = 0.1  # L in d_k = d_{k-1} + L e_k
    disturbance_model: Literal["outputs", "velocity", "input"] = "outputs"  # see the module docstring
    estimator: Literal["history", "kalman"] = "history"  # see the module docstring
    meas_std: tuple[float, ...] = (0.01, 0.002)  # kalman: sensor noise std per output (y units)
    proc_std: tuple[float, ...] = (0.002, 0.001)  # kalman: model one-step error std per output
    dist_std: float = 0.01  # kalman: per-step random-walk std of d (input units for "input")
    eps_abs: float = 1e-4  # OSQP
    eps_rel: float = 1e-4  # OSQP
    max_iter: int = 4000  # OSQP max_iter, DAQP iter_limit
    polishing: bool = False
    check_termination: int = 10  # OSQP: check convergence every this many iterations
    adaptive_rho: bool = True  # OSQP: re-tune rho (and refactorise) during a solve
    velocity_index: int = 0  # index of v_n in y
    swing_index: int = 1  # index of swing_n in y
    horizon_rounding_tol: float = 0.01  # max relative rounding error of a horizon

    @property
    def w_du_step(self) -> float:
        """The weight on the per-step change Du that puts `w_input_rate` on the rate du/dt:
        (w Du)^2 with w = w_input_rate x rate_ref_ts_s / ts_s, so the cost per second of horizon
        is the same at every Ts (and today's at rate_ref_ts_s, the thesis's 30 ms)."""
        if self.rate_ref_ts_s <= 0:
            return self.w_input_rate
        return self.w_input_rate * (self.rate_ref_ts_s / self.ts_s)  # exactly w at the reference Ts

    def osqp_settings(self) -> dict:
        s: dict = {
            "verbose": False,
            "eps_abs": float(self.eps_abs),
            "eps_rel": float(self.eps_rel),
            "max_iter": int(self.max_iter),
            "polishing": bool(self.polishing),
            "warm_starting": bool(self.warm_start),
            "check_termination": int(self.check_termination),
            "adaptive_rho": bool(self.adaptive_rho),
        }
        if self.solve_time_limit_frac > 0:
            s["time_limit"] = float(self.solve_time_limit_frac * self.ts_s)
        return s

    def solver_settings(self) -> dict:
        """The settings for ``self.solver`` (DAQP: time limit, iteration limit, warm start)."""
        if self.solver == "osqp":
            return self.osqp_settings()
        s: dict = {"max_iter": int(self.max_iter), "warm_starting": bool(self.warm_start)}
        if self.solve_time_limit_frac > 0:
            s["time_limit"] = float(self.solve_time_limit_frac * self.ts_s)
        return s

def horizon_steps(horizon_s: float, ts_s: float, name: str, rel_tol: float = 0.01) -> int:
    """Round a horizon to whole steps; raise if that changes it by more than ``rel_tol``."""
    if not (math.isfinite(horizon_s) and horizon_s > 0):
        raise MpcConfigError(f"MpcConfig.{name}: must be a positive number of seconds, got {horizon_s}")
    steps = int(round(horizon_s / ts_s))
    if steps < 1:
        raise MpcConfigError(f"MpcConfig.{name}: {horizon_s} s is shorter than one step (ts {ts_s} s)")
    err = abs(steps * ts_s - horizon_s)
    if err > rel_tol * horizon_s + 1e-12:
        raise MpcConfigError(
            f"MpcConfig.{name}: {horizon_s} s is not a whole multiple of ts_s {ts_s} s "
            f"(nearest {steps} steps = {steps * ts_s:.6g} s, off by {100 * err / horizon_s:.2g} %)"
        )
    return steps


def validate(model: DelayModel, cfg: MpcConfig) -> None:
    """Refuse a configuration or model that cannot work: MpcConfigError names the field."""
    if not (math.isfinite(cfg.ts_s) and cfg.ts_s > 0):
        raise MpcConfigError(f"MpcConfig.ts_s: must be positive, got {cfg.ts_s}")
    if cfg.formulation not in ("condensed", "sparse"):
        raise MpcConfigError(
            f"MpcConfig.formulation: {cfg.formulation!r} is not 'condensed' or 'sparse'")
    if cfg.solver not in SOLVERS:
        raise MpcConfigError(f"MpcConfig.solver: {cfg.solver!r} is not 'daqp' or 'osqp'")
    if cfg.solver == "daqp" and cfg.formulation != "condensed":
        raise MpcConfigError(
            "MpcConfig.solver: 'daqp' solves the condensed formulation only; the sparse one "
            "needs solver='osqp'")
    for name in ("w_velocity", "w_swing_rate", "w_swing", "w_input", "w_input_rate"):
        w = getattr(cfg, name)
        if not (math.isfinite(w) and w >= 0):
            raise MpcConfigError(f"MpcConfig.{name}: must be >= 0, got {w}")
    if not (cfg.u_max > 0):
        raise MpcConfigError(f"MpcConfig.u_max: must be positive, got {cfg.u_max}")
    if cfg.disturbance_model not in ("outputs", "velocity", "input"):
        raise MpcConfigError(
            f"MpcConfig.disturbance_model: {cfg.disturbance_model!r} is not 'outputs', "
            f"'velocity' or 'input'")
    if cfg.estimator not in ("history", "kalman"):
        raise MpcConfigError(
            f"MpcConfig.estimator: {cfg.estimator!r} is not 'history' or 'kalman'")
    if cfg.estimator == "history" and cfg.disturbance_model == "input":
        raise MpcConfigError(
            "MpcConfig.disturbance_model: 'input' needs estimator='kalman' (the history "
            "estimator cannot separate an input disturbance from the one-step errors)")
    if not (0 < cfg.disturbance_gain <= 1):
        raise MpcConfigError(
            f"MpcConfig.disturbance_gain: must be in (0, 1], got {cfg.disturbance_gain}")
    if cfg.max_iter < 1:
        raise MpcConfigError(f"MpcConfig.max_iter: must be >= 1, got {cfg.max_iter}")
    mts = float(model.ts_s)
    if abs(mts - cfg.ts_s) > 1e-9 * max(1.0, cfg.ts_s):
        raise MpcConfigError(
            f"MpcConfig.ts_s: {cfg.ts_s} s differs from the model's ts_s {mts} s")
    q, ny, nu = int(model.q), int(model.ny), int(model.nu)
    n = q * ny
    A, B, C = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    if A.shape != (n, n) or B.shape != (n, nu) or C.shape != (ny, n):
        raise MpcConfigError(
            f"model: shapes A {A.shape}, B {B.shape}, C {C.shape} do not fit q={q}, ny={ny}, "
            f"nu={nu} (want A ({n},{n}), B ({n},{nu}), C ({ny},{n}))")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise MpcConfigError("model: A or B contains NaN/inf")
    if q < 2:
        raise MpcConfigError(f"model: q = {q}; the swing-rate cost needs q >= 2")
    if not np.allclose(C, np.eye(ny, n)):
        raise MpcConfigError("model: C is not [I 0]; the MPC needs the delay-embedded state")
    for name in ("velocity_index", "swing_index"):
        i = getattr(cfg, name)
        if not (0 <= i < ny):
            raise MpcConfigError(f"MpcConfig.{name}: {i} is not an output index (ny = {ny})")
    if cfg.velocity_index == cfg.swing_index:
        raise MpcConfigError("MpcConfig.velocity_index/swing_index: must differ")
