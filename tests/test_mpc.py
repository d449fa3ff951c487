"""Tests of the swing-damping MPC core (rig/control/mpc.py, rig/control/mpc_qp.py).

The plant is a linear cart-pendulum-like system, discretised exactly (ZOH) at Ts = 30 ms:
state [a, v, theta, theta_dot]; the actual acceleration a lags the setpoint u (tau 50 ms),
v integrates a plus the cable pull kappa*g*theta plus an optional disturbance acceleration w,
and the swing is driven by a at 0.805 Hz with damping ratio 0.02. Outputs y = [v, theta].
Its delay-embedded model (outputs only, as in the thesis) is exact from q = 3 on: the 4 plant
states and the 2 unknown past inputs follow from 3 output samples, so a least-squares fit on
noise-free data reproduces the plant to ~1e-13 (checked in ``fitted``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.linalg import expm

from rig.control.emulation import FIXED_WORK_ITERS, Emulation
from rig.control.mpc import MpcController
from rig.control.mpc_config import MpcConfig, MpcConfigError, horizon_steps
from rig.errors import RigError

G = 9.81
TS = 0.03


@dataclass
class DelayModelT:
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
    """s = [a, v, theta, theta_dot], inputs [u, w]; exact ZOH discretisation."""

    def __init__(self, ts: float = TS, f_hz: float = 0.805, zeta: float = 0.02,
                 tau: float = 0.05, kappa: float = 0.2) -> None:
        w = 2 * np.pi * f_hz
        Ac = np.array([[-1 / tau, 0, 0, 0],
                       [1, 0, kappa * G, 0],
                       [0, 0, 0, 1],
                       [-w**2 / G, 0, -w**2, -2 * zeta * w]])
        Bc = np.array([[1 / tau, 0], [0, 1], [0, 0], [0, 0]])
        M = np.zeros((6, 6))
        M[:4, :4], M[:4, 4:] = Ac, Bc
        Md = expm(M * ts)
        self.Ad, self.Bd = Md[:4, :4], Md[:4, 4:]
        self.s = np.zeros(4)

    def y(self) -> np.ndarray:
        return self.s[[1, 2]].copy()

    def step(self, u: float, w: float = 0.0) -> np.ndarray:
        self.s = self.Ad @ self.s + self.Bd @ np.array([u, w])
        return self.y()


def fit_delay_model(q: int, n: int = 3000, seed: int = 0) -> tuple[DelayModelT, float]:
    """Least-squares delay model y_{k+1} = [A_1..A_q] x_k + B u_k from a random-step run."""
    rng = np.random.default_rng(seed)
    p = Plant()
    u = np.repeat(rng.uniform(-2, 2, n // 10 + 1), 10)[:n]
    Y = np.empty((n + 1, 2))
    Y[0] = p.y()
    for k in range(n):
        Y[k + 1] = p.step(u[k])
    X = np.hstack([Y[q - 1 - i : n - i] for i in range(q)])
    Om = np.hstack([X, u[q - 1 : n, None]])
    Yn = Y[q : n + 1]
    Th, *_ = np.linalg.lstsq(Om, Yn, rcond=None)
    ny, nn = 2, 2 * q
    A = np.zeros((nn, nn))
    A[:ny] = Th[:nn].T
    A[ny:, :-ny] = np.eye(nn - ny)
    B = np.zeros((nn, 1))
    B[:ny] = Th[nn:].T
    resid = float(np.abs(Yn - Om @ Th).max())
    return DelayModelT(A, B, np.eye(ny, nn), TS, q, ny, 1, np.zeros(2), np.zeros(1)), resid


@pytest.fixture(scope="module")
def fitted() -> DelayModelT:
    m, resid = fit_delay_model(6)
    assert resid < 1e-9  # the delay form is exact for this plant
    return m


def simulated_cost(ctrl: MpcController, x0: np.ndarray, d: np.ndarray, r_t: float,
                   u_prev: np.ndarray, U: np.ndarray) -> float:
    """The MPC cost evaluated by stepping the model: an independent check of the QP algebra."""
    cfg, m = ctrl.config, ctrl.model
    ny, vi, si = m.ny, cfg.velocity_index, cfg.swing_index
    u_ss = ctrl.steady_input(d, r_t)
    x, u_last, J = x0.copy(), u_prev.copy(), 0.0
    for i in range(ctrl.n_pred):
        u = U[min(i, ctrl.n_ctrl - 1)]
        J += float(np.sum((cfg.w_input * (u - u_ss)) ** 2))
        if i < ctrl.n_ctrl:
            J += float(np.sum((cfg.w_input_rate * (u - u_last)) ** 2))
            u_last = u
        x = m.A @ x + m.B @ u
        x[ctrl.d_idx] += d
        th, th_prev = x[si], x[ny + si]
        J += (cfg.w_velocity * (x[vi] - r_t)) ** 2 + (cfg.w_swing_rate * (th - th_prev) / cfg.ts_s) ** 2
        J += (cfg.w_swing * (th + m.y_mean[si])) ** 2
    return J


def random_problem(ctrl: MpcController, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x0 = np.tile(rng.normal(size=2) * [0.5, 0.05], ctrl.q) + rng.normal(size=ctrl.n) * np.tile([0.02, 0.005], ctrl.q)
    d = rng.normal(size=ctrl.nd) * [0.005, 0.001]
    u_prev = rng.normal(size=1) * 0.5
    return x0, d, u_prev


# ---------------------------------------------------------------------------------- QP algebra

@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("r", [1.0, 120.0])  # unsaturated, and saturated (active bounds)
def test_condensed_and_sparse_give_the_same_first_input(r: float, seed: int) -> None:
    # The sparse form is badly conditioned for OSQP (swing-rate weight 15/Ts = 500 on state
    # variables, delay-model coefficients up to ~50): it needs 3e4-2e5 ADMM iterations at
    # eps 1e-5 where the condensed form needs ~30. So this check uses the exact q = 3 model
    # and short horizons (0.99 s / 0.51 s = 33 / 17 steps) to stay under a second per case.
    # Tolerance 1e-3 m/s^2 on u_0: OSQP stops on residuals (eps 1e-5, relative to |q| and |Px|
    # which reach ~1e3 here), and in the sparse form the dynamics hold only to that residual;
    # the observed u_0 differences are 2e-5..2e-4. The whole plan is held to 1e-2 (later
    # inputs are less well determined: their effect is seen for fewer steps).
    m, _ = fit_delay_model(3)
    kw = dict(eps_abs=1e-5, eps_rel=1e-5, solve_time_limit_frac=0.0, max_iter=200_000,
              horizon_s=0.99, control_horizon_s=0.51)
    cc = MpcController(m, MpcConfig(formulation="condensed", **kw))
    cs = MpcController(m, MpcConfig(formulation="sparse", solver="osqp", **kw))
    assert cs.qp.n_var == 33 * 6 + 17  # states x_1..x_Np and inputs u_0..u_{Nc-1}
    x0, d, u_prev = random_problem(cc, seed=seed)
    u_ss = cc.steady_input(d, r)
    a = cc.qp.solve(x0, d, r, u_ss, u_prev, None)
    b = cs.qp.solve(x0, d, r, u_ss, u_prev, None)
    assert a.status == "solved" and b.status in ("solved", "solved inaccurate")
    assert a.U is not None and b.U is not None
    assert abs(a.U[0, 0] - b.U[0, 0]) < 1e-3
    assert np.max(np.abs(a.U - b.U)) < 1e-2
    if r > 10:
        assert np.max(a.U) == pytest.approx(cc.config.u_max, abs=1e-3)  # the bound is active
    # both objectives are the full cost J (same constant): agree to 0.1 %
    assert b.objective == pytest.approx(a.objective, rel=1e-3)


def test_unconstrained_matches_closed_form(fitted: DelayModelT) -> None:
    # u_max huge: the box is inactive and the QP optimum is H U = -q. At eps 1e-7 OSQP's dual
    # residual is ~1e-7 relative to |q| ~ 1e2-1e3, so U agrees to ~1e-5; we allow 1e-4 m/s^2.
    cfg = MpcConfig(u_max=1e6, eps_abs=1e-7, eps_rel=1e-7, solve_time_limit_frac=0.0,
                    max_iter=100_000)
    c = MpcController(fitted, cfg)
    x0, d, u_prev = random_problem(c, seed=7)
    r = 1.0
    u_ss = c.steady_input(d, r)
    res = c.qp.solve(x0, d, r, u_ss, u_prev, None)
    U_cf = c.qp.unconstrained(x0, d, r, u_ss, u_prev)
    assert res.status == "solved" and res.U is not None
    assert np.max(np.abs(res.U - U_cf)) < 1e-4
    # the condensed cost equals the cost obtained by stepping the model (relative 1e-9)...
    J_cf = simulated_cost(c, x0, d, r, u_prev, U_cf)
    J_qp = 2 * (0.5 * U_cf[:, 0] @ c.qp.H @ U_cf[:, 0]
                + c.qp.linear_term(x0, d, r, u_ss, u_prev) @ U_cf[:, 0]) \
        + c.qp.constant_term(x0, d, r, u_ss, u_prev)
    assert J_qp == pytest.approx(J_cf, rel=1e-9)
    assert res.objective == pytest.approx(J_cf, rel=1e-6)
    # ...and the closed form minimises the simulated cost (random perturbations only add cost)
    rng = np.random.default_rng(1)
    for _ in range(5):
        dU = 1e-2 * rng.normal(size=U_cf.shape)
        assert simulated_cost(c, x0, d, r, u_prev, U_cf + dU) > J_cf


def test_input_bound_holds_on_huge_reference_step() -> None:
    m, _ = fit_delay_model(6)
    m.u_mean = np.array([0.4])  # the bound is on the absolute input u + u_mean
    m.y_mean = np.array([0.2, 0.01])
    # no wall-clock limit: this is about the bound (a test on a loaded machine can be
    # descheduled for longer than the default 15 ms)
    c = MpcController(m, MpcConfig(solve_time_limit_frac=0.0))
    out = c.update(0, np.array([0.0, 0.0]), 100.0)
    assert out.status == "solved"
    assert out.u <= c.config.u_max
    assert out.u == pytest.approx(c.config.u_max, abs=1e-3)  # saturates at u_max (OSQP eps 1e-4)
    plan = c.plan
    assert plan is not None and np.all(np.abs(plan) <= c.config.u_max + 1e-12)
    c.reset()
    out = c.update(0, np.array([0.0, 0.0]), -100.0)
    assert out.u >= -c.config.u_max
    assert out.u == pytest.approx(-c.config.u_max, abs=1e-3)


# ---------------------------------------------------------------------------------- config

def test_default_horizons_round_to_thesis_steps(fitted: DelayModelT) -> None:
    # 8 s / 0.03 s = 266.67 -> 267 steps (the thesis quotes 266, i.e. floor); 4 s -> 133
    c = MpcController(fitted, MpcConfig())
    assert (c.n_pred, c.n_ctrl) == (267, 133)
    assert horizon_steps(7.98, 0.03, "horizon_s") == 266


def test_config_validation_errors(fitted: DelayModelT) -> None:
    # prediction minus control horizon must exceed q - 1 = 5 steps (thesis)
    with pytest.raises(MpcConfigError, match="q - 1"):
        MpcController(fitted, MpcConfig(horizon_s=0.30, control_horizon_s=0.15))  # 10 - 5 = 5
    MpcController(fitted, MpcConfig(horizon_s=0.33, control_horizon_s=0.15))  # 11 - 5 = 6: ok
    # horizons that are not (within 1 %) whole multiples of Ts
    with pytest.raises(MpcConfigError, match="whole multiple"):
        MpcController(fitted, MpcConfig(horizon_s=8.0, control_horizon_s=0.1))  # 3.33 steps
    with pytest.raises(MpcConfigError, match="whole multiple"):
        MpcController(fitted, MpcConfig(horizon_s=0.5, control_horizon_s=0.1))
    with pytest.raises(MpcConfigError, match="exceeds"):
        MpcController(fitted, MpcConfig(horizon_s=3.0, control_horizon_s=4.0))
    with pytest.raises(MpcConfigError, match="ts_s"):
        MpcController(fitted, MpcConfig(ts_s=0.02))
    with pytest.raises(MpcConfigError, match="formulation"):
        MpcController(fitted, MpcConfig(formulation="dense"))  # type: ignore[arg-type]  # a bad value on purpose
    # a rig error (CLI prints one line) that is also a ValueError
    err = MpcConfigError("x")
    assert isinstance(err, RigError) and isinstance(err, ValueError)


# ---------------------------------------------------------------------------------- closed loop

def run_closed_loop(controller, n: int, r: float = 1.0, w: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    p = Plant()
    Y = np.empty((n, 2))
    U = np.empty(n)
    for k in range(n):
        y = p.y()
        u = controller(k, y, r)
        Y[k], U[k] = y, u
        p.step(u, w)
    return Y, U


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


def test_closed_loop_damps_swing_and_is_offset_free(fitted: DelayModelT) -> None:
    n = int(round(20.0 / TS))
    k5, k10 = int(round(5 / TS)), int(round(10 / TS))
    # baseline: proportional velocity loop (PX4 MPC_XY_VEL_P_ACC = 1.8), no swing feedback
    Yp, _ = run_closed_loop(lambda k, y, r: 1.8 * (r - y[0]), n)
    c = MpcController(fitted, MpcConfig(solve_time_limit_frac=0.0))
    Ym, Um = run_closed_loop(lambda k, y, r: c.update(k * 30_000_000, y, r).u, n)
    assert c.stats.fallbacks == 0
    assert np.all(np.abs(Um) <= c.config.u_max)
    th_p, th_m = Yp[:, 1], Ym[:, 1]
    # residual swing after the transient (5-10 s) and after 10 s: <= 40 % of the P loop's
    # (observed ~8 % and ~2 %)
    assert rms(th_m[k5:k10]) <= 0.4 * rms(th_p[k5:k10])
    assert rms(th_m[k10:]) <= 0.4 * rms(th_p[k10:])
    assert abs(Ym[-1, 0] - 1.0) < 0.02

    # constant input disturbance (0.3 m/s^2 acting on v from t = 0): zero steady-state error
    c.reset()
    n2 = int(round(30.0 / TS))
    Yd, Ud = run_closed_loop(lambda k, y, r: c.update(k * 30_000_000, y, r).u, n2, w=0.3)
    v_end = Yd[-int(round(3 / TS)) :, 0]
    assert np.max(np.abs(v_end - 1.0)) < 0.02
    # the P loop keeps an offset w (1 - kappa) / Kp: shows the disturbance is significant
    Ypd, _ = run_closed_loop(lambda k, y, r: 1.8 * (r - y[0]), n2, w=0.3)
    assert abs(Ypd[-1, 0] - 1.0) > 0.1


def test_offset_free_with_model_mean_mismatch() -> None:
    # the model believes the inputs/outputs have means that the plant does not: a constant bias
    m, _ = fit_delay_model(6)
    m.u_mean = np.array([0.25])
    m.y_mean = np.array([0.1, 0.004])
    c = MpcController(m, MpcConfig(solve_time_limit_frac=0.0))
    n = int(round(30.0 / TS))
    Y, _ = run_closed_loop(lambda k, y, r: c.update(k * 30_000_000, y, r).u, n)
    assert np.max(np.abs(Y[-int(round(3 / TS)) :, 0] - 1.0)) < 0.02
    # without the disturbance estimate the same mismatch leaves an offset
    c2 = MpcController(m, MpcConfig(offset_free=False, solve_time_limit_frac=0.0))
    Y2, _ = run_closed_loop(lambda k, y, r: c2.update(k * 30_000_000, y, r).u, n)
    assert abs(Y2[-1, 0] - 1.0) > 0.02


def test_velocity_only_disturbance_leaves_offset_that_outputs_model_removes(fitted: DelayModelT) -> None:
    # why disturbance_model="outputs" is the default: the bias also moves the swing's operating
    # point, which a v-row disturbance alone cannot explain in an output-only delay model
    n = int(round(30.0 / TS))
    errs = {}
    for mode in ("velocity", "outputs"):
        c = MpcController(fitted, MpcConfig(disturbance_model=mode, solve_time_limit_frac=0.0))  # type: ignore[arg-type]  # a literal chosen by the test
        Y, _ = run_closed_loop(lambda k, y, r, c=c: c.update(k, y, r).u, n, w=0.3)
        errs[mode] = abs(Y[-1, 0] - 1.0)
    assert errs["outputs"] < 0.02 < errs["velocity"]


# ---------------------------------------------------------------------------------- robustness

@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_fallback_applies_shifted_plan_and_counts(fitted: DelayModelT, solver: str) -> None:
    c = MpcController(fitted, MpcConfig(solver=solver))  # type: ignore[arg-type]  # a literal chosen by the test
    p = Plant()
    for k in range(20):  # a few good ticks build a plan
        out = c.update(k, p.y(), 3.0)
        p.step(out.u)
    assert c.stats.fallbacks == 0
    plan = c.plan
    assert plan is not None
    c.update_solver_settings(max_iter=1)  # the solver cannot finish any more
    outs = []
    for k in range(20, 25):
        outs.append(c.update(k, p.y(), 3.0))
        p.step(outs[-1].u)
    for i, o in enumerate(outs):
        assert o.used_fallback and o.status == "max_iter"
        assert o.u == pytest.approx(float(plan[i + 1, 0]), abs=1e-12)  # plan shifted i+1 steps
        assert abs(o.u) <= c.config.u_max
    assert c.stats.fallbacks == 5
    assert c.stats.status_counts["max_iter"] == 5
    # A time limit the solver cannot meet: time_limit status, fallback, never a stall. The
    # reference jumps from +3 to -100 m/s so that every bound flips: DAQP needs > 100
    # active-set iterations (it checks its clock every few dozen; a 1-iteration warm solve
    # would end before the first check), OSQP checks between iterations.
    c.update_solver_settings(max_iter=4000, time_limit=1e-9)
    o = c.update(25, p.y(), -100.0)
    assert o.used_fallback and o.status == "time_limit" and not o.deadline_met
    assert o.u == pytest.approx(float(plan[6, 0]), abs=1e-12)
    assert c.stats.fallbacks == 6 and c.stats.deadline_misses >= 1
    # recovery once the solver may finish again
    c.update_solver_settings(time_limit=1.0)  # generous: a descheduled test must not time out
    o = c.update(26, p.y(), 3.0)
    assert not o.used_fallback and o.status in ("solved", "solved_inaccurate")


def test_fallback_without_plan_holds_previous_input_within_bounds(fitted: DelayModelT) -> None:
    c = MpcController(fitted, MpcConfig(max_iter=1))
    c.reset(u_prev=9.0)  # clipped to u_max
    o = c.update(0, np.array([0.0, 0.0]), 1.0)
    assert o.used_fallback and o.u == pytest.approx(c.config.u_max)
    o = c.update(1, np.array([np.nan, 0.0]), 1.0)  # a bad measurement is not pushed
    assert o.used_fallback and o.status == "fallback" and abs(o.u) <= c.config.u_max
    assert c.stats.fallbacks == 2


def test_warm_start_does_not_increase_iterations(fitted: DelayModelT) -> None:
    def total_iterations(warm: bool) -> int:
        c = MpcController(fitted, MpcConfig(warm_start=warm, solve_time_limit_frac=0.0))
        p = Plant()
        its = 0
        for k in range(100):
            o = c.update(k, p.y(), 1.0)
            its += o.iterations
            p.step(o.u)
        return its

    assert total_iterations(True) <= total_iterations(False)
    # a repeated solve of the same problem from its own solution
    c = MpcController(fitted, MpcConfig(solve_time_limit_frac=0.0))
    x0, d, u_prev = random_problem(c, seed=11)
    u_ss = c.steady_input(d, 1.0)
    cold = MpcController(fitted, MpcConfig(warm_start=False, solve_time_limit_frac=0.0))
    a = cold.qp.solve(x0, d, 1.0, u_ss, u_prev, None)
    b = c.qp.solve(x0, d, 1.0, u_ss, u_prev, a.U)
    assert b.iterations <= a.iterations


def test_history_is_newest_first_and_reset(fitted: DelayModelT) -> None:
    c = MpcController(fitted, MpcConfig())
    c.update(0, np.array([0.1, 0.01]), 0.0)
    x = c.state
    assert x is not None and np.allclose(x, np.tile([0.1, 0.01], c.q))  # filled with the first
    c.update(1, np.array([0.2, 0.02]), 0.0)
    x = c.state
    assert x is not None
    assert np.allclose(x[:2], [0.2, 0.02]) and np.allclose(x[2:4], [0.1, 0.01])
    c.reset()
    assert c.state is None and c.plan is None and c.stats.ticks == 0
    with pytest.raises(MpcConfigError, match="y_meas"):
        c.update(2, np.zeros(3), 0.0)


def test_emulated_cost_follows_the_solver() -> None:
    # basis "work": slowdown x calibrated CPU per unit of work x the solve's work, the work
    # being iterations plus the solver's fixed part (OSQP 5 iterations' worth, DAQP none); the
    # calibration is the low percentile of CPU per unit of work seen so far.
    assert FIXED_WORK_ITERS == {"osqp": 5.0, "daqp": 0.0}
    osqp = Emulation(slowdown=10.0, solver="osqp")
    daqp = Emulation(slowdown=10.0, solver="daqp")
    # the same measured solve (150 us, 10 iterations) costs a slow OSQP companion 10 x 150 us
    # (its cost per unit is 10 us) and a slow DAQP one 10 x 150 us (15 us per iteration)
    assert osqp.emulated_cpu_s(150e-6, 10) == pytest.approx(1.5e-3, rel=1e-12)
    assert daqp.emulated_cpu_s(150e-6, 10) == pytest.approx(1.5e-3, rel=1e-12)
    # a later 1-iteration solve: DAQP's work is one iteration, OSQP's still has the fixed part
    assert daqp.emulated_cpu_s(15e-6, 1) == pytest.approx(10 * 15e-6, rel=1e-12)
    assert osqp.emulated_cpu_s(60e-6, 1) == pytest.approx(10 * 6 * 10e-6, rel=1e-12)
    # a noisy solve (3x slower here) is emulated from the calibrated cost, not its own
    assert daqp.emulated_cpu_s(45e-6, 1) == pytest.approx(10 * 15e-6, rel=1e-12)
    assert Emulation(slowdown=3.0, basis="cpu").emulated_cpu_s(1e-4, 7) == pytest.approx(3e-4)
