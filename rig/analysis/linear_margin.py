"""The linear prediction of the compute margin: the unconstrained MPC closed around its model.

    lin = LinearLoop.from_profile(profile)    # the MPC + Kalman as a linear controller
    lin.radius(0.012)                         # closed-loop spectral radius, 12 ms compute delay
    lin.delay_margin_s()                      # the smallest delay that makes it unstable
    lin.cost(0.012) / lin.cost(0.0)           # Jitterbug's stationary cost against delay

Without active bounds, the condensed MPC's first move is a linear function of its Kalman
filter's estimate (x^, d^) and the previous input: u_k = Kz z_k + Ku u_{k-1}, with
Kz, Ku the first row of -H^{-1} [F + Fus ku_d, Fd + ..., Fup] (rig/control/mpc_qp.py). The
filter is z_k = (I - K H)(F z_{k-1} + Gu u_{k-1}) + K y_k. Both are closed here around the
identified DMDc model (which already holds the fc's cascade and the payload, as identified
from a training flight) with the compute time tau = (m + phi) Ts as an input delay, in the
standard augmentation on the discrete system: the input applied over step k is
(1 - phi) u_{k-m} + phi u_{k-m-1} (the DMDc model is discrete only, so the fractional part
is split linearly between the two samples, the first-order form of the exact ZOH split), and
the m + 1 past inputs are extra states.

The cost, as Jitterbug computes it (Cervin, Henriksson, Lincoln, Eker, Arzen, "How does
control timing affect performance?", IEEE Control Systems Magazine 23(3), 2003): the model's
one-step error (`proc_std`) and the sensor noise (`meas_std`) drive the loop; the stationary
covariance P of its state solves the discrete Lyapunov equation P = Phi P Phi' + W
(scipy.linalg.solve_discrete_lyapunov), and J = E[z' z] for the MPC's own stage cost z
(weighted velocity, swing rate, input and input rate). J is finite only while the loop is
stable, and grows to infinity at the delay margin.

What the linear loop does not have (and lockstep does): the bounds (|u| <= 5 m/s^2), the
nonlinear plant and PX4's cascade as flown (not as identified), skipped ticks (a compute time
over Ts delays the next tick in the rig; here the controller is pipelined), and the solver's
time limit and fallbacks. docs/answer.md compares the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from rig.control.compute import ComputeModel
from rig.control.mpc import MpcController
from rig.control.mpc_companion import check_model, mpc_config
from rig.fly import fly
from rig.models import ensure_model
from rig.profile import Profile


@dataclass
class LinearLoop:
    A: np.ndarray  # plant (identified model), delay coordinates
    B: np.ndarray
    ny: int
    F: np.ndarray  # Kalman model (augmented with d)
    Gu: np.ndarray
    M: np.ndarray  # I - K H
    K: np.ndarray
    Kz: np.ndarray  # (nu, n + nd)
    Ku: np.ndarray  # (nu, nu)
    Cz: np.ndarray  # weighted cost outputs on the plant state
    w_u: float
    w_du: float
    proc_std: np.ndarray
    meas_std: np.ndarray
    ts_s: float

    @classmethod
    def from_profile(cls, profile: Profile) -> LinearLoop:
        """The profile's MPC (its model file, built if absent) as a linear loop."""

        path = ensure_model(profile, fly, lambda _m: None)
        assert path is not None
        cfg = mpc_config(profile, modelled=True)
        ctl = MpcController(check_model(profile, path), cfg)
        return cls.from_controller(ctl)

    @classmethod
    def from_controller(cls, ctl: object) -> LinearLoop:
        c = ctl  # rig.control.mpc.MpcController
        qp, obs, cfg = c.qp, c.observer, c.config  # type: ignore[attr-defined]
        if obs is None:
            raise ValueError("linear loop: the MPC needs estimator='kalman'")
        n, nu, nd = c.n, c.nu, c.nd  # type: ignore[attr-defined]
        L = np.linalg.solve(qp.H, np.eye(qp.H.shape[0]))[:nu]  # first move of -H^-1 q
        # q = F x + Fd d + Fus (ku_d d) + Fup u_prev (regulation about r = 0)
        Kx = -L @ qp.F
        Kd = -L @ (qp.Fd + qp.Fus @ c._ku_d)  # type: ignore[attr-defined]
        Ku = -L @ qp.Fup
        g = obs.gains
        na = n + nd
        return cls(A=c.A, B=c.B, ny=c.ny, F=g.F, Gu=g.Gu, M=np.eye(na) - g.K @ g.H, K=g.K,  # type: ignore[attr-defined]
                   Kz=np.hstack([Kx, Kd]), Ku=Ku, Cz=c.Cz, w_u=cfg.w_input, w_du=cfg.w_du_step,  # type: ignore[attr-defined]
                   proc_std=np.asarray(cfg.proc_std, float), meas_std=np.asarray(cfg.meas_std, float),
                   ts_s=cfg.ts_s)

    def closed_loop(self, delay_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Phi, Gw, Gv, Zx, Zv): X+ = Phi X + Gw w + Gv v, cost outputs z = Zx X + Zv v, for
        the state X = [x_k; z_{k-1}; u_{k-1} .. u_{k-m-1}], w (ny) the model's one-step error
        on the newest outputs, v (ny) the sensor noise."""
        n, ny = self.A.shape[0], self.ny
        nu = self.B.shape[1]
        na = self.F.shape[0]
        tau = max(0.0, delay_s) / self.ts_s
        m = int(math.floor(tau + 1e-12))
        phi = tau - m
        nl = (m + 1) * nu  # delay line u_{k-1} .. u_{k-m-1}
        N = n + na + nl
        ix, iz, il = slice(0, n), slice(n, n + na), slice(n + na, N)
        C = np.zeros((ny, n))
        C[:, :ny] = np.eye(ny)
        # z_k = M F z_{k-1} + M Gu u_{k-1} + K C x_k + K v
        Zz = np.zeros((na, N))
        Zz[:, iz] = self.M @ self.F
        Zz[:, il][:, :nu] += self.M @ self.Gu
        Zz[:, ix] = self.K @ C
        Zzv = self.K
        # u_k = Kz z_k + Ku u_{k-1}
        U = self.Kz @ Zz
        U[:, il][:, :nu] += self.Ku
        Uv = self.Kz @ Zzv
        # the input applied over step k: (1 - phi) u_{k-m} + phi u_{k-m-1}
        def past(j: int) -> tuple[np.ndarray, np.ndarray]:  # u_{k-j} as a row on X (and v)
            if j == 0:
                return U, Uv
            r = np.zeros((nu, N))
            r[:, n + na + (j - 1) * nu: n + na + j * nu] = np.eye(nu)
            return r, np.zeros((nu, ny))
        a0, a0v = past(m)
        a1, a1v = past(m + 1)
        Ua, Uav = (1 - phi) * a0 + phi * a1, (1 - phi) * a0v + phi * a1v
        Phi = np.zeros((N, N))
        Phi[ix] = self.B @ Ua
        Phi[ix, ix] += self.A
        Gv = np.zeros((N, ny))
        Gv[ix] = self.B @ Uav
        Phi[iz] = Zz
        Gv[iz] = Zzv
        Phi[n + na: n + na + nu] = U  # the newest entry of the line: u_k
        Gv[n + na: n + na + nu] = Uv
        for j in range(1, m + 1):
            Phi[n + na + j * nu: n + na + (j + 1) * nu, n + na + (j - 1) * nu: n + na + j * nu] = np.eye(nu)
        Gw = np.zeros((N, ny))
        Gw[:ny, :ny] = np.eye(ny)
        # cost outputs: the MPC's weighted outputs, w_u u_k, w_du (u_k - u_{k-1})
        prev = np.zeros((nu, N))
        prev[:, n + na: n + na + nu] = np.eye(nu)
        Zx = np.vstack([np.hstack([self.Cz, np.zeros((self.Cz.shape[0], N - n))]), self.w_u * U,
                        self.w_du * (U - prev)])
        Zv = np.vstack([np.zeros((self.Cz.shape[0], ny)), self.w_u * Uv, self.w_du * Uv])
        return Phi, Gw, Gv, Zx, Zv

    def radius(self, delay_s: float) -> float:
        """The closed loop's spectral radius at this compute delay (< 1: stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop(delay_s)[0]))))

    def cost(self, delay_s: float) -> float:
        """Jitterbug's stationary cost E[z' z] per step (inf when unstable)."""
        Phi, Gw, Gv, Zx, Zv = self.closed_loop(delay_s)
        if np.max(np.abs(np.linalg.eigvals(Phi))) >= 1.0:
            return math.inf
        W = Gw @ np.diag(self.proc_std**2) @ Gw.T + Gv @ np.diag(self.meas_std**2) @ Gv.T
        P = scipy.linalg.solve_discrete_lyapunov(Phi, W)
        return float(np.trace(Zx @ P @ Zx.T) + np.trace(Zv @ np.diag(self.meas_std**2) @ Zv.T))

    def delay_margin_s(self, max_s: float = 0.3, tol_s: float = 1e-4) -> float:
        """The smallest compute delay that makes the loop unstable (a scan of Ts/4, then
        bisection to `tol_s`); inf if none up to `max_s`."""
        step = self.ts_s / 4
        lo = 0.0
        if self.radius(0.0) >= 1.0:
            return 0.0
        t = step
        while t <= max_s + 1e-12:
            if self.radius(t) >= 1.0:
                hi = t
                while hi - lo > tol_s:
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if self.radius(mid) < 1.0 else (lo, mid)
                return 0.5 * (lo + hi)
            lo, t = t, t + step
        return math.inf


