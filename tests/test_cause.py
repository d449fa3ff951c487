"""The cause of a verdict that is not stable (rig/analysis/cause.py): the rule on hand-made
verdicts and traces, the twins' profiles, and one real lockstep twin."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from test_analysis import WN, make_trace

from rig.analysis.cause import (
    INSTANT,
    LOCKSTEP,
    NO_TRANSPORT,
    Twin,
    cause_fields,
    decide,
    format_cause,
    next_twin,
    twin_profile,
)
from rig.analysis.verdict import verdict
from rig.profile import load_profile
from rig.twins import find_cause

REPO = Path(__file__).resolve().parents[1]


def _t(name: str, v: str, why: str = "") -> Twin:
    return Twin(name, v, (why,) if why else ())


@pytest.mark.parametrize("mode,transport,flown,want", [
    ("lockstep", False, [_t(INSTANT, "stable")], "compute"),
    ("lockstep", False, [_t(INSTANT, "unstable", "growing")], "control design"),
    ("lockstep", False, [_t(INSTANT, "marginal", "lightly damped")], "control design"),
    ("lockstep", True, [_t(INSTANT, "stable")], "compute"),
    ("lockstep", True, [_t(INSTANT, "unstable"), _t(NO_TRANSPORT, "stable")], "transport"),
    ("lockstep", True, [_t(INSTANT, "unstable"), _t(NO_TRANSPORT, "unstable")], "control design"),
    ("realtime", False, [_t(LOCKSTEP, "stable")], "host"),
    ("realtime", False, [_t(LOCKSTEP, "unstable"), _t(INSTANT, "stable")], "compute"),
    ("realtime", False, [_t(LOCKSTEP, "marginal"), _t(INSTANT, "marginal")], "control design"),
])
def test_rule(mode: str, transport: bool, flown: list[Twin], want: str) -> None:
    for verdict_ in ("unstable", "marginal"):
        # every twin but the last asks for the next one; after the last, none
        for i in range(len(flown)):
            assert next_twin(verdict_, mode, transport, flown[:i]) == flown[i].name
        assert next_twin(verdict_, mode, transport, flown) is None
        c = decide(verdict_, mode, transport, flown)
        assert c is not None and c.cause == want and c.twin == flown[-1]


def test_no_cause_for_stable_or_stopped_or_missing_twins() -> None:
    assert next_twin("stable", "realtime", True, []) is None
    assert decide("stable", "lockstep", False, []) is None
    assert decide("stopped", "realtime", False, []) is None
    assert decide("unstable", "realtime", False, [_t(LOCKSTEP, "unstable")]) is None  # INSTANT not flown
    assert cause_fields(None)["cause"] == "" and format_cause({"cause": ""}) is None
    with pytest.raises(ValueError):
        next_twin("unstable", "realtime", False, [_t(INSTANT, "stable")])


def test_twin_profiles_remove_one_cause_each() -> None:
    p = load_profile(REPO / "profiles" / "companion_slow.yaml", ["link.mode=mavlink"])
    inst = twin_profile(p, INSTANT)
    assert (inst.nodes.companion.compute.model, inst.nodes.companion.compute.fixed_s) == ("fixed", 0.0)
    assert inst.link.lockstep_latency_s == p.link.lockstep_latency_s > 0
    assert twin_profile(p, NO_TRANSPORT).link.lockstep_latency_s == 0
    same = twin_profile(p, LOCKSTEP)
    assert (same.seed, same.nodes, same.link) == (p.seed, p.nodes, p.link)  # the same flight
    # everything but the removed cause is the run's: the seeds, the plant, the controller
    assert (inst.seed, inst.payload, inst.nodes.companion.mpc, inst.nodes.fc) == \
        (p.seed, p.payload, p.nodes.companion.mpc, p.nodes.fc)


def _growing():  # type: ignore[no-untyped-def]
    import numpy as np

    t = np.arange(0.0, 20.0, 0.01)
    return np.where(t >= 2.0, 1.0 * np.exp(0.15 * (t - 2.0)) * np.sin(WN * (t - 2.0)), 0.0)


def test_find_cause_on_hand_made_traces(tmp_path: Path) -> None:
    """The run's swing grows; its instant-compute twin's decays (compute) or grows too
    (control design). The twins' verdicts come from the verdict rules on hand-made traces."""
    p = load_profile(REPO / "profiles" / "step_mpc.yaml")
    run = verdict(make_trace(swing_deg=_growing()))
    assert run.label == "unstable"
    for twin_trace, want in ((make_trace(), "compute"), (make_trace(swing_deg=_growing()), "control design")):
        flown: list[str] = []

        def fly(prof, d: Path, trace=twin_trace, flown=flown) -> dict:  # type: ignore[no-untyped-def]
            flown.append(prof.nodes.companion.compute.model)
            v = verdict(trace)
            return {"verdict": v.label, "verdict_reasons": v.reasons}

        d = tmp_path / want.replace(" ", "_")
        d.mkdir()
        c = find_cause(p, "lockstep", {"verdict": run.label}, d, fly=fly)
        assert c is not None and c.cause == want and flown == ["fixed"], (c, flown)
        rec = json.loads((d / "cause.json").read_text())
        assert rec["cause"] == want and rec["cause_twin"] == INSTANT and len(rec["twins"]) == 1
        assert rec["cause_twin_verdict"] == ("stable" if want == "compute" else "unstable")
    assert math.isfinite(WN)


@pytest.mark.integration
def test_lockstep_twin_of_the_slow_companion_at_20ms(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A real run: the emulated slow companion at Ts 20 ms misses its deadlines and is not
    stable; its instant-compute twin (one more lockstep flight) is stable: compute."""
    r = cli(["up", REPO / "profiles" / "companion_slow.yaml", "--lockstep", "--quiet", "--out", tmp_path,
             "--set", "nodes.companion.ts_s=0.02", "--set", "nodes.fc.velocity_hz=100"],
            timeout=120)
    s = json.loads(next(tmp_path.glob("*/summary.json")).read_text())
    assert s["verdict"] != "stable", s["verdict_reasons"]
    assert (s["cause"], s["cause_twin"], s["cause_twin_verdict"]) == ("compute", INSTANT, "stable"), s
    assert "cause       compute" in r.stdout
    assert len(list(tmp_path.glob("*/twins/*/run.mcap"))) == 1
