"""Tests of the delay-model Kalman filter (rig/control/observer.py) and its use in the MPC."""

from __future__ import annotations

import numpy as np
import pytest

from rig.control.mpc import MpcController
from rig.control.mpc_config import MpcConfig, MpcConfigError
from rig.control.observer import DelayKalman, ObserverError
from tests.test_mpc import Plant, fit_delay_model


def test_kalman_filters_noise_and_estimates_input_bias() -> None:
    model, _ = fit_delay_model(6)
    E = model.B.copy()  # input disturbance
    kf = DelayKalman(model.A, model.B, E, 2, meas_std=[0.01, 0.002], proc_std=[1e-4, 1e-5],
                     dist_std=[1e-3])
    assert kf.gains.closed_loop_radius < 1.0
    rng = np.random.default_rng(0)
    p = Plant()
    bias = 0.3  # m/s^2 acceleration bias, unknown to the filter
    err_raw, err_kf = [], []
    u = 0.0
    for k in range(3000):
        u = 0.5 * np.sin(0.01 * k)
        y_true = p.step(u + bias)
        y = y_true + rng.standard_normal(2) * [0.01, 0.002]
        x, d = kf.update(y - model.y_mean, np.array([u]) - model.u_mean)
        if k > 1500:
            err_raw.append(y - y_true)
            err_kf.append(x[:2] + model.y_mean - y_true)
    err_raw, err_kf = np.array(err_raw), np.array(err_kf)
    assert np.all(err_kf.std(axis=0) < 0.5 * err_raw.std(axis=0))
    assert d[0] == pytest.approx(bias, abs=0.05)


def test_kalman_rejects_bad_std() -> None:
    model, _ = fit_delay_model(4)
    with pytest.raises(ObserverError):
        DelayKalman(model.A, model.B, model.B, 2, meas_std=[0.0, 0.01], proc_std=[1e-3, 1e-3],
                    dist_std=[1e-3])
    with pytest.raises(MpcConfigError):
        MpcController(model, MpcConfig(estimator="kalman", proc_std=(1e-3,)))
    with pytest.raises(MpcConfigError):
        MpcController(model, MpcConfig(estimator="history", disturbance_model="input"))


def test_mpc_kalman_offset_free_under_bias() -> None:
    model, _ = fit_delay_model(6)
    cfg = MpcConfig(estimator="kalman", disturbance_model="input", meas_std=(0.01, 0.002),
                    proc_std=(1e-3, 1e-4), dist_std=3e-3, solve_time_limit_frac=0)
    mpc = MpcController(model, cfg)
    rng = np.random.default_rng(1)
    p = Plant()
    y = p.y()
    vs = []
    for k in range(600):
        out = mpc.update(k * 30_000_000, y + rng.standard_normal(2) * [0.01, 0.002], 1.0)
        # 0.3 m/s^2 bias on the applied acceleration (thrust/mean mismatch): what E = B models.
        # A force acting on v alone (Plant.step(u, w)) leans the swing differently from an
        # input, so "input" leaves an offset there (see the rig/control/mpc.py docstring).
        y = p.step(out.u + 0.3)
        vs.append(y[0])
    assert np.mean(vs[-100:]) == pytest.approx(1.0, abs=0.02)
