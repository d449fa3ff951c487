"""Wind: a mean NED wind plus first-order Gauss-Markov (Ornstein-Uhlenbeck) gusts.

Usage::

    wind = Wind(mean_ned_mps=(2.0, 0.0, 0.0), gust_std_mps=0.5, gust_tau_s=2.0, seed=1)
    w = wind.velocity(0.001)   # advance by dt, return the NED wind velocity (m/s), a fresh array

Each gust axis is an independent OU process g' = -g / tau + noise with stationary standard
deviation `gust_std_mps`, discretized exactly: g_{k+1} = a g_k + std sqrt(1 - a^2) n_k with
a = exp(-dt / tau), so its statistics do not depend on dt. The gust starts from a draw of the
stationary distribution (statistics are stationary from t = 0). `reset()` restarts the random
stream, so a plant reset reproduces the same wind.

The plant turns the wind into a linear drag force on the frame,
F_body = -drag_coeff * (v_body - wind_body) (see rig/physics/plant.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Wind:
    mean_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s, NED
    gust_std_mps: float | tuple[float, float, float] = 0.0  # m/s, stationary std per NED axis
    gust_tau_s: float = 2.0  # s, gust correlation time
    seed: int = 0

    _rng: np.random.Generator = field(init=False, repr=False)
    _mean: np.ndarray = field(init=False, repr=False)
    _std: np.ndarray = field(init=False, repr=False)
    _gust: np.ndarray = field(init=False, repr=False)
    _last_dt: float = field(init=False, repr=False, default=-1.0)
    _a: float = field(init=False, repr=False, default=0.0)
    _b: np.ndarray = field(init=False, repr=False)
    _gusty: bool = field(init=False, repr=False, default=False)

    def __post_init__(self) -> None:
        self._mean = np.asarray(self.mean_ned_mps, dtype=float).reshape(3).copy()
        self._std = np.broadcast_to(np.asarray(self.gust_std_mps, dtype=float), (3,)).copy()
        if not (np.all(np.isfinite(self._mean)) and np.all(self._std >= 0)):
            raise ValueError("wind: mean must be finite and gust_std_mps >= 0")
        if not self.gust_tau_s > 0:
            raise ValueError(f"wind: gust_tau_s must be > 0, got {self.gust_tau_s}")
        self._gusty = bool(np.any(self._std > 0))  # fixed from here on; asked every physics step
        self.reset()

    @property
    def has_gusts(self) -> bool:
        """Whether the wind varies: without gusts `velocity()` is always the mean wind."""
        return self._gusty

    def reset(self) -> None:
        """Restart the random stream and redraw the initial gust."""
        self._rng = np.random.default_rng(self.seed)
        self._gust = self._std * self._rng.standard_normal(3) if self.has_gusts else np.zeros(3)
        self._last_dt = -1.0

    def current(self) -> np.ndarray:
        """Wind velocity now (NED, m/s) without advancing time; a fresh array."""
        return self._mean + self._gust

    def velocity(self, dt: float) -> np.ndarray:
        """Advance the gusts by `dt` seconds and return the NED wind velocity (fresh array)."""
        if self.has_gusts:
            if dt != self._last_dt:  # cache the discretization; dt is constant in the plant
                self._a = math.exp(-dt / self.gust_tau_s)
                self._b = self._std * math.sqrt(1.0 - self._a * self._a)
                self._last_dt = dt
            self._gust *= self._a
            self._gust += self._b * self._rng.standard_normal(3)
        return self._mean + self._gust
