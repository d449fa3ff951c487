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
The arithmetic is one compiled call (`noisy_state`, rig/physics/kernels.py) over the flat
state vector; `apply_flat` takes and returns that vector without the per-array packing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rig.physics.kernels import STATE_LEN, noisy_state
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
    _at_idx: np.ndarray = field(init=False, repr=False)  # the same, in _NOISY's order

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
        self._at_idx = np.array([self._at[name] for name, _ in _NOISY], dtype=np.int64)  # the kernel's `at`

    def apply(self, state: PlantState) -> PlantState:
        """Return a noisy copy of `state` (arrays never alias the input)."""
        p2 = state.payload2_pos_ned
        return self.apply_flat(state.t_ns, state.flat(), None if p2 is None else p2.copy())

    def apply_flat(self, t_ns: int, x: np.ndarray, payload2: np.ndarray | None = None) -> PlantState:
        """The noisy copy of a flat state `x` (rig/physics/kernels.py's layout; not modified):
        the draws here, the arithmetic in one compiled call."""
        z = self._rng.standard_normal(self._std.size) if self._std.size else self._std
        out = np.empty(STATE_LEN)
        noisy_state(x, self._std, z, self._at_idx, out)
        return PlantState.from_flat(t_ns, out, payload2)
