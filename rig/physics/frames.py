"""Frame conversions between MuJoCo (ENU world, FLU body) and the rig (NED world, FRD body).

Only rig/physics/ uses MuJoCo frames; everything the plant returns is NED/FRD (see
docs/conventions.md). Quaternions are w-first [w, x, y, z] and rotate body vectors into the
world frame.

Both axis changes are 180-degree rotations, hence their own inverses:
- ENU <-> NED: (x, y, z) -> (y, x, -z), rotation P = 180 deg about (1, 1, 0)/sqrt(2).
- FLU <-> FRD: (x, y, z) -> (x, -y, -z), rotation Q = 180 deg about x.
R_ned_frd = P R_enu_flu Q, and the same formula maps back. As quaternions with
s = 1/sqrt(2): q_ned = s (w + z, x + y, x - y, w - z) for q_enu = (w, x, y, z).
"""

from __future__ import annotations

import math

import numpy as np

_S = math.sqrt(0.5)


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vector ENU -> NED (also NED -> ENU). Fresh array."""
    return np.array((v[1], v[0], -v[2]), dtype=float)


ned_to_enu = enu_to_ned


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vector FLU -> FRD (also FRD -> FLU). Fresh array."""
    return np.array((v[0], -v[1], -v[2]), dtype=float)


frd_to_flu = flu_to_frd


def quat_mujoco_to_ned(q: np.ndarray) -> np.ndarray:
    """Attitude quaternion (body FLU -> world ENU) -> (body FRD -> world NED), w >= 0."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out = np.array((w + z, x + y, x - y, w - z), dtype=float) * _S
    if out[0] < 0.0:  # canonical sign: q and -q are the same rotation
        out = -out
    return out


quat_ned_to_mujoco = quat_mujoco_to_ned  # the map is an involution (up to sign)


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
