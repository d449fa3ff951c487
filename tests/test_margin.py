"""`rig margin` (rig/analysis/margin.py) and its linear prediction (rig/analysis/linear_margin.py):
the search's bracketing and bisection to its tolerance on made-up verdicts and on cheap real
lockstep flights, and the linear loop's delay augmentation on a plant worked by hand."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rig.analysis.linear_margin import LinearLoop
from rig.analysis.margin import Flight, Point, Search, factor_overrides, result_row, scaled_profile, search_points
from rig.profile import load_profile

REPO = Path(__file__).resolve().parents[1]


def _fly_threshold(f_crit: float, instant_ok: bool = True):  # type: ignore[no-untyped-def]
    """A made-up flight: stable below f_crit; the modelled update is 0.4 ms x f."""
    def fly(prof, f: float, _key: str) -> dict:  # type: ignore[no-untyped-def]
        ok = (f < f_crit) if f > 0 else instant_ok
        return {"verdict": "stable" if ok else "unstable", "verdict_reasons": ["made up"],
                "compute": {"solve_p50_ms": 0.4 * f, "deadline_miss_frac": 0.0}, "fallbacks": 0}
    return fly


@pytest.mark.parametrize("f_crit", [0.3, 1.7, 37.0, 600.0])
def test_search_brackets_then_bisects_to_tolerance(f_crit: float) -> None:
    prof = load_profile(REPO / "profiles" / "step_mpc.yaml")
    p = Point(0.03, 50, prof, Search(tol=0.05))
    search_points([p], _fly_threshold(f_crit))
    s = p.search
    fs = [fl.f for fl in s.flights]
    assert fs[:2] == [0.0, 1.0]  # instant compute first, then the profile's companion
    assert s.lo is not None and s.hi is not None and s.lo < f_crit <= s.hi
    assert s.hi / s.lo <= 1.05  # the stated tolerance
    assert s.monotone
    # bracketing doubles (or halves) from 1 until the verdict changes, then bisects in log f
    n_bracket = 1 + abs(math.ceil(math.log2(f_crit)) if f_crit > 1 else math.floor(math.log2(f_crit)))
    assert len(fs) <= 2 + n_bracket + 5, fs
    row = result_row(p)
    assert row["critical_factor"] == pytest.approx(math.sqrt(s.lo * s.hi))
    assert row["critical_update_ms"] == pytest.approx(0.4 * row["critical_factor"])
    assert row["cause"] == "compute"
    # the same verdicts give the same factors: a rerun flies (and prints) the same numbers
    p2 = Point(0.03, 50, prof, Search(tol=0.05))
    search_points([p2], _fly_threshold(f_crit))
    assert [fl.f for fl in p2.search.flights] == fs


def test_search_stops_at_instant_compute_for_a_design_failure() -> None:
    prof = load_profile(REPO / "profiles" / "step_mpc.yaml")
    p = Point(0.02, 50, prof, Search())
    search_points([p], _fly_threshold(10.0, instant_ok=False))
    assert [fl.f for fl in p.search.flights] == [0.0]
    row = result_row(p)
    assert (row["critical_factor"], row["critical_update_ms"], row["cause"]) == (0.0, 0.0, "control design")


def test_dynamics_criterion_looks_past_deadline_misses() -> None:
    s = Search(criterion="dynamics")
    s.tell(Flight(0.0, "stable", "", 0.0, 0.0, 0))
    s.tell(Flight(1.0, "marginal", "deadline missed on 100 %", 5.0, 1.0, 0, deadline_only=True))
    assert s.lo == 1.0 and s.hi is None and s.next_factor() == 2.0
    assert Search().ok(s.flights[1]) is False  # by the verdict, it is not stable


def test_factor_scales_the_whole_compute_model() -> None:
    prof = load_profile(REPO / "profiles" / "companion_slow.yaml")
    c = prof.nodes.companion.compute
    p = scaled_profile(prof, 0.5)
    assert p.nodes.companion.compute.base_s == pytest.approx(0.5 * c.base_s)
    assert p.nodes.companion.compute.per_iter_s == pytest.approx(0.5 * c.per_iter_s)
    assert p.nodes.companion.emulation.slowdown == prof.nodes.companion.emulation.slowdown
    assert "nodes.companion.compute.fixed_s=0" in factor_overrides(prof, 0.0)


@pytest.mark.integration
def test_search_on_cheap_lockstep_flights(tmp_path: Path) -> None:
    """Real lockstep flights of a short step (6 s) with a fixed 5 ms update, bisected to
    50 %: the boundary brackets 15 ms, the deadline (solve_time_frac 0.5 x Ts 30 ms) where the
    verdict's deadline-miss rule acts: f = 3. Five flights: 0, 1, 2, 4, then 2.83."""
    from rig.analysis.margin import run_margin

    sets = ["duration_s=6", "scenario.step_time_s=1", "nodes.companion.mpc.horizon_s=3",
            "nodes.companion.mpc.control_horizon_s=1", "nodes.companion.compute.model=fixed",
            "nodes.companion.compute.fixed_s=0.005"]
    res = run_margin(REPO / "profiles" / "step_mpc.yaml", ts=[0.03], sets=sets, tol=0.5, out=tmp_path,
                     workers=1, linear=False, say=lambda _m: None)
    (row,) = res["rows"]
    assert [round(fl["f"], 3) for fl in row["flights"]] == [0.0, 1.0, 2.0, 4.0, 2.828]
    assert row["lo"] < 3.0 <= row["hi"] and row["hi"] / row["lo"] <= 1.5
    assert row["update_ms_at_1"] == pytest.approx(5.0)
    assert row["cause"] == "compute" and "deadline misses" in row["boundary"]
    assert (tmp_path / "margin.json").is_file() and (tmp_path / "margin.png").is_file()


