"""Steady-state Kalman filter for a delay-embedded model with a disturbance model (pure).

    kf = DelayKalman(A, B, E, ny, meas_std=[0.01, 0.002], proc_std=[...], dist_std=[...])
    kf.reset(y0)                          # first measurement: the whole history = y0, d = 0
    x, d = kf.update(y_k, u_prev)         # every Ts: predict with u_{k-1}, correct with y_k

What it estimates (model coordinates, means removed). The delay-embedded model

    x_{k+1} = A x_k + B u_k + E d_k + G w_k,      d_{k+1} = d_k + w^d_k,
    y_k     = C x_k + v_k,                        C = [I_ny 0],  G = [I_ny; 0]

with ``x = [y_k; ...; y_{k-q+1}]`` the *noise-free* output history. ``w`` is the model's
one-step equation error (it enters only the newest block: the shift rows are exact),
``v`` the sensor noise, ``d`` a slowly varying (random-walk) disturbance: with ``E = B`` an
unmeasured input disturbance (an acceleration bias: wind force, thrust or mean mismatch), as
MATLAB's MPC toolbox and the thesis ("unmeasured input disturbance on v") use.

Why: fed the raw measured history (``MpcController`` with ``estimator="history"``) the MPC
treats every sample as exact. Its swing-rate cost differentiates the newest swing samples
(``(theta_k - theta_{k-1}) / Ts``), so 2 mrad of white cable-angle noise becomes ~0.1 rad/s
of apparent swing rate, the size of a 1 deg swing at 0.8 Hz; the controller answers it with
input moves that excite the swing. The filter weighs the model prediction against each new
sample by their covariances, so the MPC sees a history consistent with the model.

The gain is the steady-state (time-invariant) Kalman gain, computed once at set-up from the
filter Riccati equation (structure-preserving doubling, ``solve_dare``: ~10 iterations of
two solves, at 1e-16 residual where ``scipy.linalg.solve_discrete_are``'s QZ reaches ~1e-9
on this model, and 10x faster; scipy's is the fallback), so a tick costs one
(n+nd)x(n+nd) matrix-vector product. Update form (the "current" estimator, as MATLAB's
``kalmd``/MPC toolbox use): ``z^- = F z^+_{k-1} + Gu u_{k-1}``, ``z^+_k = z^- + K (y_k - H z^-)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.errors import RigError

__all__ = ["DelayKalman", "ObserverError", "ObserverGains", "kalman_gain"]


class ObserverError(RigError, ValueError):
    """An observer set-up that cannot work (the message names the argument)."""


@dataclass
class ObserverGains:
    K: np.ndarray  # (n+nd, ny) measurement-update gain
    P_prior: np.ndarray  # (n+nd, n+nd) steady-state prior covariance
    F: np.ndarray  # (n+nd, n+nd) augmented transition
    Gu: np.ndarray  # (n+nd, nu)
    H: np.ndarray  # (ny, n+nd)
    closed_loop_radius: float  # spectral radius of (I - K H) F: < 1 for a stable estimator


def solve_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *,
               tol: float = 1e-14, max_iter: int = 60) -> np.ndarray:
    """X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q by the structure-preserving doubling algorithm
    (Chu, Fan, Lin 2005): quadratic convergence; scipy's QZ solver if it does not converge."""
    A0, G = A, B @ np.linalg.solve(R, B.T)
    X = np.array(Q, dtype=float)
    A = np.array(A, dtype=float)
    eye = np.eye(A.shape[0])
    for _ in range(max_iter):
        W = eye + G @ X
        WA = np.linalg.solve(W, A)
        WG = np.linalg.solve(W, G)
        X_next = X + A.T @ X @ WA
        G = G + A @ WG @ A.T
        A = A @ WA
        X_next = 0.5 * (X_next + X_next.T)
        done = np.linalg.norm(X_next - X) <= tol * max(1e-300, float(np.linalg.norm(X_next)))
        X = X_next
        if done and np.all(np.isfinite(X)):
            return X
    from scipy.linalg import solve_discrete_are  # noqa: PLC0415 - the rare fallback; scipy.linalg costs start-up

    return solve_discrete_are(A0, B, Q, R)


