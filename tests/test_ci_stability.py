"""The CI stability test: the MPC step in real time at Ts = 20, 30 and 40 ms (q = 50), on this
machine and on the emulated slow companion, with the verdicts declared in
profiles/ci_stability.yaml. Real processes, real Zenoh, real OSQP, real-time pacing.

The expectations are the rig's measured behaviour, not the thesis's: where they differ (the
thesis found Ts = 40 ms unstable on its Jetson) the README explains why. A point off its
expectation is flown again, up to twice (`retries` in the sweep file, which says why); the
assertions judge the last attempt, and the failure messages show every attempt's verdict.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SWEEP = REPO / "profiles" / "ci_stability.yaml"


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> tuple[subprocess.CompletedProcess[str], list[dict[str, str]]]:
    out = tmp_path_factory.mktemp("ci_stability")
    n_points = 1
    for values in yaml.safe_load(SWEEP.read_text())["grid"].values():
        n_points *= len(values)
    # each point: ~20 s of flight + ~10 s start/stop, up to three attempts; a timeout is a failure
    r = subprocess.run([sys.executable, "-m", "rig.cli", "sweep", str(SWEEP), "--out", str(out)],
                       capture_output=True, text=True, cwd=REPO, timeout=60 * n_points + 3 * 60 * 2 + 120)
    rows = list(csv.DictReader(open(out / "ci_stability" / "results.csv")))
    return r, rows


def _brief(row: dict[str, str]) -> dict[str, str]:
    """The fields a failure message needs, first."""
    keys = ("point", "verdicts", "verdict_reasons", "deadline_miss_frac", "companion_cpu_mean", "verdict")
    return {k: row[k] for k in keys} | {k: v for k, v in row.items() if k not in keys}


@pytest.mark.integration
def test_every_point_has_an_expectation(results) -> None:  # type: ignore[no-untyped-def]
    _, rows = results
    assert rows and all(r.get("expected") for r in rows), rows


@pytest.mark.integration
def test_verdicts_as_declared(results) -> None:  # type: ignore[no-untyped-def]
    r, rows = results
    wrong = [(row["point"], row["verdicts"], row["expected"], row["verdict_reasons"])
             for row in rows if row["as_expected"] != "True"]
    assert not wrong, f"{wrong}\n{r.stdout[-3000:]}\n{r.stderr[-2000:]}"
    assert r.returncode == 0, r.stderr


@pytest.mark.integration
def test_slow_companion_shows_the_compute_crossover(results) -> None:  # type: ignore[no-untyped-def]
    """On the emulated slow companion, Ts = 20 ms misses deadlines and is not stable;
    Ts = 30 ms meets them and control holds (the thesis's compute crossover)."""
    _, rows = results
    slow = {float(row["nodes.companion.ts_s"]): _brief(row) for row in rows if "companion_slow" in row["point"]}
    miss20 = float(slow[0.02]["deadline_miss_frac"])
    miss30 = float(slow[0.03]["deadline_miss_frac"])
    assert miss20 > 0.5, slow[0.02]  # the ~24 ms solve does not fit a 20 ms period
    assert slow[0.02]["verdict"] != "stable", slow[0.02]
    # at 30 ms it fits: few misses, and control holds (stable, or marginal on a bad draw of
    # this shared machine's timing; see profiles/ci_stability.yaml)
    assert miss30 < 0.1, slow[0.03]
    assert slow[0.03]["verdict"] != "unstable", slow[0.03]
    # and %CPU falls as Ts grows (seed Figure 7.21)
    assert float(slow[0.02]["companion_cpu_mean"]) > float(slow[0.03]["companion_cpu_mean"]) \
        > float(slow[0.04]["companion_cpu_mean"])
