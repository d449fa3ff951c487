"""Frame conversions between MuJoCo (ENU world, FLU body) and the rig (NED world, FRD body).

Only rig/physics/ uses MuJoCo frames; everything the plant returns is NED/FRD (see
docs/conventions.md). Quaternions are w-first [w, x, y, z] and rotate body vectors into the
world frame. The quaternion maths itself (products, rotation matrices, Euler angles) is in
rig/geometry.py; ``quat_mul``, ``quat_to_rotmat``, ``quat_from_rotvec`` and ``quat_from_euler``
are re-exported here for existing imports.

Both axis changes are 180-degree rotations, hence their own inverses:
- ENU <-> NED: (x, y, z) -> (y, x, -z), rotation P = 180 deg about (1, 1, 0)/sqrt(2).
- FLU <-> FRD: (x, y, z) -> (x, -y, -z), rotation Q = 180 deg about x.
R_ned_frd = P R_enu_flu Q, and the same formula maps back. As quaternions with
s = 1/sqrt(2): q_ned = s (w + z, x + y, x - y, w - z) for q_enu = (w, x, y, z).
"""

from __future__ import annotations

import math

import numpy as np

from rig.geometry import quat_from_euler, quat_from_rotvec, quat_mul, quat_to_rotmat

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
    """Attitude quaternion (body FLU -> world ENU) -> (body FRD -> world NED), w >= 0.

    On plain floats (the plant's state, 250 times a second: numpy costs about a microsecond
    per operation on 4 values); the same float operations as on arrays, so the same bits."""
    w, x, y, z = np.asarray(q, dtype=float).tolist()
    out = np.array(((w + z) * _S, (x + y) * _S, (x - y) * _S, (w - z) * _S))
    if out[0] < 0.0:  # canonical sign: q and -q are the same rotation
        out = -out
    return out


quat_ned_to_mujoco = quat_mujoco_to_ned  # the map is an involution (up to sign)


__all__ = [
    "enu_to_ned", "flu_to_frd", "frd_to_flu", "ned_to_enu", "quat_from_euler", "quat_from_rotvec",
    "quat_mujoco_to_ned", "quat_mul", "quat_ned_to_mujoco", "quat_to_rotmat",
]
