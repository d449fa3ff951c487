"""Control allocation for a quad X (PX4's control_allocator, airmode off).

    mix = mix_quad_x_detail(thrust, torque)   # torque in vehicle units (after torque_scale)
    motors = mix.motors                        # (4,) in [0, 1], PX4 motor order

Motor order and signs follow docs/conventions.md: 1 FR (CCW), 2 RL (CCW), 3 FL (CW), 4 RR (CW).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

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


# PX4 skips a motor whose effectiveness is below 0.2 when it computes a desaturation gain. In
# a quad X's normalized columns every entry is +-1/sqrt(2) or +-1, so the skip never applies
# and `_gain` leaves the test out (this check keeps that true if a column is ever edited).
assert min(abs(x) for col in (_MR, _MP, _MY, _MT) for x in col) >= 0.2
# 0.0 * column: what adding a zero gain to the motors adds (a signed zero per motor, see
# `_desaturate`'s shortcut)
_ZR, _ZP, _ZY, _ZT = (tuple(0.0 * x for x in col) for col in (_MR, _MP, _MY, _MT))
# Several zero shifts in a row add their zeros' sum (x + z1 + z2 = x + (z1 + z2) when z1, z2
# are signed zeros): what steps (1)-(3), and (4)-(5), add when the motors are in [0, 1]
_Z_RP = tuple((t + r) + p for t, r, p in zip(_ZT, _ZR, _ZP))
_Z_YT = tuple(y + t for y, t in zip(_ZY, _ZT))

Motors = tuple[float, float, float, float]


def _gain(d: Motors, a: Motors, hi: float) -> float:
    """PX4 computeDesaturationGain: k_min + k_max over the motors outside [0, hi]."""
    k_min = k_max = 0.0
    for ai, di in zip(a, d):
        if ai < 0.0:
            k = -ai / di
        elif ai > hi:
            k = (hi - ai) / di
        else:
            continue
        if k < k_min:  # min(k_min, k) and max(k_max, k), without two builtin calls
            k_min = k
        if k > k_max:
            k_max = k
    return k_min + k_max


def _desaturate(a: Motors, d: Motors, zero_d: Motors, increase_only: bool = False,
                hi: float = 1.0) -> Motors:
    """PX4 desaturateActuators: shift along d to bring the motors into range, then half again.

    The mixer runs five of these on every fc tick, and in flight the motors are nearly always
    in range already. Then both of PX4's gains are 0 and the shifts add 0 * d: that case is
    answered first, adding ``zero_d`` (= 0.0 * d) once, which gives the same bits as the two
    zero shifts (only a motor at -0.0 can change, to +0.0, and it does so in both ways)."""
    a0, a1, a2, a3 = a
    if 0.0 <= min(a) and max(a) <= hi:
        return (a0 + zero_d[0], a1 + zero_d[1], a2 + zero_d[2], a3 + zero_d[3])
    g = _gain(d, a, hi)
    if increase_only and g < 0.0:
        return a
    d0, d1, d2, d3 = d
    a0, a1, a2, a3 = a0 + g * d0, a1 + g * d1, a2 + g * d2, a3 + g * d3
    g = 0.5 * _gain(d, (a0, a1, a2, a3), hi)
    return (a0 + g * d0, a1 + g * d1, a2 + g * d2, a3 + g * d3)


def _allocated(m0: float, m1: float, m2: float, m3: float) -> tuple[float, float, float]:
    """The torque the motors produce (the allocator's getAllocatedControl); the mean is
    summed in numpy's order for n < 8."""
    return ((_MR[0] * m0 + _MR[1] * m1 + _MR[2] * m2 + _MR[3] * m3) * 0.5,
            (_MP[0] * m0 + _MP[1] * m1 + _MP[2] * m2 + _MP[3] * m3) * 0.5,
            (_MY[0] * m0 + _MY[1] * m1 + _MY[2] * m2 + _MY[3] * m3) * 0.25)


def mix_quad_x_f(thrust: float, ur: float, up: float, uy: float
                 ) -> tuple[Motors, tuple[bool, bool, bool], tuple[bool, bool, bool]]:
    """Float version of ``mix_quad_x_detail`` (the fc's hot path, on plain floats: numpy
    costs about a microsecond per call on 4 values): (motors, sat_pos, sat_neg)."""
    t = min(max(thrust, 0.0), 1.0)
    mr, mp = _MR, _MP
    a = (t + mr[0] * ur + mp[0] * up, t + mr[1] * ur + mp[1] * up,
         t + mr[2] * ur + mp[2] * up, t + mr[3] * ur + mp[3] * up)
    # steps (1)-(3) of mix_quad_x_detail; each has nothing to do if the motors are in [0, 1]
    # (nearly always in flight), and then they add only signed zeros, checked for once here
    if 0.0 <= min(a) and max(a) <= 1.0:
        z = _Z_RP
        a = (a[0] + z[0], a[1] + z[1], a[2] + z[2], a[3] + z[3])
    else:
        a = _desaturate(a, _MT, _ZT, increase_only=True)
        a = _desaturate(a, _MR, _ZR)
        a = _desaturate(a, _MP, _ZP)
    my = _MY
    a = (a[0] + my[0] * uy, a[1] + my[1] * uy, a[2] + my[2] * uy, a[3] + my[3] * uy)
    if 0.0 <= min(a) and max(a) <= 1.0:  # steps (4) and (5), the same way
        z = _Z_YT
        a0, a1, a2, a3 = a[0] + z[0], a[1] + z[1], a[2] + z[2], a[3] + z[3]
    else:
        a = _desaturate(a, _MY, _ZY, hi=1.15)
        a0, a1, a2, a3 = _desaturate(a, _MT, _ZT, increase_only=True)
    m0 = min(max(a0, 0.0), 1.0)  # clip to [0, 1]
    m1 = min(max(a1, 0.0), 1.0)
    m2 = min(max(a2, 0.0), 1.0)
    m3 = min(max(a3, 0.0), 1.0)
    ar, ap, ay = _allocated(m0, m1, m2, m3)
    nr, np_, ny = ur - ar, up - ap, uy - ay  # unallocated torque
    eps = _UNALLOCATED_EPS
    return ((m0, m1, m2, m3), (nr > eps, np_ > eps, ny > eps), (nr < -eps, np_ < -eps, ny < -eps))


def mix_quad_x_detail(thrust: float, torque: Sequence[float]) -> MixResult:
    """Quad-X allocation as PX4's ControlAllocationSequentialDesaturation with MC_AIRMODE 0.

    motor_i = T + (r_i u_roll + p_i u_pitch)/sqrt(2) + y_i u_yaw (PX4 normalize_rpy for a quad
    X). Desaturation, in PX4's order: (1) lower the collective thrust if a motor is above 1 -
    never raise it (airmode off: a motor below 0 is not lifted by adding thrust); (2) reduce
    roll, then (3) pitch, until the motors fit; (4) add yaw and reduce it to fit (a motor may
    go 15 % above 1 at this step, to keep some yaw at full thrust); (5) lower the thrust again
    if a motor is still above 1. Finally the outputs are clipped to [0, 1].
    """
    m, sat_pos, sat_neg = mix_quad_x_f(float(thrust), float(torque[0]), float(torque[1]), float(torque[2]))
    m0, m1, m2, m3 = m
    return MixResult(motors=np.array(m), sat_pos=sat_pos, sat_neg=sat_neg,
                     thrust=(((m0 + m1) + m2) + m3) / 4.0, achieved=_allocated(m0, m1, m2, m3))


def mix_quad_x(thrust: float, torque: Sequence[float]) -> np.ndarray:
    """Motor commands (4,) in [0, 1], PX4 order, from collective thrust and normalized torque
    (vehicle units, i.e. after ``torque_scale``). See ``mix_quad_x_detail``."""
    return mix_quad_x_detail(thrust, torque).motors


__all__ = ["MIX_PITCH", "MIX_ROLL", "MIX_YAW", "MixResult", "mix_quad_x", "mix_quad_x_detail", "mix_quad_x_f"]
