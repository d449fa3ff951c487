"""White-box cable-length estimation from the payload swing angle (thesis estimator).

    est = estimate_length(theta, fs_hz=100.0, vehicle_mass_kg=0.66, payload_mass_kg=0.2)
    est.length_m, est.freq_hz, est.naive_length_m, est.band_hz

Physics. A pendulum of length l under a quadrotor of mass M with payload m swings at
omega^2 = (g/l)(M+m)/M when the vehicle floats freely (force or acceleration commands, the
training flights) and at omega^2 = g/l under a fixed pivot. So l = ((M+m)/M) g / (2 pi f)^2;
the "naive" fixed-pivot reading g/(2 pi f)^2 is short by the factor M/(M+m).

Estimator. theta minus its mean, times a Hann window (window="hann", default; "none" for a
plain rectangular window: the Hann window lowers leakage from the start/stop transients at
the cost of a wider peak), zero-padded to the next power of two with at least fs/resolution
points, so the bin spacing is <= resolution_hz (0.01 Hz). The peak is searched only in the
band that l in [l_min, l_max] allows under the free-floating formula, then refined by a
parabola through the log-magnitude of the peak bin and its neighbours (refine=True; the
thesis takes the bin itself, which is refine=False).

Hook offset. Real vehicles hang the cable from a hook a distance h below the CoM. The cable's
tension then has a moment about the CoM, the frame tilts (by phi) against its attitude loop,
the tilted thrust pushes the frame and the hook moves with the tilt, and the swing slows: on
this rig's vehicle a 2 cm hook makes the free-floating formula read a 0.5 m cable 16 % long,
a 5 cm hook 61 % (docs/thesis.md, "System identification on the rig"). Linearised in one vertical plane (x the
frame's horizontal position, phi its tilt, positive where the thrust pushes +x, theta the
cable from the vertical; the hook is at x - h phi, the mass at x - h phi + l theta; thrust
(M + m) g, its horizontal part (M + m) g phi; tau the attitude loop's torque), Lagrange gives

    (M + m) x'' - m h phi'' + m l theta''        = (M + m) g phi
    -m h x'' + (J + m h^2) phi'' - m h l theta'' + m g h phi = tau
    x'' - h phi'' + l theta''                    = -g theta

with J the frame's inertia about the swing's axis. With h = 0 (or tau infinitely stiff)
phi = 0 and omega^2 = (g/l)(M+m)/M. With h > 0 the frame is the upper body of a double
pendulum whose "hinge" is the attitude loop: PX4's cascade, attitude P (rate setpoint
-P_att phi) and rate PID (normalised torque u = P (w_sp - w) + I int(w_sp - w) - D w'),
torque J alpha_ref u (alpha_ref rad/s^2 per unit of normalised torque, the rig's
torque_scale). `hooked_swing_mode` returns the least-damped oscillatory eigenvalue of that
7-state linear system and `length_from_frequency_hooked` inverts it for l (bisection: the
mode's frequency falls monotonically with l). The loop's filters, motor lag and sample rates
are left out (all far faster than the swing).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "AttitudeLoop", "ConvergencePoint", "G", "LengthEstimate", "convergence",
    "double_pendulum_modes", "estimate_length", "free_floating_omega", "hooked_swing_mode",
    "length_from_frequency", "length_from_frequency_hooked",
]  # fmt: skip

G = 9.81  # m/s^2, the value the thesis uses


def free_floating_omega(
    length_m: float, vehicle_mass_kg: float, payload_mass_kg: float, g: float = G
) -> float:
    """Swing frequency (rad/s) of a payload under a freely floating vehicle."""
    return math.sqrt(g / length_m * (vehicle_mass_kg + payload_mass_kg) / vehicle_mass_kg)


def length_from_frequency(
    freq_hz: float, vehicle_mass_kg: float, payload_mass_kg: float, g: float = G
) -> float:
    """Inverse of free_floating_omega: l = ((M+m)/M) g / (2 pi f)^2 (m)."""
    ratio = (vehicle_mass_kg + payload_mass_kg) / vehicle_mass_kg
    return ratio * g / (2.0 * math.pi * freq_hz) ** 2


def double_pendulum_modes(
    m1: float, l1: float, m2: float, l2: float, g: float = G
) -> tuple[float, float]:
    """(w_low, w_high) in rad/s of a fixed-pivot double pendulum, from
    m1 l1 l2 w^4 - (m1+m2) g (l1+l2) w^2 + (m1+m2) g^2 = 0 (m1, l1 the upper link)."""
    a = m1 * l1 * l2
    b = -(m1 + m2) * g * (l1 + l2)
    c = (m1 + m2) * g**2
    disc = math.sqrt(b * b - 4.0 * a * c)
    big = (-b + disc) / (2.0 * a)  # no cancellation: -b > 0
    small = c / (a * big)  # Vieta, avoids cancellation in (-b - disc)
    return math.sqrt(small), math.sqrt(big)


@dataclass(frozen=True)
class AttitudeLoop:
    """The fc's attitude cascade about the swing's axis, as PX4 parameters (defaults: the rig's
    fc, rig/control/px4.py FcParams, pitch axis; alpha_ref its ALPHA_REF_RP)."""

    inertia_kgm2: float = 1.326e-3  # J, kg m^2 (honeybee, pitch)
    attitude_p: float = 4.0  # MC_PITCH_P, 1/s
    rate_p: float = 0.15  # MC_PITCHRATE_P
    rate_i: float = 0.2  # MC_PITCHRATE_I
    rate_d: float = 0.003  # MC_PITCHRATE_D
    alpha_ref: float = 200.0  # rad/s^2 per unit of normalised torque


def hooked_swing_mode(
    length_m: float, vehicle_mass_kg: float, payload_mass_kg: float, hook_below_m: float,
    loop: AttitudeLoop = AttitudeLoop(), g: float = G,
) -> complex:
    """The swing mode's eigenvalue (1/s; imag = omega_d) with the hook h below the CoM and the
    attitude loop `loop` (the linear model in the module docstring)."""
    M, m, h, ln = vehicle_mass_kg, payload_mass_kg, hook_below_m, length_m
    J = loop.inertia_kgm2
    k = J * loop.alpha_ref  # N m per unit of normalised torque
    mass = np.array([[M + m, -m * h, m * ln],
                     [-m * h, J + m * h * h + k * loop.rate_d, -m * h * ln],
                     [m * ln, -m * h * ln, m * ln * ln]])
    stiff = np.array([[0.0, -(M + m) * g, 0.0],
                      [0.0, m * g * h + k * loop.rate_p * loop.attitude_p, 0.0],
                      [0.0, 0.0, m * g * ln]])
    inv = np.linalg.inv(mass)
    # state [x, phi, theta, x', phi', theta', z], z = int(w_sp - w) = the rate integrator
    a = np.zeros((7, 7))
    a[0:3, 3:6] = np.eye(3)
    a[3:6, 0:3] = -inv @ stiff
    a[3:6, 4] = -inv[:, 1] * k * loop.rate_p
    a[3:6, 6] = inv[:, 1] * k * loop.rate_i
    a[6, 1], a[6, 4] = -loop.attitude_p, -1.0
    ev = np.linalg.eigvals(a)
    osc = [e for e in ev if e.imag > 1e-9]
    if not osc:
        raise ValueError(f"no oscillatory mode for l = {length_m} m, hook {hook_below_m} m")
    return complex(max(osc, key=lambda e: e.real))


def length_from_frequency_hooked(
    freq_hz: float, vehicle_mass_kg: float, payload_mass_kg: float, hook_below_m: float,
    loop: AttitudeLoop = AttitudeLoop(), l_min: float = 0.05, l_max: float = 10.0, g: float = G,
) -> float:
    """The cable length whose hooked swing mode (`hooked_swing_mode`) swings at freq_hz (m)."""
    w = 2.0 * math.pi * freq_hz

    def f(ln: float) -> float:
        return hooked_swing_mode(ln, vehicle_mass_kg, payload_mass_kg, hook_below_m, loop, g).imag - w

    lo, hi = l_min, l_max
    if f(lo) < 0 or f(hi) > 0:
        raise ValueError(f"{freq_hz:.4f} Hz is outside the hooked swing's range for l in "
                         f"[{l_min}, {l_max}] m")
    for _ in range(60):  # the mode's frequency falls with l
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class LengthEstimate:
    """length_m from the free-floating formula; naive_length_m = g/omega^2 (fixed pivot);
    freq_hz the spectral peak; band_hz the searched (low, high) band; resolution_hz the bin
    spacing used."""

    length_m: float
    freq_hz: float
    naive_length_m: float
    band_hz: tuple[float, float]
    resolution_hz: float


def estimate_length(
    theta: ArrayLike,
    fs_hz: float,
    vehicle_mass_kg: float,
    payload_mass_kg: float,
    l_min: float = 0.2,
    l_max: float = 3.0,
    resolution_hz: float = 0.01,
    *,
    window: Literal["hann", "none"] = "hann",
    refine: bool = True,
    g: float = G,
) -> LengthEstimate:
    """Cable length from the swing angle theta (N,) sampled at fs_hz; see the module docstring."""
    th = np.asarray(theta, dtype=np.float64).reshape(-1)
    if th.size < 8 or not np.all(np.isfinite(th)):
        raise ValueError(f"theta: expected >= 8 finite samples, got {th.size}")
    if not (fs_hz > 0 and resolution_hz > 0 and 0 < l_min < l_max):
        raise ValueError("fs_hz and resolution_hz must be > 0 and 0 < l_min < l_max")
    f_hi = free_floating_omega(l_min, vehicle_mass_kg, payload_mass_kg, g) / (2 * math.pi)
    f_lo = free_floating_omega(l_max, vehicle_mass_kg, payload_mass_kg, g) / (2 * math.pi)
    if f_hi >= fs_hz / 2:
        raise ValueError(f"fs_hz = {fs_hz} is too low for the band up to {f_hi:.3f} Hz")
    x = th - th.mean()
    if window == "hann":
        x = x * np.hanning(x.size)
    elif window != "none":
        raise ValueError(f"window: expected 'hann' or 'none', got {window!r}")
    nfft = 1 << max(int(math.ceil(math.log2(max(x.size, fs_hz / resolution_hz)))), 3)
    spec = np.abs(np.fft.rfft(x, nfft))
    df = fs_hz / nfft
    freqs = np.arange(spec.size) * df
    band = np.flatnonzero((freqs >= f_lo) & (freqs <= f_hi))
    if band.size == 0:
        raise ValueError(f"no FFT bin in the band {f_lo:.3f} .. {f_hi:.3f} Hz")
    k = int(band[np.argmax(spec[band])])
    f_peak = freqs[k]
    if refine and 0 < k < spec.size - 1 and np.all(spec[k - 1 : k + 2] > 0):
        la, lb, lc = np.log(spec[k - 1 : k + 2])
        denom = la - 2 * lb + lc
        if denom < 0:
            f_peak = freqs[k] + 0.5 * (la - lc) / denom * df
    if f_peak <= 0:
        raise ValueError("theta: no swing peak found")
    omega = 2 * math.pi * f_peak
    return LengthEstimate(
        length_m=float(length_from_frequency(f_peak, vehicle_mass_kg, payload_mass_kg, g)),
        freq_hz=float(f_peak),
        naive_length_m=float(g / omega**2),
        band_hz=(float(f_lo), float(f_hi)),
        resolution_hz=float(df),
    )


@dataclass(frozen=True)
class ConvergencePoint:
    """The estimate from the first window_s seconds of the record."""

    window_s: float
    length_m: float
    freq_hz: float


def convergence(
    theta: ArrayLike,
    fs_hz: float,
    vehicle_mass_kg: float,
    payload_mass_kg: float,
    windows_s: Sequence[float],
    **kwargs: object,
) -> list[ConvergencePoint]:
    """Length estimates over growing windows from the start (how long a flight is needed)."""
    th = np.asarray(theta, dtype=np.float64).reshape(-1)
    duration = th.size / fs_hz
    out: list[ConvergencePoint] = []
    for w in windows_s:
        n = int(round(w * fs_hz))
        if w <= 0 or n > th.size:
            raise ValueError(f"windows_s: {w} s is outside (0, {duration:g}] s of data")
        est = estimate_length(
            th[:n], fs_hz, vehicle_mass_kg, payload_mass_kg, **kwargs  # type: ignore[arg-type]  # kwargs are estimate_length's own keywords
        )
        out.append(ConvergencePoint(window_s=float(w), length_m=est.length_m, freq_hz=est.freq_hz))
    return out
