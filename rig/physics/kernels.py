"""Compiled per-sample kernels of the sim: the plant's state extraction and the sensor model.

A plant state travels as one flat float64 vector (``STATE_LEN`` values, the slices below),
which `PlantState.from_flat` wraps without copying::

    x = np.empty(STATE_LEN)
    extract_state(xpos, xquat, qvel, qacc, ..., x)   # Plant.state(): MuJoCo ENU/FLU -> NED/FRD
    noisy_state(x, std, z, at, out)                   # SensorNoise: out = x plus noise

Both are the Python they replace, operation for operation (the same float64 operations in
the same order: no fused multiply-add, sums left to right as numpy's ``dot`` of 3 and 4
values gives them here), so lockstep's bits do not change (`rig hash`). The random draws stay
in numpy's Generator (rig/physics/sensors.py): numba's own generator is another stream.
"""

from __future__ import annotations

import math

import numpy as np

from rig.jit import njit, warmer

POS, VEL, QUAT, OMEGA, ACC = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 16)
SWING_N, SWING_E, RATE_N, RATE_E = 16, 17, 18, 19
PAYLOAD, THRUST = slice(20, 23), slice(23, 27)
STATE_LEN = 27

# flags of extract_state
TRANSLATES, ROTATES, LINKED, HOOK = 1, 2, 4, 8

_S = math.sqrt(0.5)

# Where each noisy quantity's draws start in `z` (-1: no noise), in this order
# (rig/physics/sensors.py draws them in this order too).
AT_POS, AT_VEL, AT_ATT, AT_RATE, AT_ACC, AT_SWING, AT_SWING_RATE = range(7)


@njit
def extract_state(frame_pos, frame_quat, lin_vel, lin_acc, ang_vel, mass_pos, hook_pos, mass_vel6,
                  frame_vel6, thrust, flags, out):  # pragma: no cover - compiled; tested through Plant.state
    """The plant's truth in NED/FRD into `out` (see the module doc for the layout).

    Inputs are MuJoCo's views after mj_forward (ENU world, FLU body); `mass_vel6` and
    `frame_vel6` are mj_objectVelocity's [angular, linear] of the first mass and of the frame
    (read only with LINKED, and HOOK on a rotating frame)."""
    pe, pn, pu = frame_pos[0], frame_pos[1], frame_pos[2]
    out[0], out[1], out[2] = pn, pe, -pu
    w, x, y, z = frame_quat[0], frame_quat[1], frame_quat[2], frame_quat[3]
    q0, q1, q2, q3 = (w + z) * _S, (x + y) * _S, (x - y) * _S, (w - z) * _S
    if q0 < 0.0:  # canonical sign: q and -q are the same rotation
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    out[6], out[7], out[8], out[9] = q0, q1, q2, q3
    ve = vn = vu = 0.0
    if flags & TRANSLATES:
        ve, vn, vu = lin_vel[0], lin_vel[1], lin_vel[2]
        out[3], out[4], out[5] = vn, ve, -vu
        out[13], out[14], out[15] = lin_acc[1], lin_acc[0], -lin_acc[2]
    else:
        out[3] = out[4] = out[5] = out[13] = out[14] = out[15] = 0.0
    if flags & ROTATES:
        out[10], out[11], out[12] = ang_vel[0], -ang_vel[1], -ang_vel[2]  # FLU -> FRD
    else:
        out[10] = out[11] = out[12] = 0.0
    sn = se = rn_ = re_ = 0.0
    if flags & LINKED:
        le, ln, lu = mass_pos[0], mass_pos[1], mass_pos[2]
        out[20], out[21], out[22] = ln, le, -lu
        if flags & HOOK:  # the cable's pivot: the hook (link 1's body origin)
            he, hn, hu = hook_pos[0], hook_pos[1], hook_pos[2]
        else:
            he, hn, hu = pe, pn, pu
        dn, de, dd = ln - hn, le - he, hu - lu
        me, mn, mu = mass_vel6[3], mass_vel6[4], mass_vel6[5]
        if flags & HOOK and flags & ROTATES:  # v + omega x r, omega in NED, r from the CoM
            a0, a1, a2 = frame_vel6[1], frame_vel6[0], -frame_vel6[2]
            b0, b1, b2 = hn - pn, he - pe, pu - hu
            hvn = out[3] + (a1 * b2 - a2 * b1)
            hve = out[4] + (a2 * b0 - a0 * b2)
            hvd = out[5] + (a0 * b1 - a1 * b0)
        elif flags & TRANSLATES:  # the hook moves with the frame's CoM
            hvn, hve, hvd = vn, ve, -vu
        else:
            hvn = hve = hvd = 0.0
        rn, re, rd = mn - hvn, me - hve, -mu - hvd  # the mass's velocity relative to the hook, NED
        sn = math.atan2(dn, dd)
        se = math.atan2(de, dd)
        rn_ = (dd * rn - dn * rd) / (dn * dn + dd * dd)
        re_ = (dd * re - de * rd) / (de * de + dd * dd)
    else:
        out[20], out[21], out[22] = pn, pe, -pu
    out[16], out[17], out[18], out[19] = sn, se, rn_, re_
    for i in range(4):
        out[23 + i] = thrust[i]