def kalman_gain(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state (K, P_prior) of x+ = F x + w (cov Q), y = H x + v (cov R)."""
    try:
        P = solve_dare(F.T, H.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ObserverError(f"observer: the Kalman Riccati equation has no stabilising solution "
                            f"({exc}); is the model detectable from the outputs?") from None
    P = 0.5 * (P + P.T)
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T  # P H' S^-1 (S symmetric)
    return K, P


class DelayKalman:
    """Kalman filter for the delay model augmented with a constant (random-walk) disturbance.

    ``meas_std`` (ny,): sensor noise std of each output, in output units.
    ``proc_std`` (ny,): std of the model's one-step error of each newest output, per step.
    ``dist_std`` (nd,): std of the per-step random walk of ``d`` (sets how fast the
    disturbance estimate follows: larger is faster and noisier). ``E`` (n, nd): where ``d``
    enters the state update (``E = B``: input disturbance).
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, E: np.ndarray, ny: int,
                 meas_std: np.ndarray, proc_std: np.ndarray, dist_std: np.ndarray) -> None:
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float)
        n, nu = B.shape
        E = np.asarray(E, dtype=float).reshape(n, -1)
        nd = E.shape[1]
        meas = np.asarray(meas_std, dtype=float).reshape(-1)
        proc = np.asarray(proc_std, dtype=float).reshape(-1)
        dist = np.asarray(dist_std, dtype=float).reshape(-1)
        if meas.shape != (ny,) or not np.all(meas > 0) or not np.all(np.isfinite(meas)):
            raise ObserverError(f"observer: meas_std must be {ny} positive numbers, got {meas}")
        if proc.shape != (ny,) or not np.all(proc > 0) or not np.all(np.isfinite(proc)):
            raise ObserverError(f"observer: proc_std must be {ny} positive numbers, got {proc}")
        if nd and (dist.shape != (nd,) or not np.all(dist > 0) or not np.all(np.isfinite(dist))):
            raise ObserverError(f"observer: dist_std must be {nd} positive numbers, got {dist}")
        self.n, self.nu, self.ny, self.nd = n, nu, ny, nd
        na = n + nd
        F = np.zeros((na, na))
        F[:n, :n] = A
        F[:n, n:] = E
        F[n:, n:] = np.eye(nd)
        Gu = np.zeros((na, nu))
        Gu[:n] = B
        H = np.zeros((ny, na))
        H[:, :ny] = np.eye(ny)
        Q = np.zeros((na, na))
        Q[np.arange(ny), np.arange(ny)] = proc**2
        if nd:
            Q[np.arange(n, na), np.arange(n, na)] = dist**2
        R = np.diag(meas**2)
        K, P = kalman_gain(F, H, Q, R)
        Acl = (np.eye(na) - K @ H) @ F
        rho = float(np.max(np.abs(np.linalg.eigvals(Acl))))
        if not rho < 1.0 + 1e-9:
            raise ObserverError(f"observer: the steady-state estimator is unstable "
                                f"(spectral radius {rho:.4f}); check the model and the noise levels")
        self.gains = ObserverGains(K=K, P_prior=P, F=F, Gu=Gu, H=H, closed_loop_radius=rho)
        self._z: np.ndarray | None = None

    @property
    def initialised(self) -> bool:
        return self._z is not None

    def reset(self, y0: np.ndarray | None = None, d0: np.ndarray | None = None) -> None:
        """Start from a steady history at ``y0`` (None: uninitialised until the first update)."""
        if y0 is None:
            self._z = None
            return
        y0 = np.asarray(y0, dtype=float).reshape(self.ny)
        z = np.zeros(self.n + self.nd)
        z[: self.n] = np.tile(y0, self.n // self.ny)
        if d0 is not None and self.nd:
            z[self.n :] = np.asarray(d0, dtype=float).reshape(self.nd)
        self._z = z

    def update(self, y: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predict with the input applied since the last tick, correct with ``y``; (x, d)."""
        y = np.asarray(y, dtype=float).reshape(self.ny)
        if self._z is None:
            self.reset(y)
        else:
            g = self.gains
            zp = g.F @ self._z + g.Gu @ np.asarray(u_prev, dtype=float).reshape(self.nu)
            self._z = zp + g.K @ (y - zp[: self.ny])
        assert self._z is not None
        return self._z[: self.n].copy(), self._z[self.n :].copy()

    @property
    def state(self) -> np.ndarray | None:
        return None if self._z is None else self._z[: self.n].copy()

    @property
    def disturbance(self) -> np.ndarray:
        return np.zeros(self.nd) if self._z is None else self._z[self.n :].copy()
