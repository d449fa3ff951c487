"""Sensor noise: a noisy copy of a PlantState (white Gaussian, seeded).

Usage::

    noise = SensorNoise(pos_m=0.01, vel_mps=0.02, att_rad=0.002, rate_radps=0.01,
                        swing_rad=0.005, seed=7)
    measured = noise.apply(plant.state())      # the input state is never modified

Standard deviations per axis. Attitude noise is a small random rotation: a rotation vector
drawn N(0, att_rad^2) per body axis, applied on the body side (q_meas = q * dq). Swing angle
noise is added to swing_n / swing_e; `swing_rate_radps` and `acc_mps2` (optional, default 0)
do the same for the swing rates and the acceleration. Motor thrust, time and payload
positions are copied unchanged. A zero std draws nothing, so all-zero noise returns an
identical copy.

One sample draws all its noise in one `standard_normal(n)` call, n = the axes with a std > 0
in the order pos, vel, att, rate, acc, swing, swing rate: the same stream, value for value, as
one draw per quantity (numpy's Generator has no cache between calls), so the bits are too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rig.geometry import quat_from_rotvec
from rig.physics.plant import PlantState

# (std field, axes), in draw order
_NOISY = (("pos_m", 3), ("vel_mps", 3), ("att_rad", 3), ("rate_radps", 3), ("acc_mps2", 3),
          ("swing_rad", 2), ("swing_rate_radps", 2))


@dataclass
class SensorNoise:
    pos_m: float = 0.0  # m, std per NED axis
    vel_mps: float = 0.0  # m/s, std per NED axis
    att_rad: float = 0.0  # rad, std of the rotation vector per body axis
    rate_radps: float = 0.0  # rad/s, std per FRD axis
    swing_rad: float = 0.0  # rad, std of swing_n and swing_e
    seed: int = 0
    swing_rate_radps: float = 0.0  # rad/s, std of swing_rate_n and swing_rate_e
    acc_mps2: float = 0.0  # m/s^2, std per NED axis

    _rng: np.random.Generator = field(init=False, repr=False)
    _std: np.ndarray = field(init=False, repr=False)  # the std of every drawn axis
    _at: dict[str, int] = field(init=False, repr=False)  # std field -> its first axis in a draw

    def __post_init__(self) -> None:
        for name, _ in _NOISY:
            v = getattr(self, name)
            if not (v >= 0 and np.isfinite(v)):
                raise ValueError(f"sensor noise: {name} must be a finite std >= 0, got {v}")
        self._rng = np.random.default_rng(self.seed)
        self._layout()

    def reset(self) -> None:
        """Restart the random stream (same seed -> same noise sequence)."""
        self._rng = np.random.default_rng(self.seed)

    def _layout(self) -> None:
        """Where each noisy quantity's axes sit in one sample's draw (the stds are read once,
        here: a SensorNoise is made for its stds and not changed after)."""
        stds: list[float] = []
        self._at = {}
        for name, axes in _NOISY:
            std = getattr(self, name)
            self._at[name] = len(stds) if std > 0 else -1
            if std > 0:
                stds += [float(std)] * axes
        self._std = np.array(stds)

    def apply(self, state: PlantState) -> PlantState:
        """Return a noisy copy of `state` (arrays never alias the input)."""
        s = state
        at = self._at
        d = self._std * self._rng.standard_normal(self._std.size) if self._std.size else self._std
        i = at["pos_m"]
        pos = s.pos_ned + d[i:i + 3] if i >= 0 else s.pos_ned.copy()
        i = at["vel_mps"]
        vel = s.vel_ned + d[i:i + 3] if i >= 0 else s.vel_ned.copy()
        i = at["att_rad"]
        quat = _rotate(s.quat, d[i:i + 3]) if i >= 0 else s.quat.copy()
        i = at["rate_radps"]
        omega = s.omega_frd + d[i:i + 3] if i >= 0 else s.omega_frd.copy()
        i = at["acc_mps2"]
        acc = s.acc_ned + d[i:i + 3] if i >= 0 else s.acc_ned.copy()
        swing_n, swing_e = s.swing_n, s.swing_e
        i = at["swing_rad"]
        if i >= 0:
            dn, de = d[i:i + 2].tolist()
            swing_n, swing_e = swing_n + dn, swing_e + de
        rate_n, rate_e = s.swing_rate_n, s.swing_rate_e
        i = at["swing_rate_radps"]
        if i >= 0:
            dn, de = d[i:i + 2].tolist()
            rate_n, rate_e = rate_n + dn, rate_e + de
        p2 = s.payload2_pos_ned
        return PlantState(s.t_ns, pos, vel, quat, omega, acc, swing_n, swing_e, rate_n, rate_e,
                          s.payload_pos_ned.copy(), s.motor_thrust_n.copy(),
                          None if p2 is None else p2.copy())


def _rotate(q: np.ndarray, rv: np.ndarray) -> np.ndarray:
    """q * dq(rv), normalised, w >= 0: `quat_mul(q, quat_from_rotvec(rv))` on plain floats (the
    same operations in the same order, so the same bits, at a fraction of numpy's per-call cost)."""
    angle = math.sqrt(rv.dot(rv))  # = np.linalg.norm(rv)
    if angle < 1e-12:
        bw, bx, by, bz = quat_from_rotvec(rv).tolist()
    else:
        sa = math.sin(0.5 * angle) / angle
        r0, r1, r2 = rv.tolist()
        bw, bx, by, bz = math.cos(0.5 * angle), r0 * sa, r1 * sa, r2 * sa
    aw, ax, ay, az = q.tolist()
    out = np.array((aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                    aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw))
    out /= math.sqrt(out.dot(out))  # = np.linalg.norm(out)
    return -out if out[0] < 0 else out
