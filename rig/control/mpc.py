"""Swing-damping MPC core (pure: no zenoh, no sleeping): ``MpcController`` and its outputs.

Its settings and their checks are in rig/control/mpc_config.py (``MpcConfig``), the two QP
formulations in rig/control/mpc_qp.py and the solvers in rig/control/qp_solvers.py.

The plant model is a delay-embedded linear model (DMDc with time-delay embedding, see
``docs``/thesis reference): in model coordinates (means removed)

    x_{k+1} = A x_k + B u_k,     y_k = C x_k,     x_k = [y_k; y_{k-1}; ...; y_{k-q+1}]

with ``y = [v_n, swing_n]`` and ``u = [acc_sp_n]``. Any object with the attributes ``A, B, C,
ts_s, q, ny, nu, y_mean, u_mean, output_names, input_names`` will do.

Cost (MATLAB-style weights, squared), over the prediction horizon ``Np`` with ``Nc`` free
moves (the input is held after ``Nc``):

    J = sum_{i=1..Np} (w_v (v_i - r))^2 + (w_sr (theta_i - theta_{i-1}) / Ts)^2 + (w_s theta_i)^2
      + sum_{i=0..Np-1} (w_u (u_i - u_ss))^2 + sum_{i=0..Nc-1} (w_du (u_i - u_{i-1}))^2

where the swing reference is 0 (absolute) and ``u_ss`` is the steady-state input that holds
``v = r`` under the current disturbance estimate (see below). Bounds: ``|u_i + u_mean| <= u_max``.

Offset-free scheme (the thesis' "unmeasured input disturbance on v", made to work here):
    The prediction model is augmented with a constant disturbance ``d`` that enters the newest
    output entries of the state update, ``x_{k+1} = A x_k + B u_k + E d``. With
    ``disturbance_model="outputs"`` (default) ``E = [I_ny; 0]``: one disturbance per measured
    output, ``d = [d_v, d_theta]`` (m/s and rad per step; ``d_v / Ts`` is an unmeasured
    acceleration acting on v, the thesis' input disturbance on v). With ``"velocity"``, only
    ``d_v`` (``E = e_v``), the thesis' literal choice.
    Every tick, with the previous delay state ``x_{k-1}``, the previous applied input ``u_{k-1}``
    and the new measurement ``y_k``, the one-step prediction errors of the newest outputs are
        e_k = y_k - [A x_{k-1} + B u_{k-1} + E d_{k-1}]_{newest block}
    and the estimate is filtered with a first-order (integrating) update
        d_k = d_{k-1} + L e_k,      L = MpcConfig.disturbance_gain  (0 < L <= 1, default 0.1),
    i.e. a low-pass of the "raw" one-step disturbance ``d_{k-1} + e_k`` with pole ``1 - L``
    (time constant ``~ Ts / L``: 0.3 s at Ts = 30 ms). ``d`` is held constant over the whole
    horizon in the prediction (both formulations), and the input target ``u_ss`` of the input
    weight is recomputed from it every tick (steady state of
    ``[I - A, -B; C_v, 0] [x; u] = [E d; r]``, least squares via a precomputed pinv), so the
    input weight does not fight the input needed to cancel the bias. The delay state is
    measured, so in a steady state ``e_k = 0`` makes the augmented model agree with the plant
    at that operating point, and the cost is then minimised at ``v = r``: a constant bias (wind
    force, a model mean mismatch) gives zero steady-state velocity error.
    Why both outputs by default: a bias acting on v of the plant also moves the swing's
    operating point (the pendulum leans under a steady acceleration), and an output-only delay
    model does not explain that through a v-row disturbance alone. With ``"velocity"`` the
    leftover swing-row prediction error stays in the loop and leaves a velocity offset (on the
    test plant with 0.3 m/s^2 bias: -3.2 m/s offset with "velocity", 0 with "outputs").

Kalman estimator (``estimator="kalman"``, rig/control/observer.py): instead of the raw measured
    history and the first-order update above, a steady-state Kalman filter on the delay model
    estimates the noise-free history x and d together (``meas_std``: sensor noise std per
    output; ``proc_std``: model one-step error per output; ``dist_std``: random walk of d per
    step). With sensor noise the raw history feeds the swing-rate cost a differentiated noise
    of the size of a 1 deg swing; the filter removes that. ``disturbance_model="input"``
    (``E = B``: a bias on the applied acceleration, MATLAB's default input disturbance) needs
    the filter. Limitation: a bias that acts on v *without* the swing lean an input would
    cause (a pure force on the frame in the test plant) is not in the span of ``E = B`` and
    leaves a velocity offset with "input"; in the rig flights (thrust/mean mismatch) it is
    offset-free. ``dist_std`` sets the bias estimator's speed: 0.003 m/s^2 per step
    (~0.02 m/s^2 per s) is stable on the rig; 0.03 made the loop oscillate at ~1.4 Hz.

Solver (``MpcConfig.solver``): "daqp" (default; the condensed QP only) or "osqp" (either
formulation; the sparse one needs it). Both sit behind rig/control/qp_solvers.py, keep one
workspace for the whole run and report status, iterations and times the same way.

Deadline discipline: the solver's ``time_limit = solve_time_limit_frac * Ts``. If a solve does
not end "solved" / "solved inaccurate" (time limit, iteration limit, ...), the previous plan
shifted by one step is applied (fallback, counted in ``stats.fallbacks``); the returned input
is always clipped to ``[-u_max, u_max]``. DAQP checks its time limit every few dozen
iterations, so a short solve is never cut off; it is exact when it ends (no eps).
OSQP 1.x quirks handled or to know: it counts the setup time against the *first* solve's
``time_limit`` (so a throw-away solve without a limit runs right after ``setup``); it checks
the limit between iterations, so one long step (an adaptive-rho refactorisation: tens of ms in
the sparse form at q >= 20) overshoots it; ``deadline_met`` reports the measured wall time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rig.control.mpc_config import DelayModel, MpcConfig, MpcConfigError, horizon_steps, validate
from rig.control.mpc_qp import CondensedQp, QpProblem, QpResult, SparseQp
from rig.control.observer import DelayKalman, ObserverError
from rig.control.qp_solvers import SOLVED, mpc_status

__all__ = ["MpcController", "MpcOutput", "MpcStats"]


@dataclass
class MpcOutput:
    u: float  # absolute acceleration setpoint to send (m/s^2), always within [-u_max, u_max]
    status: str  # solved | solved_inaccurate | time_limit | max_iter | infeasible | ... | fallback
    iterations: int
    solve_wall_s: float
    solve_cpu_s: float
    objective: float
    deadline_met: bool
    used_fallback: bool
    disturbance: np.ndarray | None = None  # current estimate d (per step, model coordinates)
    t_ns: int = 0


@dataclass
class MpcStats:
    ticks: int = 0
    solves: int = 0
    fallbacks: int = 0
    deadline_misses: int = 0
    iterations_total: int = 0
    max_solve_wall_s: float = 0.0
    status_counts: dict[str, int] = field(default_factory=dict)


class MpcController:
    """Swing-damping MPC on a delay-embedded model. Call ``update`` once per ``Ts``."""

    def __init__(self, model: DelayModel, config: MpcConfig | None = None,
                 solve_time: Callable[[int], float] | None = None) -> None:
        """``solve_time``: a compute model (iterations -> s) the deadline sees instead of the
        measured time (lockstep's virtual time, rig/control/compute.py). The solver then runs
        without a time limit of its own, and a modelled solve over the limit is cut: the
        controller falls back to its shifted plan, as when a real solver runs out of time."""
        cfg = config if config is not None else MpcConfig()
        self._solve_time = solve_time
        self.config = cfg
        self.model = model
        validate(model, cfg)
        A = np.asarray(model.A, dtype=float)
        B = np.asarray(model.B, dtype=float)
        self.A, self.B = A, B
        n, nu = B.shape
        ny, q = int(model.ny), int(model.q)
        self.n, self.nu, self.ny, self.q = n, nu, ny, q
        self.y_mean = np.asarray(model.y_mean, dtype=float).reshape(ny)
        self.u_mean = np.asarray(model.u_mean, dtype=float).reshape(nu)
        vi, si = cfg.velocity_index, cfg.swing_index
        self.vi, self.si = vi, si
        ts = cfg.ts_s
        self.n_pred = horizon_steps(cfg.horizon_s, ts, "horizon_s", cfg.horizon_rounding_tol)
        self.n_ctrl = horizon_steps(cfg.control_horizon_s, ts, "control_horizon_s",
                                    cfg.horizon_rounding_tol)
        if self.n_ctrl > self.n_pred:
            raise MpcConfigError(
                f"MpcConfig.control_horizon_s: {self.n_ctrl} steps exceeds the prediction "
                f"horizon ({self.n_pred} steps)")
        if self.n_pred - self.n_ctrl <= q - 1:
            raise MpcConfigError(
                f"MpcConfig.horizon_s/control_horizon_s: prediction minus control horizon is "
                f"{self.n_pred - self.n_ctrl} steps; the thesis requires more than q - 1 = {q - 1} "
                f"(model q = {q})")

        # weighted cost outputs on the delay state
        rows: list[np.ndarray] = []
        zv: list[float] = []
        zc: list[float] = []
        if cfg.w_velocity > 0:
            r = np.zeros(n)
            r[vi] = cfg.w_velocity
            rows.append(r)
            zv.append(cfg.w_velocity)
            zc.append(0.0)
        if cfg.w_swing_rate > 0:
            r = np.zeros(n)
            r[si] = cfg.w_swing_rate / ts
            r[ny + si] = -cfg.w_swing_rate / ts
            rows.append(r)
            zv.append(0.0)
            zc.append(0.0)
        if cfg.w_swing > 0:
            r = np.zeros(n)
            r[si] = cfg.w_swing
            rows.append(r)
            zv.append(0.0)
            zc.append(-cfg.w_swing * self.y_mean[si])  # absolute swing reference 0
        if not rows:
            raise MpcConfigError("MpcConfig: all output weights are zero")
        self.Cz = np.vstack(rows)
        # disturbance directions: newest-output entries of the state update
        if cfg.disturbance_model == "input":
            self.d_idx: list[int] = []
            nd = nu
            E = B.copy()
        else:
            self.d_idx = [vi] if cfg.disturbance_model == "velocity" else list(range(ny))
            nd = len(self.d_idx)
            E = np.zeros((n, nd))
            E[self.d_idx, np.arange(nd)] = 1.0
        self.E = E
        self.nd = nd
        self.observer: DelayKalman | None = None
        if cfg.estimator == "kalman":
            try:
                self.observer = DelayKalman(
                    A, B, E if cfg.offset_free else np.zeros((n, 0)), ny,
                    meas_std=np.asarray(cfg.meas_std, dtype=float),
                    proc_std=np.asarray(cfg.proc_std, dtype=float),
                    dist_std=np.full(nd if cfg.offset_free else 0, cfg.dist_std))
            except ObserverError as exc:
                raise MpcConfigError(f"MpcConfig (estimator='kalman'): {exc}") from None
        self.u_lo = -cfg.u_max - self.u_mean
        self.u_hi = cfg.u_max - self.u_mean

        # steady-state target: [I - A, -B; C_v, 0] [x; u] = [E d; r]
        K = np.zeros((n + 1, n + nu))
        K[:n, :n] = np.eye(n) - A
        K[:n, n:] = -B
        K[n, vi] = 1.0
        Kp = np.linalg.pinv(K)
        self._ku_d = Kp[n:, :n] @ E  # (nu, nd)
        self._ku_r = Kp[n:, n]  # (nu,)

        self.problem = QpProblem(
            A=A, B=B, E=E, Cz=self.Cz, zv=np.array(zv), zc=np.array(zc),
            w_input=cfg.w_input, w_input_rate=cfg.w_input_rate,
            n_pred=self.n_pred, n_ctrl=self.n_ctrl, u_lo=self.u_lo, u_hi=self.u_hi,
        )
        t0 = time.perf_counter()
        settings = cfg.solver_settings()
        limit = settings.get("time_limit", math.inf)
        if solve_time is not None:
            settings.pop("time_limit", None)  # deterministic: the model applies the limit
        self.qp: CondensedQp | SparseQp
        if cfg.formulation == "condensed":
            self.qp = CondensedQp(self.problem, settings, solver=cfg.solver)
        else:
            self.qp = SparseQp(self.problem, settings)
        self.setup_s = time.perf_counter() - t0
        self.time_limit_s = limit
        self.reset()

    def update_solver_settings(self, **settings: Any) -> None:
        """Change solver settings in place (``time_limit`` in s, <= 0: none; ``max_iter``;
        OSQP: any of its settings), without a new setup; ``time_limit`` also moves the
        deadline used for ``deadline_met``."""
        if "time_limit" in settings:
            tl = float(settings["time_limit"])
            self.time_limit_s = tl if tl > 0 else math.inf
        self.qp.solver.update_settings(**settings)

    # ------------------------------------------------------------------ state
    def reset(self, u_prev: float | np.ndarray | None = None) -> None:
        """Forget the history, the disturbance estimate, the plan and the stats.

        ``u_prev``: the absolute input applied before the first ``update`` (default 0), used by
        the input-rate cost and the disturbance estimator.
        """
        up = np.zeros(self.nu) if u_prev is None else np.asarray(u_prev, dtype=float).reshape(self.nu)
        self._u_prev = np.clip(up, -self.config.u_max, self.config.u_max) - self.u_mean
        self._x: np.ndarray | None = None
        self._d = np.zeros(self.nd)
        if self.observer is not None:
            self.observer.reset()
        self._plan: np.ndarray | None = None  # (Nc, nu) model coordinates
        self._last_t_ns: int | None = None
        self.stats = MpcStats()

    @property
    def state(self) -> np.ndarray | None:
        """The current delay state (model coordinates), newest first."""
        return None if self._x is None else self._x.copy()

    @property
    def disturbance(self) -> np.ndarray:
        """The disturbance estimate d (nd,), model coordinates (output units per step)."""
        return self._d.copy()

    @property
    def plan(self) -> np.ndarray | None:
        """The current input plan (Nc, nu), absolute units."""
        return None if self._plan is None else self._plan + self.u_mean

    def steady_input(self, d: np.ndarray, r_tilde: float) -> np.ndarray:
        """The model-coordinate input that holds v = r_tilde under disturbance d."""
        return self._ku_d @ d + self._ku_r * r_tilde

    def _push(self, y_t: np.ndarray, u_applied: np.ndarray) -> None:
        if self.observer is not None:
            self._x, d = self.observer.update(y_t, u_applied)
            if self.config.offset_free:
                self._d = d
            return
        if self._x is None:
            self._x = np.tile(y_t, self.q)
            return
        if self.config.offset_free:
            ny = self.ny
            pred = self.A[:ny] @ self._x + self.B[:ny] @ u_applied + self.E[:ny] @ self._d
            err = y_t - pred  # one-step prediction errors of the newest outputs
            self._d = self._d + self.config.disturbance_gain * err[self.d_idx]
        x = np.empty_like(self._x)
        x[: self.ny] = y_t
        x[self.ny :] = self._x[: -self.ny]
        self._x = x

    def _shifted_plan(self) -> np.ndarray | None:
        if self._plan is None:
            return None
        p = np.empty_like(self._plan)
        p[:-1] = self._plan[1:]
        p[-1] = self._plan[-1]
        return p

    # ------------------------------------------------------------------ the tick
    def update(self, t_ns: int, y_meas: np.ndarray, r_velocity: float,
               u_applied: float | np.ndarray | None = None) -> MpcOutput:
        """One control tick.

        ``y_meas``: (ny,) absolute outputs ``[v_n, swing_n]``; ``r_velocity``: absolute m/s.
        ``u_applied``: the absolute input actually applied since the last tick, if it differs
        from what this controller returned (default: the last returned input).
        """
        y = np.asarray(y_meas, dtype=float).reshape(-1)
        if y.shape != (self.ny,):
            raise MpcConfigError(f"MpcController.update: y_meas has shape {y.shape}, want ({self.ny},)")
        cfg = self.config
        st = self.stats
        st.ticks += 1
        self._last_t_ns = int(t_ns)
        if u_applied is not None:
            ua = np.clip(np.asarray(u_applied, dtype=float).reshape(self.nu), -cfg.u_max, cfg.u_max)
            self._u_prev = ua - self.u_mean
        if not (np.all(np.isfinite(y)) and math.isfinite(r_velocity)):
            return self._fallback(t_ns, "fallback", None)
        self._push(y - self.y_mean, self._u_prev)
        assert self._x is not None
        r_t = float(r_velocity) - float(self.y_mean[self.vi])
        d = self._d if cfg.offset_free else np.zeros(self.nd)
        u_ss = self.steady_input(d, r_t)
        warm = self._shifted_plan() if cfg.warm_start else None
        res = self.qp.solve(self._x, d, r_t, u_ss, self._u_prev, warm)
        cut = False
        if self._solve_time is not None:
            t = self._solve_time(res.iterations)
            cut = t > self.time_limit_s
            if cut:  # the modelled solver ran out of time: its result is not used
                t = self.time_limit_s
                res.status = "run time limit reached"
            res.solve_wall_s = res.solve_cpu_s = t
        st.solves += 1
        st.iterations_total += res.iterations
        st.max_solve_wall_s = max(st.max_solve_wall_s, res.solve_wall_s)
        status = mpc_status(res.status)
        st.status_counts[status] = st.status_counts.get(status, 0) + 1
        deadline_met = res.solve_wall_s <= self.time_limit_s and not cut
        if not deadline_met:
            st.deadline_misses += 1
        if status not in SOLVED or res.U is None:
            return self._fallback(t_ns, status, res, deadline_met)
        plan = np.clip(res.U, self.u_lo, self.u_hi)
        self._plan = plan
        u0 = plan[0]
        self._u_prev = u0.copy()
        return MpcOutput(
            u=self._out(u0), status=status, iterations=res.iterations,
            solve_wall_s=res.solve_wall_s, solve_cpu_s=res.solve_cpu_s,
            objective=res.objective, deadline_met=deadline_met, used_fallback=False,
            disturbance=self._d.copy(), t_ns=int(t_ns),
        )

    def _out(self, u_model: np.ndarray) -> float:
        u_abs = np.clip(u_model + self.u_mean, -self.config.u_max, self.config.u_max)
        return float(u_abs[0]) if self.nu == 1 else u_abs  # type: ignore[return-value]  # a float for one input, an array for several

    def _fallback(self, t_ns: int, status: str, res: QpResult | None,
                  deadline_met: bool = True) -> MpcOutput:
        self.stats.fallbacks += 1
        shifted = self._shifted_plan()
        if shifted is not None:
            self._plan = shifted
            u0 = shifted[0]
        else:
            u0 = self._u_prev.copy()  # no plan yet: hold the previous input
        u0 = np.clip(u0, self.u_lo, self.u_hi)
        self._u_prev = u0.copy()
        return MpcOutput(
            u=self._out(u0), status=status,
            iterations=0 if res is None else res.iterations,
            solve_wall_s=0.0 if res is None else res.solve_wall_s,
            solve_cpu_s=0.0 if res is None else res.solve_cpu_s,
            objective=float("nan"), deadline_met=deadline_met, used_fallback=True,
            disturbance=self._d.copy(), t_ns=int(t_ns),
        )
