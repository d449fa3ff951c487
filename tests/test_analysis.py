"""rig.analysis on synthetic traces whose metrics are known in closed form."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rig.analysis.metrics import growth_rate, step_metrics, swing_metrics
from rig.analysis.plots import plot_overlay, plot_run
from rig.analysis.runtime_metrics import compute_metrics, resource_metrics, topic_metrics
from rig.analysis.trace import Trace
from rig.analysis.verdict import verdict
from rig.errors import RigError

DT = 1e-3  # s; fine enough that linear interpolation of crossings is far inside 1 %
WN = math.sqrt(9.81 / 0.5)  # rad/s, a 0.5 m pendulum, as in the thesis rig


def first_order(tau: float, t_step: float, y0: float, y1: float, t_end: float):
    t = np.arange(0.0, t_end, DT)
    tau_t = np.clip(t - t_step, 0.0, None)
    return t, y0 + (y1 - y0) * (1.0 - np.exp(-tau_t / tau))


def damped(t: np.ndarray, amp: float, zeta: float, wn: float, t0: float = 0.0) -> np.ndarray:
    """amp e^{-zeta wn t} cos(wd t) from t0 (zero before)."""
    tt = np.clip(t - t0, 0.0, None)
    wd = wn * math.sqrt(1.0 - zeta**2)
    return np.where(t >= t0, amp * np.exp(-zeta * wn * tt) * np.cos(wd * tt), 0.0)


# --------------------------------------------------------------------------- step


@pytest.mark.parametrize("y0, y1", [(0.0, 1.0), (2.0, -1.0)])  # both step signs
def test_first_order_step_rise_and_settling(y0: float, y1: float) -> None:
    tau, t_step = 0.5, 1.0
    t, y = first_order(tau, t_step, y0, y1, 10.0)
    m = step_metrics(t, y, t_step, y0, y1)
    # ln(9) tau and ln(50) tau, closed form; 1 % allows for sampling/interpolation
    assert m.reached_90
    assert_allclose(m.rise_time_s, math.log(9) * tau, rtol=0.01)
    assert_allclose(m.settling_time_s, math.log(50) * tau, rtol=0.01)
    assert m.overshoot_pct == 0.0
    assert m.steady_error < 1e-6  # exp(-8/0.5 * 0.8) ~ 3e-6 of the step, times |step|
    assert m.rms_error_after_settling is not None
    assert m.rms_error_after_settling < 0.02 * abs(y1 - y0)


def test_second_order_overshoot() -> None:
    zeta, wn, t_step = 0.3, 4.0, 0.5
    t = np.arange(0.0, 15.0, DT)
    tt = np.clip(t - t_step, 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    y = 1.0 - np.exp(-zeta * wn * tt) * np.sin(wd * tt + phi) / math.sqrt(1 - zeta**2)
    m = step_metrics(t, y, t_step, 0.0, 1.0)
    expected = 100.0 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert_allclose(m.overshoot_pct, expected, rtol=0.01)  # peak sampled at 1 ms: ~1e-5 rel
    # 2 % settling of a 2nd-order system ~ 4/(zeta wn) (envelope estimate, loose)
    assert m.settling_time_s is not None
    assert 0.5 * 4 / (zeta * wn) < m.settling_time_s < 1.5 * 4 / (zeta * wn)


def test_step_never_reaching_90_percent() -> None:
    t = np.arange(0.0, 5.0, DT)
    y = 0.5 * (1 - np.exp(-t))  # settles at half the step
    m = step_metrics(t, y, 0.0, 0.0, 1.0)
    assert m.rise_time_s is None and not m.reached_90
    assert m.settling_time_s is None and not m.settled
    assert m.rms_error_after_settling is None
    assert_allclose(m.steady_error, 0.5, atol=0.02)  # 0.5 e^{-4..5} < 0.01


def test_step_rejects_equal_levels() -> None:
    t = np.arange(0.0, 1.0, DT)
    with pytest.raises(RigError, match="y0 == y1"):
        step_metrics(t, t, 0.0, 1.0, 1.0)


def test_unknown_keyword_is_an_error() -> None:
    t = np.arange(0.0, 1.0, DT)
    with pytest.raises(TypeError):
        step_metrics(t, t, 0.0, 0.0, 1.0, bandwidth=0.1)  # type: ignore[call-arg]  # a wrong keyword on purpose


# --------------------------------------------------------------------------- swing


@pytest.mark.parametrize("noise_deg", [0.0, 0.02])
def test_damped_swing_zeta_and_frequency(noise_deg: float) -> None:
    zeta = 0.05
    t = np.arange(0.0, 30.0, 0.01)  # 100 Hz, a typical state rate
    theta = damped(t, math.radians(8.0), zeta, WN, t0=1.0)
    theta = theta + math.radians(noise_deg) * np.random.default_rng(1).standard_normal(t.size)
    m = swing_metrics(t, theta, 1.0, noise_deg=0.1)
    fd = WN * math.sqrt(1 - zeta**2) / (2 * math.pi)
    assert m.damping_ratio is not None and m.frequency_hz is not None
    # parabolic peak refinement at 100 Hz: errors << the stated 10 % and 1 %
    assert_allclose(m.damping_ratio, zeta, rtol=0.10)
    assert_allclose(m.frequency_hz, fd, rtol=0.01)
    assert_allclose(m.log_decrement, 2 * math.pi * zeta / math.sqrt(1 - zeta**2), rtol=0.10)
    assert_allclose(m.peak_deg, 8.0, atol=0.1)  # first sample after t0 is the peak
    # |theta| < 1 deg for good once 8 e^{-zeta wn t} < 1: t ~ ln 8 / (zeta wn), within a cycle
    assert m.settling_time_s is not None
    assert abs(m.settling_time_s - math.log(8) / (zeta * WN)) < 1 / fd


def test_swing_residual_before_the_step() -> None:
    """residual_deg: the largest |theta| in the 2 s before the step, nothing after it counted."""
    t = np.arange(0.0, 10.0, 0.01)
    theta = np.radians(np.where(t < 2.0, 3.0, 0.0) + np.where((t >= 2.0) & (t < 4.0), 0.7, 0.0)
                       + np.where(t >= 4.0, 9.0, 0.0) * np.sin(3.0 * t))
    m = swing_metrics(t, theta, 4.0)
    assert_allclose(m.residual_deg, 0.7)  # the 3 deg is more than 2 s before the step
    assert swing_metrics(t, theta, 4.0, residual_window_s=3.0).residual_deg == pytest.approx(3.0)
    assert swing_metrics(t, theta, None).residual_deg is None  # no samples before t[0]


def test_swing_without_oscillation_has_no_damping() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    m = swing_metrics(t, np.radians(0.05) * np.ones_like(t), 0.0)
    assert m.damping_ratio is None and m.frequency_hz is None and m.log_decrement is None
    assert m.settling_time_s == 0.0


def test_growth_rate_sign() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    w = 2 * math.pi * 0.7
    assert_allclose(growth_rate(t, np.exp(0.2 * t) * np.sin(w * t)), 0.2, rtol=0.01)
    assert_allclose(growth_rate(t, np.exp(-0.3 * t) * np.sin(w * t)), -0.3, rtol=0.01)
    assert abs(growth_rate(t, np.sin(w * t))) < 1e-3
    assert math.isnan(growth_rate(t, t))  # no oscillation, no rate


# --------------------------------------------------------------------------- compute, topics


def test_compute_metrics_percentiles() -> None:
    solve = np.arange(1, 101) * 1e-3  # 1..100 ms
    met = np.ones(100, dtype=bool)
    met[:7] = False
    period = np.full(100, 0.030)
    period[::10] = 0.035  # 10 late ticks, 5 ms each
    cm = compute_metrics(solve, met, period, 0.030)
    # numpy linear percentiles of 1..100: p50 = 50.5, p99 = 99.01
    assert_allclose(cm.solve_p50_ms, 50.5, rtol=1e-9)
    assert_allclose(cm.solve_p99_ms, 99.01, rtol=1e-9)
    assert_allclose(cm.solve_max_ms, 100.0, rtol=1e-9)
    assert cm.deadline_misses == 7 and cm.deadline_miss_frac == pytest.approx(0.07)
    assert_allclose(cm.period_p50_ms, 30.0, rtol=1e-9)
    assert_allclose(cm.period_p99_ms, 35.0, rtol=1e-9)
    assert_allclose(cm.jitter_p99_ms, 5.0, rtol=1e-6)


def test_compute_metrics_empty() -> None:
    cm = compute_metrics(np.zeros(0), np.zeros(0, bool), np.zeros(0), None)
    assert cm.solve_p50_ms is None and cm.deadline_miss_frac is None and cm.deadline_misses == 0


def test_resource_metrics() -> None:
    rm = resource_metrics(
        {"companion": np.array([80.0, 90.0, 100.0])},
        {"companion": np.array([1.0, 2.5])},
        {"companion": np.array([100e6, 150e6]), "sim": np.array([50e6])},
    )
    assert rm["companion"].cpu_mean == pytest.approx(90.0)
    assert rm["companion"].cpu_max == 100.0
    assert rm["companion"].ram_max_percent == 2.5
    assert rm["companion"].rss_max_mb == pytest.approx(150.0)
    assert rm["sim"].cpu_mean is None and rm["sim"].rss_max_mb == pytest.approx(50.0)


def test_topic_gaps_resets_duplicates() -> None:
    seq = np.delete(np.arange(100), [10, 50, 51])  # 3 missing
    lat = np.linspace(0.001, 0.002, seq.size)
    tm = topic_metrics({"fc/odometry": seq}, {"fc/odometry": lat}, {"fc/odometry": 10.0})
    m = tm["fc/odometry"]
    assert m.count == 97 and m.gaps == 3 and m.resets == 0 and m.duplicates == 0
    assert m.loss_frac == pytest.approx(0.03)
    assert m.rate_hz == pytest.approx(9.7)
    assert_allclose(m.latency_p50_ms, 1.5, rtol=1e-9)

    restarted = np.array([0, 1, 2, 2, 3, 0, 1, 2])  # one duplicate, one reset (not a gap)
    m2 = topic_metrics({"x": restarted}, {}, {})["x"]
    assert m2.gaps == 0 and m2.duplicates == 1 and m2.resets == 1 and m2.rate_hz is None


# --------------------------------------------------------------------------- verdict


def make_trace(
    *,
    t_end: float = 20.0,
    swing_deg: np.ndarray | None = None,
    vel: np.ndarray | None = None,
    alt: np.ndarray | None = None,
    expected_end_s: float = 20.0,
    deadline_met: np.ndarray | None = None,
) -> Trace:
    """A 0 -> 1 m/s step at t = 2 s, tau 0.5 s, swing damped at zeta 0.15, 2 m altitude."""
    t, v = first_order(0.5, 2.0, 0.0, 1.0, t_end)
    t = t[::10]  # 100 Hz
    v = v[::10] if vel is None else vel
    ref = np.where(t >= 2.0, 1.0, 0.0)
    if swing_deg is None:  # zeta 0.15, starting from 0 at the step like a real swing
        tt = np.clip(t - 2.0, 0.0, None)
        wd = WN * math.sqrt(1 - 0.15**2)
        swing_deg = 5.0 * np.exp(-0.15 * WN * tt) * np.sin(wd * tt)
    sw = np.radians(swing_deg)
    return Trace(
        t=t,
        vel_n=v,
        vel_ref=ref,
        alt=np.full(t.size, 2.0) if alt is None else alt,
        tilt_deg=np.full(t.size, 3.0),
        swing_n=sw,
        t_acc=t[::3],
        acc_sp_n=np.gradient(v, t)[::3],
        step_time_s=2.0,
        step_from=0.0,
        step_to=1.0,
        expected_end_s=expected_end_s,
        solve_s=np.full(600, 0.008),
        deadline_met=np.ones(600, bool) if deadline_met is None else deadline_met,
        period_s=np.full(600, 0.03),
        ts_s=0.03,
        cpu_percent={"companion": np.full(20, 80.0)},
    )


def test_verdict_damped_is_stable() -> None:
    v = verdict(make_trace())
    assert v.label == "stable", v.reasons
    assert v.swing is not None and v.swing.damping_ratio == pytest.approx(0.15, rel=0.1)


def test_verdict_sustained_oscillation_is_marginal() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    sw = np.where(t >= 2.0, 3.0 * np.sin(WN * (t - 2.0)), 0.0)  # constant 3 deg, zeta 0
    v = verdict(make_trace(swing_deg=sw))
    assert v.label == "marginal", v.reasons
    text = " ".join(v.reasons)
    assert "lightly damped" in text and "not below 1 deg" in text


def test_verdict_velocity_never_settles_is_marginal() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    vel = np.where(t >= 2.0, 0.8 * (1 - np.exp(-(t - 2.0) / 0.5)), 0.0)  # 20 % short
    v = verdict(make_trace(vel=vel))
    assert v.label == "marginal", v.reasons
    assert any("velocity not settled" in r for r in v.reasons)


def test_verdict_deadline_misses_is_marginal() -> None:
    met = np.ones(600, bool)
    met[::10] = False  # 10 % of ticks
    v = verdict(make_trace(deadline_met=met))
    assert v.label == "marginal" and any("deadline missed on 10.0 %" in r for r in v.reasons)


def test_verdict_growing_oscillation_is_unstable() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    sw = np.where(t >= 2.0, 0.5 * np.exp(0.2 * (t - 2.0)) * np.sin(WN * (t - 2.0)), 0.0)
    v = verdict(make_trace(swing_deg=sw))
    assert v.label == "unstable", v.reasons
    assert any("swing growing" in r for r in v.reasons)
    assert v.swing_growth_per_s == pytest.approx(0.2, rel=0.05)


def test_verdict_one_kicked_transient_is_not_a_growing_oscillation() -> None:
    """A disturbance mid-run (measured: a 0.3 s companion stall) kicks one larger swing that
    then decays for good. Its two half cycles above the noise floor fit a "growth" well over
    the limit, but two points are no envelope: the verdict needs MIN_GROWTH_HALF_CYCLES."""
    from rig.analysis.verdict import GROWTH_RATE_LIMIT, MIN_GROWTH_HALF_CYCLES, SWING_NOISE_DEG

    t = np.arange(0.0, 20.0, 0.01)
    tt = np.clip(t - 2.0, 0.0, None)
    wd = WN * math.sqrt(1 - 0.15**2)
    sw = 5.0 * np.exp(-0.3 * WN * tt) * np.sin(wd * tt)  # the step's swing, well damped
    tk = np.clip(t - 6.0, 0.0, None)  # the kick at t = 6 s: one larger half cycle, then decay
    sw = sw + np.where(t >= 6.0, 7.0 * np.exp(-0.3 * WN * tk) * np.sin(wd * tk), 0.0)
    after = t >= 2.0
    pair = growth_rate(t[after], sw[after], noise=SWING_NOISE_DEG)
    assert pair > GROWTH_RATE_LIMIT  # the trap: a line through two half cycles
    assert math.isnan(growth_rate(t[after], sw[after], noise=SWING_NOISE_DEG,
                                  min_half_cycles=MIN_GROWTH_HALF_CYCLES))
    v = verdict(make_trace(swing_deg=sw))
    assert v.label == "stable", v.reasons


def test_verdict_crash_is_unstable() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    alt = np.clip(2.0 - np.clip(t - 8.0, 0.0, None), 0.0, None)  # falls from t = 8 s
    v = verdict(make_trace(alt=alt))
    assert v.label == "unstable"
    assert any("altitude fell to 0.00 m" in r and "t=9.8" in r for r in v.reasons), v.reasons


def test_verdict_tilt_and_nan_are_unstable() -> None:
    tr = make_trace()
    tr.tilt_deg[900] = 72.0
    tr.vel_n[1200] = np.nan
    v = verdict(tr)
    assert v.label == "unstable"
    assert any("tilt reached 72 deg at t=9.00 s (limit 60)" in r for r in v.reasons)
    assert any("non-finite vel_n" in r for r in v.reasons)


def test_verdict_stale_data_is_unstable() -> None:
    v = verdict(make_trace(t_end=10.0, expected_end_s=20.0))
    assert v.label == "unstable"
    assert any("gap" in r and "10.0 s before the expected end" in r for r in v.reasons), v.reasons


def test_verdict_gap_inside_trace_is_unstable() -> None:
    tr = make_trace()
    keep = (tr.t < 6.0) | (tr.t > 8.0)
    tr2 = Trace(t=tr.t[keep], vel_n=tr.vel_n[keep], vel_ref=tr.vel_ref[keep], alt=tr.alt[keep],
                tilt_deg=tr.tilt_deg[keep], swing_n=tr.swing_n[keep], step_time_s=2.0,
                step_from=0.0, step_to=1.0, expected_end_s=20.0)
    v = verdict(tr2)
    assert v.label == "unstable" and any("data gap of 2.0 s at t=5.99 s" in r for r in v.reasons)


def test_verdict_empty_trace() -> None:
    e = np.zeros(0)
    v = verdict(Trace(t=e, vel_n=e, vel_ref=e, alt=e, tilt_deg=e, swing_n=e))
    assert v.label == "unstable" and "empty" in v.reasons[0]


def test_trace_rejects_mismatched_lengths() -> None:
    with pytest.raises(RigError, match="Trace.alt: expected 3 samples"):
        Trace(t=np.zeros(3), vel_n=np.zeros(3), vel_ref=np.zeros(3), alt=np.zeros(2),
              tilt_deg=np.zeros(3), swing_n=np.zeros(3))


# --------------------------------------------------------------------------- plots


def test_plots_write_png_files(tmp_path: Path) -> None:
    tr = make_trace()
    paths = plot_run(tr, tmp_path / "run")
    assert len(paths) == 5
    t = np.arange(0.0, 20.0, 0.01)
    sw = np.where(t >= 2.0, 3.0 * np.sin(WN * (t - 2.0)), 0.0)
    paths += plot_overlay({"MPC": tr, "PID": make_trace(swing_deg=sw)}, tmp_path / "cmp")
    assert len(paths) == 7
    for p in paths:
        assert p.suffix == ".png" and p.stat().st_size > 1000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plots_with_no_compute_data(tmp_path: Path) -> None:
    t = np.arange(0.0, 5.0, 0.01)
    z = np.zeros_like(t)
    paths = plot_run(Trace(t=t, vel_n=z, vel_ref=z, alt=z + 2, tilt_deg=z, swing_n=z), tmp_path)
    assert all(p.stat().st_size > 1000 for p in paths)
