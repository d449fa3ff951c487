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
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from rig.geometry import quat_from_rotvec, quat_mul
from rig.physics.plant import PlantState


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

    def __post_init__(self) -> None:
        for name in ("pos_m", "vel_mps", "att_rad", "rate_radps", "swing_rad", "swing_rate_radps", "acc_mps2"):
            v = getattr(self, name)
            if not (v >= 0 and np.isfinite(v)):
                raise ValueError(f"sensor noise: {name} must be a finite std >= 0, got {v}")
        self._rng = np.random.default_rng(self.seed)

    def reset(self) -> None:
        """Restart the random stream (same seed -> same noise sequence)."""
        self._rng = np.random.default_rng(self.seed)

    def apply(self, state: PlantState) -> PlantState:
        """Return a noisy copy of `state` (arrays never alias the input)."""
        out = _copy(state)
        rng = self._rng
        if self.pos_m > 0:
            out.pos_ned = out.pos_ned + self.pos_m * rng.standard_normal(3)
        if self.vel_mps > 0:
            out.vel_ned = out.vel_ned + self.vel_mps * rng.standard_normal(3)
        if self.att_rad > 0:
            dq = quat_from_rotvec(self.att_rad * rng.standard_normal(3))
            q = quat_mul(out.quat, dq)
            q /= np.linalg.norm(q)
            out.quat = -q if q[0] < 0 else q
        if self.rate_radps > 0:
            out.omega_frd = out.omega_frd + self.rate_radps * rng.standard_normal(3)
        if self.acc_mps2 > 0:
            out.acc_ned = out.acc_ned + self.acc_mps2 * rng.standard_normal(3)
        if self.swing_rad > 0:
            dn, de = self.swing_rad * rng.standard_normal(2)
            out.swing_n += float(dn)
            out.swing_e += float(de)
        if self.swing_rate_radps > 0:
            dn, de = self.swing_rate_radps * rng.standard_normal(2)
            out.swing_rate_n += float(dn)
            out.swing_rate_e += float(de)
        return out


def _copy(s: PlantState) -> PlantState:
    """A copy with fresh arrays: what copy.deepcopy gives, at a third of its cost (the fc
    calls this on every state sample, 250 times a second)."""
    return dataclasses.replace(
        s, pos_ned=s.pos_ned.copy(), vel_ned=s.vel_ned.copy(), quat=s.quat.copy(),
        omega_frd=s.omega_frd.copy(), acc_ned=s.acc_ned.copy(),
        payload_pos_ned=s.payload_pos_ned.copy(), motor_thrust_n=s.motor_thrust_n.copy(),
        payload2_pos_ned=None if s.payload2_pos_ned is None else s.payload2_pos_ned.copy())
