"""The verdict of one run: stable / marginal / unstable, with the reasons in plain words.

Usage::

    v = verdict(trace)                  # compute metrics from trace.solve_s/deadline_met
    v = verdict(trace, compute=cm)      # or pass ComputeMetrics already computed
    print(v.label, *v.reasons, sep="\\n")

Rules, checked in this order (constants below, each with its reason):

**unstable** if any of
  * the trace is empty, or any of t, vel_n, vel_ref, alt, tilt_deg, swing_n is non-finite;
  * crash: altitude below `CRASH_ALT_M` or tilt above `CRASH_TILT_DEG` at any time;
  * fly-away: the vehicle farther than `flyaway_m` (the profile's `expect.flyaway_m`,
    default `FLYAWAY_M`) from its reference position (start point + integrated velocity
    reference, altitude held) at any time;
  * stale data: a gap between successive samples longer than `STALE_GAP_S`, or the trace
    ending more than `STALE_GAP_S` before `trace.expected_end_s`;
  * lost control: at the end (last `SETTLE_HOLD_S`), velocity error above
    `LOST_VEL_ERROR_MPS` or swing above `LOST_SWING_DEG`;
  * a growing oscillation after the step: `growth_rate` of the velocity error
    (vel_n - vel_ref) or of the swing angle above `GROWTH_RATE_LIMIT`, counting only half
    cycles above the noise floor (`VEL_NOISE_MPS`, `SWING_NOISE_DEG` amplitude), and only
    when at least `MIN_GROWTH_HALF_CYCLES` of them are.

**marginal** if not unstable but any of
  * the velocity does not settle: it is not inside `max(VEL_BAND_FRAC * |step|,
    VEL_BAND_MIN_MPS)` of the reference for the last `SETTLE_HOLD_S` of the run;
  * the swing does not settle: |swing| is not below `SWING_SETTLE_DEG` for the last
    `SETTLE_HOLD_S` of the run;
  * the swing is lightly damped: damping ratio below `MIN_DAMPING_RATIO` (a sustained,
    barely decaying oscillation), judged only if the swing peak reached `SWING_SETTLE_DEG`
    and the swing has not settled below it for good;
  * deadline misses on more than `MAX_DEADLINE_MISS_FRAC` of the controller ticks.

**stable** otherwise.

A crash, a fly-away, lost control and non-finite state make the vehicle *lost*
(`Verdict.lost`): such a flight never meets `expect: any`, so it is never exit 0.

"After the step" means `t >= trace.step_time_s` (the whole trace if there is no step).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rig.analysis.metrics import (
    StepMetrics,
    SwingMetrics,
    find_extrema,
    growth_rate,
    step_metrics,
    swing_metrics,
)
from rig.analysis.runtime_metrics import ComputeMetrics, compute_metrics
from rig.analysis.trace import Trace
from rig.errors import RigError

CRASH_ALT_M = 0.2
"""m. Below this the vehicle (or its payload, hanging below) has hit the ground."""
CRASH_TILT_DEG = 60.0
"""deg. Beyond this a quadrotor cannot hold altitude (cos 60 = 0.5 of the thrust is
vertical): loss of control, not a manoeuvre of this study."""
GROWTH_RATE_LIMIT = 0.05
"""1/s. Envelope growth faster than this (amplitude x1.65 in 10 s) is divergence, not the
slow drift a fit of a few noisy, constant-amplitude cycles can show."""
MIN_GROWTH_HALF_CYCLES = 4
"""Half cycles above the noise floor needed to call an oscillation growing: two full cycles.
With two, the "rate" is the slope through two points, and a single disturbance's rise
gives one: a 0.3 s host stall of the companion kicked a 2.3 -> 3.6 deg half cycle pair,
fitted +0.19 1/s, in a run whose swing was below 1 deg 8 s after the step and stayed there."""
VEL_NOISE_MPS = 0.05
"""m/s amplitude. Velocity-error wiggles below this are noise/quantisation, not oscillation."""
SWING_NOISE_DEG = 2.0
"""deg amplitude. Swing below this is not counted when looking for a *growing* oscillation
(the residual swing of a well-damped run)."""
STALE_GAP_S = 1.0
"""s. A hole in the data longer than this (or the trace ending this much before its
expected end) means a node died or the recording lost data: the run cannot be trusted."""
VEL_BAND_FRAC = 0.02
"""Velocity settling band as a fraction of the step (the classic 2 %)..."""
VEL_BAND_MIN_MPS = 0.05
"""m/s. ...but never tighter than this, the practical accuracy of a velocity estimate."""
SWING_SETTLE_DEG = 1.0
"""deg. Swing below this counts as settled (and a damping ratio is only judged above it)."""
SETTLE_HOLD_S = 1.0
"""s. "Settled by the end" means inside the band for at least this long at the end, so an
oscillation that happens to cross zero on the last sample does not count as settled."""
MIN_DAMPING_RATIO = 0.05
"""Swing damping ratio below this is a lightly damped, sustained oscillation."""
DAMPING_NOISE_DEG = 0.2
"""deg amplitude. Peaks smaller than this are ignored when fitting the swing damping."""
SETTLED_PERCENTILE = 95.0
"""%. "Settled by the end" for the velocity: this share of the last SETTLE_HOLD_S is inside
the band (a few samples of ripple, e.g. from sensor noise through the loop, do not undo a
settled step; a sustained oscillation does)."""
LOST_VEL_ERROR_MPS = 1.0
"""m/s. A velocity error this large at the end of a 1 m/s step is not a slow settle."""
FLYAWAY_M = 50.0
"""m. Default fly-away bound (profile `expect.flyaway_m`). A controlled flight of these
profiles stays within a few m of its integrated reference (the velocity loop's tracking
lag: about 1 m after a 1 m/s step); a fly-away at 5 m/s passes 50 m in 10 s."""
LOST_SWING_DEG = 30.0
"""deg. A swing this large at the end is a payload out of control."""
MAX_DEADLINE_MISS_FRAC = 0.05
"""Fraction of ticks. More misses than this and the controller is not running at its Ts."""

Label = Literal["stable", "marginal", "unstable"]


@dataclass
class Verdict:
    """The verdict of one run and the metrics it was based on."""

    label: Label
    reasons: list[str]
    """Short sentences with numbers: why this label (for `stable`, a one-line summary)."""
    step: StepMetrics | None = None
    """Velocity step metrics with the practical band; None without a step."""
    swing: SwingMetrics | None = None
    compute: ComputeMetrics | None = None
    vel_growth_per_s: float = float("nan")
    """1/s, growth rate of the velocity-error oscillation after the step (NaN: none)."""
    swing_growth_per_s: float = float("nan")
    """1/s, growth rate of the swing oscillation after the step (NaN: none)."""
    unstable_reasons: list[str] = field(default_factory=list)
    marginal_reasons: list[str] = field(default_factory=list)
    crashed: bool = False
    """The vehicle hit the ground or tipped over (altitude / tilt limits): never as `expect: any`."""
    lost: bool = False
    """Crashed, flew away, lost control or non-finite state: never as `expect: any`."""


def verdict_matches(label: str, expected: str, crashed: bool = False) -> bool:
    """Whether a verdict label meets a profile's `expect.verdict` (any, a label, not_stable,
    not_unstable). `any` means any verdict of a flight that stayed in the air and under
    control: pass `crashed=Verdict.lost`, and a lost vehicle never meets it (never exit 0)."""
    if expected == "any":
        return not crashed
    return (label == expected or (expected == "not_stable" and label != "stable")
            or (expected == "not_unstable" and label != "unstable"))


def verdict(trace: Trace, *, compute: ComputeMetrics | None = None,
            flyaway_m: float = FLYAWAY_M) -> Verdict:
    """Judge one run by the rules in the module docstring."""
    if compute is None and (trace.solve_s.size or trace.deadline_met.size):
        compute = compute_metrics(trace.solve_s, trace.deadline_met, trace.period_s, trace.ts_s)
    if trace.t.size == 0:
        return Verdict("unstable", ["no data: the trace is empty"], compute=compute,
                       unstable_reasons=["no data: the trace is empty"], lost=True)

    unstable: list[str] = []
    finite = _check_finite(trace, unstable)
    crash = _check_crash(trace)
    unstable += crash
    away = _check_flyaway(trace, flyaway_m) if finite else []
    unstable += away
    unstable += _check_stale(trace)
    out = Verdict("unstable", [], compute=compute, crashed=bool(crash))
    lost: list[str] = []
    if finite:
        unstable += _check_growth(trace, out)
        lost = _check_lost_control(trace)
        unstable += lost
        marginal = _check_marginal(trace, out)
    else:
        marginal = []
    if unstable:
        out.label, out.reasons = "unstable", unstable
    elif marginal:
        out.label, out.reasons = "marginal", marginal
    else:
        out.label, out.reasons = "stable", [_summary(out)]
    out.unstable_reasons, out.marginal_reasons = unstable, marginal
    out.lost = bool(crash or away or lost or not finite)
    return out


# --------------------------------------------------------------------------- unstable


def _check_finite(tr: Trace, reasons: list[str]) -> bool:
    ok = True
    for name in ("t", "vel_n", "vel_ref", "alt", "tilt_deg", "swing_n"):
        bad = ~np.isfinite(getattr(tr, name))
        if bad.any():
            i = int(np.argmax(bad))
            at = f"t={tr.t[i]:.2f} s" if np.isfinite(tr.t[i]) else f"sample {i}"
            reasons.append(f"non-finite {name} ({int(bad.sum())} samples, first at {at})")
            ok = False
    return ok


def _check_flyaway(tr: Trace, bound_m: float) -> list[str]:
    """Farther than `bound_m` from the reference position at any time (needs positions)."""
    if tr.pos_n.size == 0 or tr.pos_e.size == 0:
        return []
    # the reference position: where the vehicle started, moved by the integrated reference
    ref_n = tr.pos_n[0] + np.concatenate(([0.0], np.cumsum(0.5 * (tr.vel_ref[1:] + tr.vel_ref[:-1])
                                                           * np.diff(tr.t))))
    dist = np.sqrt((tr.pos_n - ref_n) ** 2 + (tr.pos_e - tr.pos_e[0]) ** 2 + (tr.alt - tr.alt[0]) ** 2)
    far = dist > bound_m
    if not far.any():
        return []
    i = int(np.argmax(far))
    why = (f"fly-away: {np.max(dist):.0f} m from the reference position, first beyond "
           f"{bound_m:g} m at t={tr.t[i]:.2f} s (expect.flyaway_m)")
    return [why]


def _check_crash(tr: Trace) -> list[str]:
    reasons = []
    with np.errstate(invalid="ignore"):
        low = tr.alt < CRASH_ALT_M
        steep = tr.tilt_deg > CRASH_TILT_DEG
    if low.any():
        i = int(np.argmax(low))
        reasons.append(
            f"altitude fell to {np.nanmin(tr.alt):.2f} m, first below {CRASH_ALT_M} m "
            f"at t={tr.t[i]:.2f} s (crash)"
        )
    if steep.any():
        i = int(np.nanargmax(tr.tilt_deg))
        reasons.append(
            f"tilt reached {tr.tilt_deg[i]:.0f} deg at t={tr.t[i]:.2f} s "
            f"(limit {CRASH_TILT_DEG:.0f})"
        )
    return reasons


def _check_stale(tr: Trace) -> list[str]:
    reasons = []
    t = tr.t[np.isfinite(tr.t)]
    if t.size >= 2:
        dt = np.diff(t)
        big = np.nonzero(dt > STALE_GAP_S)[0]
        if big.size:
            i = int(big[np.argmax(dt[big])])
            reasons.append(
                f"data gap of {dt[i]:.1f} s at t={t[i]:.2f} s "
                f"({big.size} gap(s) over {STALE_GAP_S:g} s)"
            )
    if tr.expected_end_s is not None and t.size:
        missing = tr.expected_end_s - t[-1]
        if missing > STALE_GAP_S:
            reasons.append(
                f"data gap at the end: the trace stops at t={t[-1]:.2f} s, "
                f"{missing:.1f} s before the expected end {tr.expected_end_s:.2f} s "
                f"(limit {STALE_GAP_S:g} s)"
            )
    return reasons


def _after_step(tr: Trace) -> tuple[float, np.ndarray]:
    t_step = tr.step_time_s if tr.step_time_s is not None else float(tr.t[0])
    return t_step, tr.t >= t_step


def _check_growth(tr: Trace, out: Verdict) -> list[str]:
    _, after = _after_step(tr)
    reasons = []
    if after.sum() < 3:
        return reasons
    t = tr.t[after]
    err = (tr.vel_n - tr.vel_ref)[after]
    swing = np.degrees(tr.swing_n[after])
    out.vel_growth_per_s = growth_rate(t, err, noise=VEL_NOISE_MPS, min_half_cycles=MIN_GROWTH_HALF_CYCLES)
    out.swing_growth_per_s = growth_rate(t, swing, noise=SWING_NOISE_DEG, min_half_cycles=MIN_GROWTH_HALF_CYCLES)
    if out.vel_growth_per_s > GROWTH_RATE_LIMIT:
        amp = _max_amplitude(t, err, VEL_NOISE_MPS)
        reasons.append(
            f"velocity-error oscillation growing at {out.vel_growth_per_s:+.2f} 1/s "
            f"(limit {GROWTH_RATE_LIMIT:+.2f}), amplitude up to {amp:.2f} m/s"
        )
    if out.swing_growth_per_s > GROWTH_RATE_LIMIT:
        amp = _max_amplitude(t, swing, SWING_NOISE_DEG)
        reasons.append(
            f"payload swing growing at {out.swing_growth_per_s:+.2f} 1/s "
            f"(limit {GROWTH_RATE_LIMIT:+.2f}), amplitude up to {amp:.1f} deg"
        )
    return reasons


def _max_amplitude(t: np.ndarray, y: np.ndarray, noise: float) -> float:
    _, amp = find_extrema(t, y, 2.0 * noise).half_amplitudes()
    return float(amp.max()) if amp.size else 0.0


# --------------------------------------------------------------------------- marginal


def _check_lost_control(tr: Trace) -> list[str]:
    """Far off at the end: the controller has lost the vehicle even if nothing crashed and
    the oscillation is too irregular for a growth fit."""
    tail = tr.t >= tr.t[-1] - SETTLE_HOLD_S
    reasons = []
    err = float(np.max(np.abs(tr.vel_n[tail] - tr.vel_ref[tail]))) if tail.any() else 0.0
    sw = float(np.degrees(np.max(np.abs(tr.swing_n[tail])))) if tail.any() else 0.0
    if err > LOST_VEL_ERROR_MPS:
        reasons.append(f"lost control: velocity error {err:.2f} m/s in the last {SETTLE_HOLD_S:g} s "
                       f"(limit {LOST_VEL_ERROR_MPS:g})")
    if sw > LOST_SWING_DEG:
        reasons.append(f"lost control: payload swing {sw:.1f} deg in the last {SETTLE_HOLD_S:g} s "
                       f"(limit {LOST_SWING_DEG:g})")
    return reasons


def _check_marginal(tr: Trace, out: Verdict) -> list[str]:
    reasons: list[str] = []
    t_step, after = _after_step(tr)
    if not after.any():
        return [f"no samples after the step at t={t_step:.2f} s"]
    t_end = float(tr.t[-1])
    reasons += _check_velocity_settled(tr, t_step, t_end, out)

    out.swing = swing_metrics(
        tr.t, tr.swing_n, t_step, settle_deg=SWING_SETTLE_DEG, noise_deg=DAMPING_NOISE_DEG
    )
    sw = out.swing
    settled = _settled_by_end(sw.settling_time_s, t_step, t_end)
    if not settled:
        tail = np.degrees(np.abs(tr.swing_n[tr.t >= t_end - SETTLE_HOLD_S]))
        reasons.append(
            f"payload swing not below {SWING_SETTLE_DEG:g} deg by the end "
            f"(up to {tail.max():.1f} deg in the last {SETTLE_HOLD_S:g} s)"
        )
    if (
        not settled  # once below SWING_SETTLE_DEG for good, residual wiggles are not a swing
        and sw.damping_ratio is not None
        and sw.damping_ratio < MIN_DAMPING_RATIO
        and sw.peak_deg >= SWING_SETTLE_DEG
    ):
        reasons.append(
            f"payload swing lightly damped: damping ratio {sw.damping_ratio:.3f} "
            f"(limit {MIN_DAMPING_RATIO:g}) at {sw.frequency_hz:.2f} Hz"
        )

    cm = out.compute
    if cm is not None and cm.deadline_miss_frac is not None:
        if cm.deadline_miss_frac > MAX_DEADLINE_MISS_FRAC:
            reasons.append(
                f"deadline missed on {100 * cm.deadline_miss_frac:.1f} % of ticks "
                f"({cm.deadline_misses}/{cm.n_ticks}, limit {100 * MAX_DEADLINE_MISS_FRAC:g} %)"
            )
    return reasons


def _check_velocity_settled(tr: Trace, t_step: float, t_end: float, out: Verdict) -> list[str]:
    y0, y1 = _step_levels(tr, t_step)
    if tr.step_time_s is not None and y0 != y1:
        band = max(VEL_BAND_FRAC * abs(y1 - y0), VEL_BAND_MIN_MPS)
        try:
            out.step = step_metrics(tr.t, tr.vel_n, t_step, y0, y1, band=band)
        except RigError as exc:
            return [f"velocity step not measurable: {exc}"]
        if _settled_by_end(out.step.settling_time_s, t_step, t_end):
            return []
        err = np.abs(tr.vel_n - y1)
    else:
        band = VEL_BAND_MIN_MPS
        err = np.abs(tr.vel_n - tr.vel_ref)
    tail = err[tr.t >= t_end - SETTLE_HOLD_S]
    if tail.size and np.percentile(tail, SETTLED_PERCENTILE) <= band:
        return []  # inside the band but for a few samples of ripple
    return [
        f"velocity not settled within {band:.2f} m/s of the reference by the end "
        f"(error up to {tail.max():.2f} m/s in the last {SETTLE_HOLD_S:g} s)"
    ]


def _step_levels(tr: Trace, t_step: float) -> tuple[float, float]:
    before = tr.t < t_step
    y0 = tr.step_from
    if y0 is None:
        y0 = float(tr.vel_ref[before][-1]) if before.any() else float(tr.vel_ref[0])
    y1 = tr.step_to if tr.step_to is not None else float(tr.vel_ref[-1])
    return float(y0), float(y1)


def _settled_by_end(settling_s: float | None, t_step: float, t_end: float) -> bool:
    return settling_s is not None and t_step + settling_s <= t_end - SETTLE_HOLD_S


def _summary(v: Verdict) -> str:
    parts = ["no crash, no growing oscillation, no data gaps"]
    if v.step is not None and v.step.settling_time_s is not None:
        parts.append(f"velocity settled in {v.step.settling_time_s:.2f} s")
    if v.swing is not None:
        if v.swing.settling_time_s is not None:
            parts.append(
                f"swing below {SWING_SETTLE_DEG:g} deg after {v.swing.settling_time_s:.2f} s"
            )
        if v.swing.damping_ratio is not None:
            parts.append(f"swing damping ratio {v.swing.damping_ratio:.2f}")
    return "; ".join(parts)
