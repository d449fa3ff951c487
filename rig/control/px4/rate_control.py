"""PX4's rate controller (mc_rate_control with lib/rate_control): body rates -> normalized torque."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from rig.control.px4.filters import AngularVelocityFilter
from rig.control.px4.params import FcParams


class RatePid:
    """PX4 RateControl: torque = P e + I - D d(omega)/dt, normalized (PX4 units).

    The rates pass PX4's sensor filters first (``AngularVelocityFilter``: 2nd-order low-pass
    at IMU_GYRO_CUTOFF 40 Hz; D on the angular acceleration, 2nd-order low-pass at
    IMU_DGYRO_CUTOFF 20 Hz), at the rate loop's sample rate ``rate_loop_hz``. Integrator: I += f Ki e dt with PX4's i_factor
    f = max(0, 1 - (e/400 deg/s)^2), limited to +-MC_*_INT_LIM (0.3), and not pushed further
    into a saturation the mixer reported (``set_saturation``).
    """

    def __init__(self, params: FcParams) -> None:
        self.p = params
        self.kp = tuple(params.rate_p)
        self.ki = tuple(params.rate_i)
        self.kd = tuple(params.rate_d)
        self.lim = tuple(params.rate_int_lim)
        self.sat_pos = [False, False, False]
        self.sat_neg = [False, False, False]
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
        for i in range(3):
            self.sat_pos[i] = bool(sat_pos[i])
            self.sat_neg[i] = bool(sat_neg[i])

    def update(self, dt: float, rate_sp: Sequence[float], rate_meas: Sequence[float]) -> np.ndarray:
        """Normalized torque (3,) for body rates (FRD, rad/s)."""
        r = self.update_f(dt, (float(rate_sp[0]), float(rate_sp[1]), float(rate_sp[2])),
                          (float(rate_meas[0]), float(rate_meas[1]), float(rate_meas[2])))
        return np.array(r)

    def update_f(self, dt: float, sp: tuple[float, float, float],
                 w: tuple[float, float, float]) -> tuple[float, float, float]:
        """Float-tuple version of ``update`` (the hot path)."""
        w, acc = self.gyro.apply(w, dt)
        self.rate_f, self.ang_acc = w, acc
        out = [0.0, 0.0, 0.0]
        integ = self.integ
        i400 = 1.0 / math.radians(400.0)
        for i in range(3):
            e = sp[i] - w[i]
            out[i] = self.kp[i] * e + integ[i] - self.kd[i] * acc[i]
            if self.sat_pos[i] and e > 0.0:
                e = 0.0
            if self.sat_neg[i] and e < 0.0:
                e = 0.0
            f = e * i400
            f = max(0.0, 1.0 - f * f)
            v = integ[i] + f * self.ki[i] * e * dt
            integ[i] = min(max(v, -self.lim[i]), self.lim[i])
        return (out[0], out[1], out[2])


__all__ = ["RatePid"]
