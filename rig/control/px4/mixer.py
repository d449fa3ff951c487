"""Control allocation for a quad X (PX4's control_allocator, airmode off).

    mix = mix_quad_x_detail(thrust, torque)   # torque in vehicle units (after torque_scale)
    motors = mix.motors                        # (4,) in [0, 1], PX4 motor order

Motor order and signs follow docs/conventions.md: 1 FR (CCW), 2 RL (CCW), 3 FL (CW), 4 RR (CW).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import rig.control.px4.kernels as k
from rig.control.px4.kernels import (  # PX4 order 1 FR, 2 RL, 3 FL, 4 RR
    MIX_PITCH,
    MIX_ROLL,
    MIX_YAW,
)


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


Motors = tuple[float, float, float, float]
_OUT = np.zeros(10)  # the kernel's result: motors (4), sat_pos (3), sat_neg (3)


def mix_quad_x_f(thrust: float, ur: float, up: float, uy: float
                 ) -> tuple[Motors, tuple[bool, bool, bool], tuple[bool, bool, bool]]:
    """``mix_quad_x_detail`` on floats: (motors, sat_pos, sat_neg). The kernel (kernels.py
    ``mix_quad_x``) answers "every motor already in range" without computing PX4's gains (the
    usual case in flight), adding the signed zeros the two zero shifts would add."""
    o = _OUT
    k.mix_quad_x(thrust, ur, up, uy, o, 0)
    return ((o[0], o[1], o[2], o[3]), (o[4] != 0.0, o[5] != 0.0, o[6] != 0.0),
            (o[7] != 0.0, o[8] != 0.0, o[9] != 0.0))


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
                     thrust=(((m0 + m1) + m2) + m3) / 4.0, achieved=k.allocated(m0, m1, m2, m3))


def mix_quad_x(thrust: float, torque: Sequence[float]) -> np.ndarray:
    """Motor commands (4,) in [0, 1], PX4 order, from collective thrust and normalized torque
    (vehicle units, i.e. after ``torque_scale``). See ``mix_quad_x_detail``."""
    return mix_quad_x_detail(thrust, torque).motors


__all__ = ["MIX_PITCH", "MIX_ROLL", "MIX_YAW", "MixResult", "mix_quad_x", "mix_quad_x_detail", "mix_quad_x_f"]
