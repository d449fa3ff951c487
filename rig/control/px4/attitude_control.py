"""PX4's attitude controller (mc_att_control AttitudeControl): quaternion error -> body rates."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rig.control.px4.params import FcParams
from rig.geometry import dcm_z, q_from_two_vectors, qmul


class AttitudeP:
    """PX4 AttitudeControl: quaternion-error P with reduced attitude first, yaw weighted.

    The reduced setpoint turns the current thrust axis onto the desired one by the shortest
    rotation (roll/pitch first); the remaining yaw is blended in with MC_YAW_WEIGHT; the
    error eq = 2 imag(canonical(q^-1 q_d)) times (MC_ROLL_P, MC_PITCH_P, MC_YAW_P / w) gives
    the body rate setpoint (FRD, rad/s), limited to MC_*RATE_MAX. For small errors the
    yaw gain is effectively MC_YAW_P.
    """

    def __init__(self, params: FcParams) -> None:
        self.p = params
        self.limits = (params.rollrate_max_rad, params.pitchrate_max_rad, params.yawrate_max_rad)
        self._qd: tuple[float, float, float, float] | None = None  # the last setpoint, and
        self._e_z_d = (0.0, 0.0, 1.0)  # its thrust axis (the setpoint changes at 50 Hz only)

    def update(self, q: Sequence[float], q_sp: Sequence[float], yaw_weight: float | None = None) -> np.ndarray:
        """Rate setpoint (3,) from attitude q and setpoint q_sp (w-first, body->world)."""
        w = self.p.yaw_weight if yaw_weight is None else float(yaw_weight)
        w = min(max(w, 0.0), 1.0)
        r = self.update_f((float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                          (float(q_sp[0]), float(q_sp[1]), float(q_sp[2]), float(q_sp[3])), w)
        return np.array(r)

    def update_f(self, q: tuple[float, float, float, float], qd: tuple[float, float, float, float],
                 w: float) -> tuple[float, float, float]:
        """Float-tuple version of ``update`` (the hot path, on every fc tick)."""
        e_z = dcm_z(q)
        if qd is not self._qd:  # the velocity loop made a new setpoint
            self._qd, self._e_z_d = qd, dcm_z(qd)
        qd_red = q_from_two_vectors(e_z, self._e_z_d)
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = qd
        else:
            qd_red = qmul(qd_red, q)
        qri = (qd_red[0], -qd_red[1], -qd_red[2], -qd_red[3])
        qm = qmul(qri, qd)
        if qm[0] < 0.0:
            qm = (-qm[0], -qm[1], -qm[2], -qm[3])
        m0 = min(max(qm[0], -1.0), 1.0)
        m3 = min(max(qm[3], -1.0), 1.0)
        qd2 = qmul(qd_red, (math.cos(w * math.acos(m0)), 0.0, 0.0, math.sin(w * math.asin(m3))))
        qe = qmul((q[0], -q[1], -q[2], -q[3]), qd2)
        sgn = 2.0 if qe[0] >= 0.0 else -2.0
        p = self.p
        kyaw = p.yaw_p / w if w > 1e-4 else p.yaw_p
        lr, lp, ly = self.limits
        rr = min(max(sgn * qe[1] * p.roll_p, -lr), lr)
        rp = min(max(sgn * qe[2] * p.pitch_p, -lp), lp)
        ry = min(max(sgn * qe[3] * kyaw, -ly), ly)
        return (rr, rp, ry)


__all__ = ["AttitudeP"]
