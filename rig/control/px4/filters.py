"""Low-pass filters of the fc's loops (the kernels are rig/control/px4/kernels.py's).

- ``lp_alpha``: the blend factor of a first-order low-pass (the velocity-derivative filter,
  MPC_VELD_LP).
- ``LowPassFilter2p``: PX4's 2nd-order Butterworth low-pass (lib/mathlib LowPassFilter2p:
  bilinear transform with the cutoff pre-warped, direct form II), per axis of a 3-vector.
  The gyro filter (IMU_GYRO_CUTOFF) and the D-term filter (IMU_DGYRO_CUTOFF) of
  sensors/vehicle_angular_velocity are two of these. Its coefficients equal
  ``scipy.signal.butter(2, cutoff, fs=sample_rate)``'s (checked in tests/test_fc_px4_rules.py).
- ``AngularVelocityFilter``: the two, as the rate loop uses them.
"""

from __future__ import annotations

import numpy as np

import rig.control.px4.kernels as k

lp_alpha = k.lp_alpha  # (dt, cutoff_hz) -> blend factor; 1.0 (no filtering) if cutoff <= 0


class LowPassFilter2p:
    """2nd-order Butterworth low-pass on 3 axes at a fixed sample rate (PX4 LowPassFilter2p).

    ``cutoff_hz <= 0`` disables it (output = input). As in PX4 the cutoff is kept below
    0.49 x the sample rate, and the first sample (or ``reset``) starts the filter in steady
    state at that value, so a constant input passes unchanged from the first call.
    """

    def __init__(self, sample_hz: float, cutoff_hz: float) -> None:
        self._c = np.array(k._lp_coefs(sample_hz, cutoff_hz))
        self._d = np.zeros(7)  # d1 (3), d2 (3), started
        self.enabled = bool(self._c[0])
        self.b = (float(self._c[1]), float(self._c[2]), float(self._c[3]))
        self.a = (float(self._c[4]), float(self._c[5]))

    def reset(self, x: tuple[float, float, float]) -> None:
        """Steady state at x (PX4 reset: delay elements x / (b0 + b1 + b2))."""
        k.lp2p_reset(self._c, 0, self._d, 0, float(x[0]), float(x[1]), float(x[2]))

    def apply(self, x: tuple[float, float, float]) -> tuple[float, float, float]:
        """One sample in, one out (per axis)."""
        return k.lp2p_apply(self._c, 0, self._d, 0, float(x[0]), float(x[1]), float(x[2]))


class AngularVelocityFilter:
    """PX4 sensors/vehicle_angular_velocity for the rate loop: the body rates low-passed at
    IMU_GYRO_CUTOFF, and the angular acceleration (the rates' difference x the nominal sample
    rate, as PX4 differentiates) low-passed at IMU_DGYRO_CUTOFF. Both 2nd-order Butterworth.

    ``apply(w, dt)`` -> (rates, angular acceleration). A gap longer than 5 nominal samples (a
    stalled fc) restarts both filters at the new sample, as PX4 resets its filters when the
    sample interval changes. ``P``/``S``: the kernels' arrays to share (RatePid's); own ones
    if None.
    """

    def __init__(self, sample_hz: float, gyro_cutoff_hz: float, dgyro_cutoff_hz: float,
                 P: np.ndarray | None = None, S: np.ndarray | None = None) -> None:
        self.sample_hz = float(sample_hz)
        if P is None:
            P = np.zeros(k.N_P)
            P[k.SAMPLE_HZ] = sample_hz
            P[k.GYRO_C:k.GYRO_C + 6] = k._lp_coefs(sample_hz, gyro_cutoff_hz)
            P[k.DGYRO_C:k.DGYRO_C + 6] = k._lp_coefs(sample_hz, dgyro_cutoff_hz)
        self._P = P
        self._S = np.zeros(k.N_S) if S is None else S

    def reset(self) -> None:
        """Restart both filters at the next sample."""
        S = self._S
        S[k.GYRO_D:k.GYRO_D + 7] = 0.0
        S[k.DGYRO_D:k.DGYRO_D + 7] = 0.0
        S[k.W_PREV_OK] = 0.0

    def apply(self, w: tuple[float, float, float], dt: float) -> tuple[tuple[float, float, float],
                                                                    tuple[float, float, float]]:
        S = self._S
        k.angular_velocity_filter(self._P, S, float(w[0]), float(w[1]), float(w[2]), float(dt))
        return ((S[k.RATEF], S[k.RATEF + 1], S[k.RATEF + 2]), (S[k.ANGACC], S[k.ANGACC + 1], S[k.ANGACC + 2]))


__all__ = ["AngularVelocityFilter", "LowPassFilter2p", "lp_alpha"]
