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


_MR = tuple(m * _INV_SQRT2 for m in MIX_ROLL)  # normalized mix columns (PX4 normalize_rpy)
_MP = tuple(m * _INV_SQRT2 for m in MIX_PITCH)
_MY = MIX_YAW
_MT = (-1.0, -1.0, -1.0, -1.0)  # THRUST_Z column (the control is -thrust, NED)
_UNALLOCATED_EPS = 1.2e-7  # FLT_EPSILON: PX4 flags an axis saturated above this


@dataclass(slots=True)
class MixResult:
    """Mixer output: motors (4,) in [0, 1]; per-axis saturation flags (roll, pitch, yaw) in the
    positive / negative direction (PX4: the sign of the unallocated torque, fed back to the
    rate integrators); the collective thrust and the torque the motors actually produce
    (normalized, as the allocator's getAllocatedControl)."""

    motors: np.ndarray
    sat_pos: tuple[bool, bool, bool]
    sat_neg: tuple[bool, bool, bool]
    thrust: float
    achieved: tuple[float, float, float]


def _gain(d: Sequence[float], a: list[float], hi: float) -> float:
    """PX4 computeDesaturationGain: k_min + k_max over the motors outside [0, hi]."""
    k_min = k_max = 0.0
    for i in range(4):
        if abs(d[i]) < 0.2:  # weak effectiveness: not used to desaturate
            continue
        if a[i] < 0.0:
            k = -a[i] / d[i]
            k_min, k_max = min(k_min, k), max(k_max, k)
        if a[i] > hi:
            k = (hi - a[i]) / d[i]
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def _desaturate(a: list[float], d: Sequence[float], increase_only: bool = False, hi: float = 1.0) -> None:
    """PX4 desaturateActuators: shift along d to bring the motors into range, then half again."""
    g = _gain(d, a, hi)
    if increase_only and g < 0.0:
        return
    for i in range(4):
        a[i] += g * d[i]
    g = 0.5 * _gain(d, a, hi)
    for i in range(4):
        a[i] += g * d[i]


def mix_quad_x_detail(thrust: float, torque: Sequence[float]) -> MixResult:
    """Quad-X allocation as PX4's ControlAllocationSequentialDesaturation with MC_AIRMODE 0.

    motor_i = T + (r_i u_roll + p_i u_pitch)/sqrt(2) + y_i u_yaw (PX4 normalize_rpy for a quad
    X). Desaturation, in PX4's order: (1) lower the collective thrust if a motor is above 1 -
    never raise it (airmode off: a motor below 0 is not lifted by adding thrust); (2) reduce
    roll, then (3) pitch, until the motors fit; (4) add yaw and reduce it to fit (a motor may
    go 15 % above 1 at this step, to keep some yaw at full thrust); (5) lower the thrust again
    if a motor is still above 1. Finally the outputs are clipped to [0, 1].
    """
    t = min(max(float(thrust), 0.0), 1.0)
    ur, up, uy = float(torque[0]), float(torque[1]), float(torque[2])
    a = [t + _MR[i] * ur + _MP[i] * up for i in range(4)]
    _desaturate(a, _MT, increase_only=True)
    _desaturate(a, _MR)
    _desaturate(a, _MP)
    for i in range(4):
        a[i] += _MY[i] * uy
    _desaturate(a, _MY, hi=1.15)
    _desaturate(a, _MT, increase_only=True)
    # clip to [0, 1] and the allocated controls in plain floats (numpy costs microseconds
    # per call on 4 values); the mean is summed in numpy's order for n < 8
    m0, m1, m2, m3 = (min(max(v, 0.0), 1.0) for v in a)
    mr = (_MR[0] * m0 + _MR[1] * m1 + _MR[2] * m2 + _MR[3] * m3) * 0.5
    mp = (_MP[0] * m0 + _MP[1] * m1 + _MP[2] * m2 + _MP[3] * m3) * 0.5
    my = (_MY[0] * m0 + _MY[1] * m1 + _MY[2] * m2 + _MY[3] * m3) * 0.25
    un = (ur - mr, up - mp, uy - my)
    eps = _UNALLOCATED_EPS
    return MixResult(motors=np.array((m0, m1, m2, m3)),
                     sat_pos=(un[0] > eps, un[1] > eps, un[2] > eps),
                     sat_neg=(un[0] < -eps, un[1] < -eps, un[2] < -eps),
                     thrust=(((m0 + m1) + m2) + m3) / 4.0, achieved=(mr, mp, my))


def mix_quad_x(thrust: float, torque: Sequence[float]) -> np.ndarray:
    """Motor commands (4,) in [0, 1], PX4 order, from collective thrust and normalized torque
    (vehicle units, i.e. after ``torque_scale``). See ``mix_quad_x_detail``."""
    return mix_quad_x_detail(thrust, torque).motors


__all__ = ["MIX_PITCH", "MIX_ROLL", "MIX_YAW", "MixResult", "mix_quad_x", "mix_quad_x_detail"]
