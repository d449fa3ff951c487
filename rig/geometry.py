"""Quaternions and rotations, in the rig's conventions (docs/conventions.md).

Quaternions are w-first ``(w, x, y, z)`` and rotate body vectors (FRD) into the world frame
(NED): ``v_world = R(q) v_body``. One module for all of the rig: the plant's sensor model,
the fc core (rig/control/px4/) and the MAVLink streams use these functions; the MuJoCo frame
changes (ENU/FLU) are in rig/physics/frames.py.

Two flavours of the same maths:

- array functions (``quat_mul``, ``quat_to_rotmat``, ``quat_from_rotvec``, ``quat_from_euler``)
  take and return numpy arrays;
- tuple functions (``qmul``, ``qnorm``, ``dcm_z``, ``q_from_two_vectors``, ``q_from_dcm``,
  ``yaw_from_quat``, ``euler_from_quat``, ``rotate_world_to_body``) take and return plain
  float tuples: the fc's 250 Hz hot path, where numpy's per-call overhead dominates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


# --------------------------------------------------------------------------- arrays


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (w-first)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        dtype=float,
    )


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3x3) of a unit quaternion (w-first): v_world = R @ v_body."""
    w, x, y, z = q
    return np.array(
        (
            (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
        ),
        dtype=float,
    )


def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation vector (axis * angle, rad)."""
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return np.array((1.0, 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]), dtype=float) / math.sqrt(
            1.0 + 0.25 * angle * angle
        )
    s = math.sin(0.5 * angle) / angle
    return np.array((math.cos(0.5 * angle), r[0] * s, r[1] * s, r[2] * s), dtype=float)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion (FRD -> NED) from aerospace Z-Y-X Euler angles (rad): yaw, then pitch, roll."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return np.array(
        (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ),
        dtype=float,
    )


# --------------------------------------------------------------------------- float tuples


def qmul(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b (w-first), on tuples."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def qnorm(q: Quat) -> Quat:
    """q / |q|; the identity for a (near) zero quaternion."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if n < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def dcm_z(q: Quat) -> Vec3:
    """Third column of R(q): the body z axis (FRD down) expressed in the world frame."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z)


def q_from_two_vectors(src: Vec3, dst: Vec3) -> Quat:
    """Shortest rotation taking src to dst (PX4 matrix::Quaternion(src, dst))."""
    cx = src[1] * dst[2] - src[2] * dst[1]
    cy = src[2] * dst[0] - src[0] * dst[2]
    cz = src[0] * dst[1] - src[1] * dst[0]
    dt = src[0] * dst[0] + src[1] * dst[1] + src[2] * dst[2]
    if math.sqrt(cx * cx + cy * cy + cz * cz) < 1e-5 and dt < 0.0:
        ax_, ay_, az_ = abs(src[0]), abs(src[1]), abs(src[2])
        if ax_ < ay_:
            v = (1.0, 0.0, 0.0) if ax_ < az_ else (0.0, 0.0, 1.0)
        else:
            v = (0.0, 1.0, 0.0) if ay_ < az_ else (0.0, 0.0, 1.0)
        cx = src[1] * v[2] - src[2] * v[1]
        cy = src[2] * v[0] - src[0] * v[2]
        cz = src[0] * v[1] - src[1] * v[0]
        w = 0.0
    else:
        w = dt + math.sqrt((src[0] ** 2 + src[1] ** 2 + src[2] ** 2) * (dst[0] ** 2 + dst[1] ** 2 + dst[2] ** 2))
    return qnorm((w, cx, cy, cz))


def q_from_dcm(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float,
               r20: float, r21: float, r22: float) -> Quat:
    """Rotation matrix (rows) -> w-first unit quaternion with w >= 0 (Shepperd's method)."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2.0
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2.0
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11) * 2.0
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return qnorm(q)


def yaw_from_quat(q: Sequence[float]) -> float:
    """ZYX yaw (rad) of a w-first body->world quaternion."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def euler_from_quat(q: Sequence[float]) -> Vec3:
    """ZYX roll, pitch, yaw (rad) of a w-first body->world quaternion (PX4's Eulerf)."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def rotate_world_to_body(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """R(q)^T v: a NED vector in body FRD."""
    w, x, y, z = (float(a) for a in q)
    r = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
         (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
         (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    return tuple(sum(r[i][j] * float(v[i]) for i in range(3)) for j in range(3))  # type: ignore[return-value]  # a generator of exactly three floats


__all__ = [
    "Quat", "Vec3", "dcm_z", "euler_from_quat", "q_from_dcm", "q_from_two_vectors", "qmul",
    "qnorm", "quat_from_euler", "quat_from_rotvec", "quat_mul", "quat_to_rotmat",
    "rotate_world_to_body", "yaw_from_quat",
]