def _double_integrator_loop(k: float, ts: float) -> LinearLoop:
    """x+ = x + ts u, y = x, u = -k y: a loop with no Kalman dynamics (K = I, M = 0)."""
    A, B = np.array([[1.0]]), np.array([[ts]])
    return LinearLoop(A=A, B=B, ny=1, F=np.array([[1.0]]), Gu=B, M=np.zeros((1, 1)), K=np.eye(1),
                      Kz=np.array([[-k]]), Ku=np.zeros((1, 1)), Cz=np.eye(1), w_u=0.0, w_du=0.0,
                      proc_std=np.array([1.0]), meas_std=np.array([1e-9]), ts_s=ts)


def test_linear_delay_augmentation_by_hand() -> None:
    """An integrator under u = -k x with a one-sample delay: x+ = x - k ts x_{k-1}, poles
    z^2 - z + k ts = 0, stable while k ts < 1. With no delay: pole 1 - k ts."""
    ts = 0.1
    lin = _double_integrator_loop(k=5.0, ts=ts)  # k ts = 0.5
    assert lin.radius(0.0) == pytest.approx(0.5)
    assert lin.radius(ts) == pytest.approx(math.sqrt(0.5))  # |z|^2 = k ts
    assert _double_integrator_loop(k=10.5, ts=ts).radius(ts) > 1.0
    # the delay margin of k ts = 0.5: between half a sample and one sample... found by bisection
    dm = lin.delay_margin_s(max_s=1.0, tol_s=1e-6)
    assert ts < dm < 3 * ts
    assert lin.radius(dm - 1e-4) < 1.0 < lin.radius(dm + 1e-4)
    # Jitterbug's cost: the stationary variance of x under unit noise, 1 / (1 - 0.5^2)
    assert lin.cost(0.0) == pytest.approx(1.0 / (1.0 - 0.25), rel=1e-6)
    assert lin.cost(0.5 * ts) > lin.cost(0.0) and math.isinf(lin.cost(dm + 1e-3))
