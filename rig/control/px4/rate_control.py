"""PX4's rate controller (mc_rate_control with lib/rate_control): body rates -> normalized torque.

The arithmetic is the ``rate_pid`` kernel (kernels.py); this class is its readable face.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

import rig.control.px4.kernels as k
from rig.control.px4.filters import AngularVelocityFilter
from rig.control.px4.params import FcParams


class RatePid:
    """PX4 RateControl: torque = P e + I - D d(omega)/dt, normalized (PX4 units).

    The rates pass PX4's sensor filters first (``AngularVelocityFilter``: 2nd-order low-pass
    at IMU_GYRO_CUTOFF 40 Hz; D on the angular acceleration, 2nd-order low-pass at
    IMU_DGYRO_CUTOFF 20 Hz), at the rate loop's sample rate ``rate_loop_hz``. Integrator:
    I += f Ki e dt with PX4's i_factor
    f = max(0, 1 - (e/400 deg/s)^2), limited to +-MC_*_INT_LIM (0.3), and not pushed further
    into a saturation the mixer reported (``set_saturation``).

    ``P``/``S``: the kernels' parameter and state arrays to work in (the FlightController's);
    own ones if None.
    """

    def __init__(self, params: FcParams, P: np.ndarray | None = None, S: np.ndarray | None = None) -> None:
        self.p = params
        self._P = k.pack_params(params) if P is None else P
        self._S = k.new_state(params) if S is None else S
        self.kp = tuple(params.rate_p)
        self.ki = tuple(params.rate_i)
        self.kd = tuple(params.rate_d)
        self.lim = tuple(params.rate_int_lim)
        self.gyro = AngularVelocityFilter(params.rate_loop_hz, params.gyro_lp_hz, params.dgyro_lp_hz,
                                          self._P, self._S)

    def reset(self) -> None:
        """Integrator to zero, filters restarted at the next sample."""
        self._S[k.RINT:k.RINT + 3] = 0.0
        self._S[k.RATEF:k.RATEF + 3] = 0.0
        self._S[k.ANGACC:k.ANGACC + 3] = 0.0
        self.gyro.reset()

    @property
    def integ(self) -> list[float]:
        return self._S[k.RINT:k.RINT + 3].tolist()

    @property
    def rate_f(self) -> tuple[float, float, float]:
        return tuple(self._S[k.RATEF:k.RATEF + 3].tolist())  # type: ignore[return-value]

    @property
    def ang_acc(self) -> tuple[float, float, float]:
        return tuple(self._S[k.ANGACC:k.ANGACC + 3].tolist())  # type: ignore[return-value]

    @property
    def sat_pos(self) -> tuple[bool, bool, bool]:
        return tuple(bool(v) for v in self._S[k.RSATP:k.RSATP + 3])  # type: ignore[return-value]

    @property
    def sat_neg(self) -> tuple[bool, bool, bool]:
        return tuple(bool(v) for v in self._S[k.RSATN:k.RSATN + 3])  # type: ignore[return-value]

    def set_saturation(self, sat_pos: Sequence[bool], sat_neg: Sequence[bool]) -> None:
        """Mixer saturation per axis (positive / negative direction) for the next integration."""
        self._S[k.RSATP:k.RSATP + 3] = [float(bool(v)) for v in sat_pos]
        self._S[k.RSATN:k.RSATN + 3] = [float(bool(v)) for v in sat_neg]

    def update(self, dt: float, rate_sp: Sequence[float], rate_meas: Sequence[float]) -> np.ndarray:
        """Normalized torque (3,) for body rates (FRD, rad/s)."""
        r = self.update_f(dt, (float(rate_sp[0]), float(rate_sp[1]), float(rate_sp[2])),
                          (float(rate_meas[0]), float(rate_meas[1]), float(rate_meas[2])))
        return np.array(r)

    def update_f(self, dt: float, sp: tuple[float, float, float],
                 w: tuple[float, float, float]) -> tuple[float, float, float]:
        """Float-tuple version of ``update``."""
        S = self._S
        k.rate_pid(self._P, S, dt, sp[0], sp[1], sp[2], w[0], w[1], w[2])
        return (S[k.TORQUE], S[k.TORQUE + 1], S[k.TORQUE + 2])


__all__ = ["RatePid"]
