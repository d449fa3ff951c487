"""PX4's attitude controller (mc_att_control AttitudeControl): quaternion error -> body rates.

The arithmetic is the ``attitude_p`` kernel (kernels.py); this class is its readable face.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

import rig.control.px4.kernels as k
from rig.control.px4.params import FcParams


class AttitudeP:
    """PX4 AttitudeControl: quaternion-error P with reduced attitude first, yaw weighted.

    The reduced setpoint turns the current thrust axis onto the desired one by the shortest
    rotation (roll/pitch first); the remaining yaw is blended in with MC_YAW_WEIGHT; the
    error eq = 2 imag(canonical(q^-1 q_d)) times (MC_ROLL_P, MC_PITCH_P, MC_YAW_P / w) gives
    the body rate setpoint (FRD, rad/s), limited to MC_*RATE_MAX. For small errors the
    yaw gain is effectively MC_YAW_P. ``P``/``S``: the kernels' arrays to share; own if None.
    """

    def __init__(self, params: FcParams, P: np.ndarray | None = None, S: np.ndarray | None = None) -> None:
        self.p = params
        self.limits = (params.rollrate_max_rad, params.pitchrate_max_rad, params.yawrate_max_rad)
        self._P = k.pack_params(params) if P is None else P
        self._S = k.new_state(params) if S is None else S

    def update(self, q: Sequence[float], q_sp: Sequence[float], yaw_weight: float | None = None) -> np.ndarray:
        """Rate setpoint (3,) from attitude q and setpoint q_sp (w-first, body->world)."""
        w = self.p.yaw_weight if yaw_weight is None else float(yaw_weight)
        w = min(max(w, 0.0), 1.0)
        r = self.update_f((float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                          (float(q_sp[0]), float(q_sp[1]), float(q_sp[2]), float(q_sp[3])), w)
        return np.array(r)

    def update_f(self, q: tuple[float, float, float, float], qd: tuple[float, float, float, float],
                 w: float) -> tuple[float, float, float]:
        """Float-tuple version of ``update`` (the setpoint goes into the shared q_sp slot)."""
        S = self._S
        S[k.QSP:k.QSP + 4] = qd
        k.attitude_p(self._P, S, q[0], q[1], q[2], q[3], w)
        return (S[k.RATE_SP], S[k.RATE_SP + 1], S[k.RATE_SP + 2])


__all__ = ["AttitudeP"]
