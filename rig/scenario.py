"""Velocity scenarios the companion flies, as a real offboard script would.

    ref = make_reference(profile.scenario, seed=profile.seed, duration_s=profile.duration_s)
    ref(7.5)     # North velocity reference at sim time 7.5 s, m/s

- `step`: hover (0 m/s) until `step_time_s`, then `step_velocity_mps` North.
- `accel_pulse`: no velocity reference; `make_accel_pulse` gives the North acceleration the
  pass-through sends (a pulse, then zero: the frame is force-driven and the payload swings
  freely at the free-floating frequency, which `rig estimate-length` assumes).
- `random_steps`: seeded piecewise-constant velocities, both signs, amplitudes uniform in
  [-amplitude, amplitude] with |v| >= amplitude/4, holds uniform in [hold_min, hold_max]
  (training flights: they excite the swing mode again at every step).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rig.profile import ScenarioCfg


@dataclass(frozen=True)
class PiecewiseReference:
    times_s: tuple[float, ...]  # switch times, ascending, first is 0
    values_mps: tuple[float, ...]

    def __call__(self, t_s: float) -> float:
        i = int(np.searchsorted(self.times_s, t_s, side="right")) - 1
        return self.values_mps[max(0, i)]


def make_reference(cfg: ScenarioCfg, *, seed: int, duration_s: float) -> Callable[[float], float]:
    if cfg.kind == "accel_pulse":  # no velocity reference: the companion flies accelerations
        return lambda t_s: 0.0
    if cfg.kind == "step":
        return PiecewiseReference((0.0, cfg.step_time_s), (0.0, cfg.step_velocity_mps))
    rng = np.random.default_rng(seed)
    times, values = [0.0], [0.0]
    t = cfg.step_time_s
    sign = 1.0
    while t < duration_s:
        amp = rng.uniform(cfg.amplitude_mps / 4, cfg.amplitude_mps)
        sign = -sign if rng.uniform() < 0.7 else sign
        times.append(t)
        values.append(float(sign * amp) if rng.uniform() > 0.15 else 0.0)
        t += float(rng.uniform(cfg.hold_min_s, cfg.hold_max_s))
    return PiecewiseReference(tuple(times), tuple(values))


def make_dither(cfg: ScenarioCfg, *, seed: int, duration_s: float) -> Callable[[float], float]:
    """A seeded random binary sequence of +-dither_mps2, switching every dither_hold_s (with
    probability 1/2): the acceleration feed-forward that makes closed-loop training data
    identifiable (without it the fc's PID makes u a function of past y)."""
    if cfg.dither_mps2 <= 0:
        return lambda t_s: 0.0
    rng = np.random.default_rng(seed + 1000)
    n = int(duration_s / cfg.dither_hold_s) + 2
    signs = np.where(rng.uniform(size=n) < 0.5, -1.0, 1.0)
    times = tuple(float(x) for x in np.arange(n) * cfg.dither_hold_s)
    return PiecewiseReference(times, tuple(float(v) for v in signs * cfg.dither_mps2))


def make_accel_pulse(cfg: ScenarioCfg) -> Callable[[float], float]:
    """accel_pulse: `pulse_mps2` North from step_time_s for pulse_s, zero otherwise."""
    t0, t1 = cfg.step_time_s, cfg.step_time_s + cfg.pulse_s
    return lambda t_s: cfg.pulse_mps2 if t0 <= t_s < t1 else 0.0
