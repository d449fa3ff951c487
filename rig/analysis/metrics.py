"""Pure metrics of a run's control quality, on numpy arrays: the step response and the
payload's swing. Every function returns a dataclass.

Usage::

    sm = step_metrics(tr.t, tr.vel_n, tr.step_time_s, tr.step_from, tr.step_to)
    sw = swing_metrics(tr.t, tr.swing_n, tr.step_time_s)
    g = growth_rate(t, vel_err, noise=0.05)           # 1/s, > 0 means growing

What a run cost (controller timing, %CPU, RAM) and how its messages arrived (rates, loss,
latency) are measured in rig/analysis/runtime_metrics.py.

Oscillation analysis (swing damping, frequency, growth) is built on *alternating extrema*
found with a hysteresis ("zigzag") detector: a maximum is confirmed once the signal has
fallen more than a threshold below it, a minimum once it has risen more than the threshold
above it, so noise smaller than the threshold makes no extra peaks. Extrema on the window's
first or last sample are dropped (they are where the window was cut, not where the signal
turned), and each extremum is refined with a parabola through its three samples. The
*half-cycle amplitude* between two successive extrema is half their difference: it does not
depend on the (possibly shifted) centre of the oscillation, and for a damped oscillation
`A e^{-sigma t} cos(w_d t)` it decays exactly as `e^{-sigma t}`.

Quantities that cannot be computed (empty input, no crossing) are `None`, never NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig.errors import RigError

STEP_BAND_FRAC = 0.02
"""Settling band of a step as a fraction of the step size |y1 - y0| (the classic 2 %)."""
STEADY_TAIL_FRAC = 0.2
"""Steady-state error is averaged over this last fraction of the post-step window."""


# --------------------------------------------------------------------------- step response


@dataclass
class StepMetrics:
    """Response of `y` to a reference step y0 -> y1 at `t_step` (times from `t_step`, s)."""

    rise_time_s: float | None
    """s, time from 10 % to 90 % of the step (first crossings); None if 90 % never reached."""
    reached_90: bool
    """Whether y ever reached 90 % of the step."""
    overshoot_pct: float
    """%, largest excursion beyond y1 in the direction of the step, as % of |y1 - y0| (>= 0)."""
    settling_time_s: float | None
    """s after t_step of the last entry into the band |y - y1| <= band; None if y ends outside."""
    settled: bool
    """Whether y is inside the band at the end of the window."""
    band: float
    """The settling band used, in units of y (default 2 % of |y1 - y0|)."""
    steady_error: float
    """Mean |y - y1| over the last 20 % of the post-step window (units of y)."""
    rms_error_after_settling: float | None
    """RMS of y - y1 from the settling instant to the end; None if never settled."""


def step_metrics(
    t: np.ndarray,
    y: np.ndarray,
    t_step: float,
    y0: float,
    y1: float,
    *,
    band: float | None = None,
) -> StepMetrics:
    """Step-response metrics of `y(t)` for a reference step `y0 -> y1` at `t_step`.

    Works for steps of either sign: `y` is normalised to `s = (y - y0) / (y1 - y0)`, so the
    step always goes 0 -> 1. Crossing times are linearly interpolated between samples.
    `band` (units of y) overrides the 2 % band, e.g. a practical `max(2 %, 0.05 m/s)`.
    Only samples with `t >= t_step` are used.
    """
    t, y = _pair(t, y, "step_metrics")
    if y1 == y0:
        raise RigError(f"step_metrics: y0 == y1 == {y0}: a step needs two different levels")
    sel = t >= t_step
    if sel.sum() < 2:
        raise RigError(f"step_metrics: fewer than 2 samples after t_step = {t_step} s")
    tw, yw = t[sel], y[sel]
    size = abs(y1 - y0)
    s = (yw - y0) / (y1 - y0)
    band = STEP_BAND_FRAC * size if band is None else float(band)
    if band <= 0:
        raise RigError(f"step_metrics: band must be > 0, got {band}")

    t10 = _first_crossing(tw, s, 0.1)
    t90 = _first_crossing(tw, s, 0.9)
    reached_90 = t90 is not None
    rise = (t90 - t10) if (t10 is not None and t90 is not None) else None
    overshoot = max(0.0, float(np.max(s)) - 1.0) * 100.0

    err = np.abs(yw - y1)
    outside = np.nonzero(err > band)[0]
    if outside.size == 0:
        t_settle: float | None = float(tw[0])
    elif outside[-1] == err.size - 1:
        t_settle = None
    else:
        j = outside[-1]
        e0, e1 = err[j] - band, err[j + 1] - band  # e0 > 0 >= e1
        t_settle = float(tw[j] + (tw[j + 1] - tw[j]) * e0 / (e0 - e1))
    settling = None if t_settle is None else t_settle - t_step

    tail = tw >= tw[-1] - STEADY_TAIL_FRAC * (tw[-1] - t_step)
    steady = float(np.mean(err[tail]))
    rms = None
    if t_settle is not None:
        after = tw >= t_settle
        rms = float(np.sqrt(np.mean((yw[after] - y1) ** 2))) if after.any() else 0.0
    return StepMetrics(
        rise_time_s=rise,
        reached_90=reached_90,
        overshoot_pct=overshoot,
        settling_time_s=settling,
        settled=settling is not None,
        band=band,
        steady_error=steady,
        rms_error_after_settling=rms,
    )


def _first_crossing(t: np.ndarray, s: np.ndarray, level: float) -> float | None:
    idx = np.nonzero(s >= level)[0]
    if idx.size == 0:
        return None
    i = idx[0]
    if i == 0:
        return float(t[0])
    frac = (level - s[i - 1]) / (s[i] - s[i - 1])
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


# --------------------------------------------------------------------------- oscillations


@dataclass
class Extrema:
    """Alternating, refined extrema of a signal (see the module docstring)."""

    t: np.ndarray
    """(E,) s, times of the extrema."""
    value: np.ndarray
    """(E,) values at the extrema, alternating max/min."""

    def half_amplitudes(self) -> tuple[np.ndarray, np.ndarray]:
        """Half-cycle amplitudes `|v[k+1] - v[k]| / 2` and their times (midpoints), (E-1,)."""
        amp = np.abs(np.diff(self.value)) / 2.0
        tm = (self.t[1:] + self.t[:-1]) / 2.0
        return tm, amp


def find_extrema(t: np.ndarray, y: np.ndarray, threshold: float = 0.0) -> Extrema:
    """Alternating extrema of `y(t)` whose swings exceed `threshold` (peak-to-peak units)."""
    t, y = _pair(t, y, "find_extrema")
    n = y.size
    if n < 3:
        return Extrema(np.zeros(0), np.zeros(0))
    idx: list[int] = []
    i_max = i_min = 0
    direction = 0  # +1: last confirmed was a minimum (now tracking a maximum), -1: opposite
    for i in range(1, n):
        v = y[i]
        if v > y[i_max]:
            i_max = i
        if v < y[i_min]:
            i_min = i
        if direction >= 0 and y[i_max] - v > threshold and i_max != i:
            idx.append(i_max)
            direction, i_min = -1, i
        elif direction <= 0 and v - y[i_min] > threshold and i_min != i:
            idx.append(i_min)
            direction, i_max = 1, i
    idx = [i for i in idx if 0 < i < n - 1]
    te = np.empty(len(idx))
    ve = np.empty(len(idx))
    for k, i in enumerate(idx):
        te[k], ve[k] = _parabolic(t, y, i)
    return Extrema(te, ve)


def _parabolic(t: np.ndarray, y: np.ndarray, i: int) -> tuple[float, float]:
    """Vertex of the parabola through samples i-1, i, i+1 (sample itself if degenerate)."""
    ym, y0, yp = y[i - 1], y[i], y[i + 1]
    den = ym - 2.0 * y0 + yp
    if den == 0.0:
        return float(t[i]), float(y0)
    p = 0.5 * (ym - yp) / den  # in samples, within [-0.5, 0.5] for a true extremum
    p = min(max(p, -1.0), 1.0)
    dt = (t[i + 1] - t[i - 1]) / 2.0
    return float(t[i] + p * dt), float(y0 - 0.25 * (ym - yp) * p)


def growth_rate(t: np.ndarray, y: np.ndarray, *, noise: float = 0.0, min_half_cycles: int = 2) -> float:
    """Exponential envelope growth rate of an oscillation, 1/s (> 0 growing, < 0 decaying).

    Least-squares slope of `ln(half-cycle amplitude)` against time over all half cycles
    whose peak-to-peak swing exceeds `2 * noise` (`noise` is an amplitude in units of y).
    For `A e^{sigma t} cos(w t)` it returns `sigma`. NaN when fewer than `min_half_cycles`
    half cycles are above the noise (nothing oscillates, or too little to tell a rate from
    one transient's rise and fall).
    """
    ext = find_extrema(t, y, 2.0 * noise)
    tm, amp = ext.half_amplitudes()
    keep = amp > 0
    tm, amp = tm[keep], amp[keep]
    if amp.size < max(2, min_half_cycles):
        return float("nan")
    return float(np.polyfit(tm, np.log(amp), 1)[0])


@dataclass
class SwingMetrics:
    """Payload swing after the step (angles in degrees, times in s after `t_step`)."""

    peak_deg: float
    """deg, largest |theta| after t_step."""
    rms_deg: float
    """deg, RMS of theta over [t_step, t_step + window_s]."""
    settling_time_s: float | None
    """s after t_step after which |theta| stays below settle_deg; None if it ends above."""
    log_decrement: float | None
    """delta = ln(a_k / a_{k+1}) for peaks one period apart (least-squares mean); None if
    fewer than 2 half cycles above the noise from the largest one on."""
    damping_ratio: float | None
    """zeta = delta / sqrt(4 pi^2 + delta^2); None with log_decrement."""
    frequency_hz: float | None
    """Hz, damped swing frequency, 1 / (2 * mean spacing of successive extrema)."""
    n_peaks: int
    """Number of extrema above the noise after t_step."""
    residual_deg: float | None = None
    """deg, largest |theta| in the `residual_window_s` before t_step: the swing the step's
    kick adds to, in whatever phase it happens to be (None: no samples before t_step)."""


def swing_metrics(
    t: np.ndarray,
    theta: np.ndarray,
    t_step: float | None,
    window_s: float = 10.0,
    settle_deg: float = 1.0,
    *,
    noise_deg: float = 0.1,
    residual_window_s: float = 2.0,
) -> SwingMetrics:
    """Swing metrics of the payload angle `theta` (rad) after `t_step` (None: from t[0]).

    Damping is measured on the free decay: the fit of ln(half-cycle amplitude) against time
    starts at the largest half cycle (before it the step is still driving the swing). The
    log decrement per period is `delta = -slope / f_d`, which is exactly
    `2 pi zeta / sqrt(1 - zeta^2)` for a damped linear oscillator. `noise_deg` is the
    amplitude below which wiggles are not counted as peaks. `residual_deg` is the swing
    already there before the step (largest |theta| over `residual_window_s`).
    """
    t, theta = _pair(t, theta, "swing_metrics")
    if t.size == 0:
        raise RigError("swing_metrics: empty trace")
    t_step = float(t[0]) if t_step is None else float(t_step)
    sel = t >= t_step
    if not sel.any():
        raise RigError(f"swing_metrics: no samples after t_step = {t_step} s")
    tw, deg = t[sel], np.degrees(theta[sel])
    before = (t < t_step) & (t >= t_step - residual_window_s)
    residual = float(np.degrees(np.max(np.abs(theta[before])))) if before.any() else None
    absd = np.abs(deg)
    peak = float(np.max(absd))
    win = tw <= t_step + window_s
    rms = float(np.sqrt(np.mean(deg[win] ** 2)))

    above = np.nonzero(absd >= settle_deg)[0]
    if above.size == 0:
        settling: float | None = 0.0
    elif above[-1] == absd.size - 1:
        settling = None
    else:
        j = above[-1]
        e0, e1 = absd[j] - settle_deg, absd[j + 1] - settle_deg
        settling = float(tw[j] + (tw[j + 1] - tw[j]) * e0 / (e0 - e1)) - t_step

    ext = find_extrema(tw, deg, 2.0 * noise_deg)
    freq = None
    if ext.t.size >= 2:
        half_period = (ext.t[-1] - ext.t[0]) / (ext.t.size - 1)
        freq = 1.0 / (2.0 * half_period) if half_period > 0 else None
    delta = zeta = None
    tm, amp = ext.half_amplitudes()
    if amp.size >= 2 and freq is not None:
        k0 = int(np.argmax(amp))
        if amp.size - k0 >= 2:
            slope = float(np.polyfit(tm[k0:], np.log(amp[k0:]), 1)[0])
            delta = -slope / freq
            zeta = delta / math.sqrt(4.0 * math.pi**2 + delta**2)
    return SwingMetrics(
        peak_deg=peak,
        rms_deg=rms,
        settling_time_s=settling,
        log_decrement=delta,
        damping_ratio=zeta,
        frequency_hz=freq,
        n_peaks=int(ext.t.size),
        residual_deg=residual,
    )


# --------------------------------------------------------------------------- helpers


def _pair(t: np.ndarray, y: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape:
        raise RigError(f"{where}: t and y must be 1-D of equal length, got {t.shape}, {y.shape}")
    return t, y
