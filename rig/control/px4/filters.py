"""Low-pass filters of the fc's loops.

- ``lp_alpha``: the blend factor of a first-order low-pass (the velocity-derivative filter,
  MPC_VELD_LP).
- ``LowPassFilter2p``: PX4's 2nd-order Butterworth low-pass (lib/mathlib LowPassFilter2p:
  bilinear transform with the cutoff pre-warped, direct form II), per axis of a 3-vector.
  The gyro filter (IMU_GYRO_CUTOFF) and the D-term filter (IMU_DGYRO_CUTOFF) of
  sensors/vehicle_angular_velocity are two of these. Its coefficients equal
  ``scipy.signal.butter(2, cutoff, fs=sample_rate)``'s (checked in tests/test_fc_cascade.py).
"""

from __future__ import annotations

import math


def lp_alpha(dt: float, cutoff_hz: float) -> float:
    """First-order low-pass blend factor for a step dt; 1.0 (no filtering) if cutoff <= 0."""
    if cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


class LowPassFilter2p:
    """2nd-order Butterworth low-pass on 3 axes at a fixed sample rate (PX4 LowPassFilter2p).

    ``cutoff_hz <= 0`` disables it (output = input). As in PX4 the cutoff is kept below
    0.49 x the sample rate, and the first sample (or ``reset``) starts the filter in steady
    state at that value, so a constant input passes unchanged from the first call.
    """

    def __init__(self, sample_hz: float, cutoff_hz: float) -> None:
        self.enabled = cutoff_hz > 0.0 and sample_hz > 0.0
        self.b = (1.0, 0.0, 0.0)
        self.a = (0.0, 0.0)
        if self.enabled:
            fc = min(cutoff_hz, 0.49 * sample_hz)
            ohm = math.tan(math.pi * fc / sample_hz)
            k = 2.0 * math.cos(math.pi / 4.0) * ohm  # sqrt(2) ohm
            c = 1.0 + k + ohm * ohm
            b0 = ohm * ohm / c
            self.b = (b0, 2.0 * b0, b0)
            self.a = (2.0 * (ohm * ohm - 1.0) / c, (1.0 - k + ohm * ohm) / c)
        self._d1: tuple[float, float, float] | None = None  # delay elements per axis
        self._d2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def reset(self, x: tuple[float, float, float]) -> None:
        """Steady state at x (PX4 reset: delay elements x / (b0 + b1 + b2))."""
        s = self.b[0] + self.b[1] + self.b[2]
        self._d1 = (x[0] / s, x[1] / s, x[2] / s)
        self._d2 = self._d1

    def apply(self, x: tuple[float, float, float]) -> tuple[float, float, float]:
        """One sample in, one out (per axis). Direct form II, written out per axis (the
        rate loop runs two of these on every fc tick; a loop over the axes costs more than
        the arithmetic)."""
        if not self.enabled:
            return x
        if self._d1 is None:
            self.reset(x)
        d1 = self._d1
        (d1x, d1y, d1z), (d2x, d2y, d2z) = d1, self._d2  # type: ignore[misc]  # reset() above set both delays
        b0, b1, b2 = self.b
        a1, a2 = self.a
        d0x = x[0] - d1x * a1 - d2x * a2
        d0y = x[1] - d1y * a1 - d2y * a2
        d0z = x[2] - d1z * a1 - d2z * a2
        self._d2, self._d1 = d1, (d0x, d0y, d0z)  # type: ignore[assignment]  # a 3-tuple of floats, as declared
        return (d0x * b0 + d1x * b1 + d2x * b2,
                d0y * b0 + d1y * b1 + d2y * b2,
                d0z * b0 + d1z * b1 + d2z * b2)


class AngularVelocityFilter:
    """PX4 sensors/vehicle_angular_velocity for the rate loop: the body rates low-passed at
    IMU_GYRO_CUTOFF, and the angular acceleration (the rates' difference x the nominal sample
    rate, as PX4 differentiates) low-passed at IMU_DGYRO_CUTOFF. Both 2nd-order Butterworth.

    ``apply(w, dt)`` -> (rates, angular acceleration). A gap longer than 5 nominal samples (a
    stalled fc) restarts both filters at the new sample, as PX4 resets its filters when the
    sample interval changes.
    """

    def __init__(self, sample_hz: float, gyro_cutoff_hz: float, dgyro_cutoff_hz: float) -> None:
        self.sample_hz = float(sample_hz)
        self.rate_lp = LowPassFilter2p(sample_hz, gyro_cutoff_hz)
        self.acc_lp = LowPassFilter2p(sample_hz, dgyro_cutoff_hz)
        self._prev: tuple[float, float, float] | None = None

    def apply(self, w: tuple[float, float, float], dt: float) -> tuple[tuple[float, float, float],
                                                                    tuple[float, float, float]]:
        prev = self._prev
        if prev is None or dt > 5.0 / self.sample_hz:
            self.rate_lp.reset(w)
            self.acc_lp.reset((0.0, 0.0, 0.0))
            prev = w
        f = self.sample_hz
        raw = ((w[0] - prev[0]) * f, (w[1] - prev[1]) * f, (w[2] - prev[2]) * f)
        self._prev = w
        return self.rate_lp.apply(w), self.acc_lp.apply(raw)


__all__ = ["AngularVelocityFilter", "LowPassFilter2p", "lp_alpha"]