def linear_rows(profile: Profile, update_s: float | None = None, n_cost: int = 8) -> dict[str, object]:
    """The linear prediction for one profile point, as margin.json carries it: the delay
    margin, and the cost against delay (relative to no delay) up to it."""

    lin = LinearLoop.from_profile(profile)
    dm = lin.delay_margin_s()
    if update_s is None:  # the profile's modelled update at a typical solve (DAQP: 1 iteration)
        cm = ComputeModel.from_profile(profile, lockstep=True)
        iters = 15 if profile.nodes.companion.mpc.solver == "osqp" else 1
        update_s = cm.slowdown * (cm.base_s + cm.per_iter_s * iters)
    j0 = lin.cost(0.0)
    top = dm if math.isfinite(dm) else 0.3
    delays = [top * i / n_cost for i in range(n_cost)]
    # the rig does not pipeline: an update longer than Ts delays the next tick (skipped
    # ticks), which this loop does not have, so its prediction of the rig's margin is the
    # smaller of the delay margin and Ts
    return {"delay_margin_ms": dm * 1e3, "rig_margin_ms": min(dm, lin.ts_s) * 1e3,
            "update_ms_at_1": update_s * 1e3,
            "factor_at_margin": dm / update_s if update_s > 0 else None,
            "cost_ratio_at_1": lin.cost(update_s) / j0,
            "cost_curve": [[d * 1e3, lin.cost(d) / j0] for d in delays]}
