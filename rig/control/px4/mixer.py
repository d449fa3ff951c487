"""Control allocation for a quad X (PX4's control_allocator, airmode off).

    mix = mix_quad_x_detail(thrust, torque)   # torque in vehicle units (after torque_scale)
    motors = mix.motors                        # (4,) in [0, 1], PX4 motor order

Motor order and signs follow docs/conventions.md: 1 FR (CCW), 2 RL (CCW), 3 FL (CW), 4 RR (CW).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

_INV_SQRT2 = 1.0 / math.sqrt(2.0)

# per-motor signs, PX4 order 1 FR, 2 RL, 3 FL, 4 RR (docs/conventions.md)
MIX_ROLL = (-1.0, 1.0, 1.0, -1.0)  # roll + (right side down) from the left motors 2, 3
MIX_PITCH = (1.0, -1.0, 1.0, -1.0)  # pitch + (nose up) from the front motors 1, 3
MIX_YAW = (1.0, 1.0, -1.0, -1.0)  # yaw + (nose right) from the CCW motors 1, 2


@dataclass(slots=True)
class MixResult:
    """Mixer output: motors (4,) in [0, 1]; per-axis saturation flags (roll, pitch, yaw)
    in the positive / negative direction; the roll-pitch and yaw scale factors applied."""

    motors: np.ndarray
    sat_pos: tuple[bool, bool, bool]
    sat_neg: tuple[bool, bool, bool]
    rp_scale: float
    yaw_scale: float


def mix_quad_x_detail(thrust: float, torque: Sequence[float]) -> MixResult:
    """Quad-X mixer with PX4's normalization and thrust > roll/pitch > yaw priority.

    motor_i = T + (r_i u_roll + p_i u_pitch)/sqrt(2) + y_i u_yaw (PX4 normalize_rpy for a
    quad X). Desaturation: the collective T is kept (clipped to [0, 1]); if roll/pitch alone
    would leave [0, 1] they are scaled down together (direction kept); then yaw is reduced
    to what is left; finally the outputs are clipped to [0, 1].
    """
    t = min(max(float(thrust), 0.0), 1.0)
    ur, up, uy = float(torque[0]), float(torque[1]), float(torque[2])
    # roll/pitch part per motor (MIX_ROLL, MIX_PITCH): (d1, -d1, d2, -d2)
    d1 = (up - ur) * _INV_SQRT2
    d2 = (up + ur) * _INV_SQRT2
    dmax = max(abs(d1), abs(d2))
    head = min(t, 1.0 - t)  # room for a symmetric +-d around t
    k_rp = 1.0 if dmax <= head else head / dmax
    b1, b2, b3, b4 = t + k_rp * d1, t - k_rp * d1, t + k_rp * d2, t - k_rp * d2
    # yaw part (MIX_YAW): (+uy, +uy, -uy, -uy); largest k_y in [0, 1] that fits
    if uy > 0.0:
        room = min(1.0 - b1, 1.0 - b2, b3, b4)
    elif uy < 0.0:
        room = min(b1, b2, 1.0 - b3, 1.0 - b4)
    else:
        room = 1.0
    ay = abs(uy)
    k_y = 1.0 if ay <= room else max(0.0, room) / ay
    yk = k_y * uy
    m = np.array((b1 + yk, b2 + yk, b3 - yk, b4 - yk))
    np.clip(m, 0.0, 1.0, out=m)
    rp_sat = k_rp < 1.0 - 1e-9
    y_sat = k_y < 1.0 - 1e-9
    return MixResult(motors=m,
                     sat_pos=(rp_sat and ur > 0.0, rp_sat and up > 0.0, y_sat and uy > 0.0),
                     sat_neg=(rp_sat and ur < 0.0, rp_sat and up < 0.0, y_sat and uy < 0.0),
                     rp_scale=k_rp, yaw_scale=k_y)


def mix_quad_x(thrust: float, torque: Sequence[float]) -> np.ndarray:
    """Motor commands (4,) in [0, 1], PX4 order, from collective thrust and normalized torque
    (vehicle units, i.e. after ``torque_scale``). See ``mix_quad_x_detail``."""
    return mix_quad_x_detail(thrust, torque).motors


__all__ = ["MIX_PITCH", "MIX_ROLL", "MIX_YAW", "MixResult", "mix_quad_x", "mix_quad_x_detail"]
