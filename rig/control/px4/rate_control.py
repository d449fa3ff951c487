"""PX4's rate controller (mc_rate_control with lib/rate_control): body rates -> normalized torque."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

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
    """

    def __init__(self, params: FcParams) -> None:
        self.p = params
        self.kp = tuple(params.rate_p)
        self.ki = tuple(params.rate_i)
        self.kd = tuple(params.rate_d)
        self.lim = tuple(params.rate_int_lim)
        self.sat_pos = (False, False, False)
        self.sat_neg = (False, False, False)
        self._i400 = 1.0 / math.radians(400.0)
        self.reset()

    def reset(self) -> None:
        """Integrator to zero, filters restarted at the next sample."""
        self.integ = [0.0, 0.0, 0.0]
        self.ang_acc = (0.0, 0.0, 0.0)
        self.rate_f = (0.0, 0.0, 0.0)
        p = self.p
        self.gyro = AngularVelocityFilter(p.rate_loop_hz, p.gyro_lp_hz, p.dgyro_lp_hz)

    def set_saturation(self, sat_pos: Sequence[bool], sat_neg: Sequence[bool]) -> None:
        """Mixer saturation per axis (positive / negative direction) for the next integration."""
        self.sat_pos = (bool(sat_pos[0]), bool(sat_pos[1]), bool(sat_pos[2]))
        self.sat_neg = (bool(sat_neg[0]), bool(sat_neg[1]), bool(sat_neg[2]))

    def update(self, dt: float, rate_sp: Sequence[float], rate_meas: Sequence[float]) -> np.ndarray:
        """Normalized torque (3,) for body rates (FRD, rad/s)."""
        r = self.update_f(dt, (float(rate_sp[0]), float(rate_sp[1]), float(rate_sp[2])),
                          (float(rate_meas[0]), float(rate_meas[1]), float(rate_meas[2])))
        return np.array(r)

    def update_f(self, dt: float, sp: tuple[float, float, float],
                 w: tuple[float, float, float]) -> tuple[float, float, float]:
        """Float-tuple version of ``update`` (the hot path, on every fc tick)."""
        w, acc = self.gyro.apply(w, dt)
        self.rate_f, self.ang_acc = w, acc
        integ = self.integ
        kp, ki, kd, lim = self.kp, self.ki, self.kd, self.lim
        sat_pos, sat_neg = self.sat_pos, self.sat_neg
        i400 = self._i400
        out = [0.0, 0.0, 0.0]
        for i in range(3):
            e = sp[i] - w[i]
            out[i] = kp[i] * e + integ[i] - kd[i] * acc[i]
            if sat_pos[i] and e > 0.0:
                e = 0.0
            if sat_neg[i] and e < 0.0:
                e = 0.0
            f = e * i400
            f = max(0.0, 1.0 - f * f)
            v = integ[i] + f * ki[i] * e * dt
            integ[i] = min(max(v, -lim[i]), lim[i])
        return (out[0], out[1], out[2])


__all__ = ["RatePid"]