@njit
def noisy_state(x, std, z, at, out):  # pragma: no cover - compiled; tested through SensorNoise
    """`out` = the flat state `x` plus noise `std * z` (z: the draws, `at`: where each quantity's
    start, -1 for none); attitude noise is a rotation vector applied on the body side."""
    for i in range(STATE_LEN):
        out[i] = x[i]
    for k, first in ((AT_POS, 0), (AT_VEL, 3), (AT_RATE, 10), (AT_ACC, 13)):
        j = at[k]
        if j >= 0:
            for i in range(3):
                out[first + i] = x[first + i] + std[j + i] * z[j + i]
    j = at[AT_SWING]
    if j >= 0:
        out[SWING_N] = x[SWING_N] + std[j] * z[j]
        out[SWING_E] = x[SWING_E] + std[j + 1] * z[j + 1]
    j = at[AT_SWING_RATE]
    if j >= 0:
        out[RATE_N] = x[RATE_N] + std[j] * z[j]
        out[RATE_E] = x[RATE_E] + std[j + 1] * z[j + 1]
    j = at[AT_ATT]
    if j >= 0:  # q * dq(rv), normalised, w >= 0 (geometry.quat_mul(q, quat_from_rotvec(rv)))
        r0, r1, r2 = std[j] * z[j], std[j + 1] * z[j + 1], std[j + 2] * z[j + 2]
        angle = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if angle < 1e-12:
            nrm = math.sqrt(1.0 + 0.25 * angle * angle)
            bw, bx, by, bz = 1.0 / nrm, 0.5 * r0 / nrm, 0.5 * r1 / nrm, 0.5 * r2 / nrm
        else:
            sa = math.sin(0.5 * angle) / angle
            bw, bx, by, bz = math.cos(0.5 * angle), r0 * sa, r1 * sa, r2 * sa
        aw, ax, ay, az = x[6], x[7], x[8], x[9]
        w = aw * bw - ax * bx - ay * by - az * bz
        qx = aw * bx + ax * bw + ay * bz - az * by
        qy = aw * by - ax * bz + ay * bw + az * bx
        qz = aw * bz + ax * by - ay * bx + az * bw
        n = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        w, qx, qy, qz = w / n, qx / n, qy / n, qz / n
        if w < 0:
            w, qx, qy, qz = -w, -qx, -qy, -qz
        out[6], out[7], out[8], out[9] = w, qx, qy, qz


@warmer
def _warm() -> None:
    v3, v6, out = np.zeros(3), np.zeros(6), np.zeros(STATE_LEN)
    below = np.array((0.0, 0.0, -0.5))  # a mass hanging below the hook
    extract_state(v3, np.array((1.0, 0, 0, 0)), v3, v3, v3, below, v3, v6, v6, np.zeros(4), 15, out)
    noisy_state(out, np.ones(3), np.zeros(3), np.array((0, -1, -1, -1, -1, -1, -1), dtype=np.int64),
                out.copy())
