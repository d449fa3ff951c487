"""The CI stability test: the MPC step at Ts = 20, 30 and 40 ms (q = 50), on this machine's
compute and on the emulated slow companion.

Two stages, each asserting what it alone can show:
- lockstep (profiles/ci_stability.yaml): the verdicts, exactly as declared, and the slow
  companion's compute crossover through its modelled deadline misses and %CPU. The
  companion's compute is its calibrated model, so a rerun gives the same results.csv; no
  retries, nothing widened.
- real time (profiles/ci_realtime.yaml): real processes, Zenoh, the solver on the wall clock.
  Compute and transport facts only, those that keep their margin beside a busy core: the slow
  companion misses most 20 ms deadlines, its %CPU falls with Ts, and nothing is lost on the
  bus. No verdict is asserted: a real-time verdict depends on the host's noise
  (docs/lockstep.md, "What lockstep models").
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LOCKSTEP = REPO / "profiles" / "ci_stability.yaml"
REALTIME = REPO / "profiles" / "ci_realtime.yaml"


def _sweep(path: Path, out: Path, timeout_s: float, grid: str | None = None
           ) -> tuple[subprocess.CompletedProcess[str], list[dict[str, str]]]:
    r = subprocess.run([sys.executable, "-m", "rig.cli", "sweep", str(path), "--out", str(out),
                        *(["--grid", grid] if grid else [])],
                       capture_output=True, text=True, cwd=REPO, timeout=timeout_s)
    csv_path = out / path.stem / "results.csv"
    assert csv_path.is_file(), f"no results.csv\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r, list(csv.DictReader(open(csv_path)))


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]  # a fixture's value, typed by its fixture
    # six 20 s flights at >= 5x real time; a timeout is a failure
    return _sweep(LOCKSTEP, tmp_path_factory.mktemp("ci_lockstep"), timeout_s=180)


def _realtime(base: str, out: Path) -> tuple[subprocess.CompletedProcess[str], list[dict[str, str]]]:
    """profiles/ci_realtime.yaml for one companion: two 4 s flights (Ts 20, 30 ms), ~4 s start
    and stop each."""
    return _sweep(REALTIME, out, timeout_s=90, grid=f"base=[{base}.yaml]")


def _by_point(rows: list[dict[str, str]], base: str) -> dict[float, dict[str, str]]:
    return {float(r["nodes.companion.ts_s"]): r for r in rows if f"base={base}" in r["point"]}


@pytest.mark.integration
def test_lockstep_verdicts_exactly_as_declared(lockstep) -> None:  # type: ignore[no-untyped-def]  # a fixture's value, typed by its fixture
    r, rows = lockstep
    assert len(rows) == 6 and all(row.get("expected") for row in rows), rows
    assert all(row["expected"] in ("stable", "marginal", "unstable") for row in rows), \
        "CI declares exact verdicts"
    wrong = [(row["point"], row["verdict"], row["expected"], row["verdict_reasons"])
             for row in rows if row["as_expected"] != "True"]
    assert not wrong, f"{wrong}\n{r.stdout[-3000:]}\n{r.stderr[-2000:]}"
    assert r.returncode == 0, r.stderr
    assert all(row["attempts"] == "1" for row in rows)  # never flown twice


@pytest.mark.integration
def test_lockstep_slow_companion_compute_crossover(lockstep) -> None:  # type: ignore[no-untyped-def]  # a fixture's value, typed by its fixture
    """The slow companion's modelled update (profiles/companion_slow.yaml: 21-26 ms for OSQP's
    10-20 iterations) misses every 20 ms deadline and none at 30 or 40 ms; its modelled %CPU
    falls with Ts (seed Figure 7.21; the thesis's Jetson: 82.8 % at 30 ms). The fast one has
    room to spare everywhere."""
    _, rows = lockstep
    slow, fast = _by_point(rows, "companion_slow"), _by_point(rows, "step_mpc")
    assert float(slow[0.02]["deadline_miss_frac"]) > 0.5, slow[0.02]
    assert float(slow[0.03]["deadline_miss_frac"]) == 0.0, slow[0.03]
    assert float(slow[0.04]["deadline_miss_frac"]) == 0.0, slow[0.04]
    cpu = [float(slow[ts]["companion_cpu_mean"]) for ts in (0.02, 0.03, 0.04)]
    # busy time / Ts from the model: measured 98.3, 71.4, 53.7 %
    assert cpu[0] > 90 > cpu[1] > 65 > cpu[2] > 40, cpu
    assert all(float(fast[ts]["deadline_miss_frac"]) == 0.0 for ts in fast), fast
    assert all(float(fast[ts]["companion_cpu_mean"]) < 10 for ts in fast), fast


@pytest.mark.realtime
@pytest.mark.integration
def test_realtime_slow_companion_compute_and_transport_facts(tmp_path: Path) -> None:
    """Facts that keep their margin beside a busy core: the slow companion's update (21-26 ms,
    its profile's compute model spun on the wall clock) misses most 20 ms deadlines, its %CPU
    falls from 20 to 30 ms (modelled 98 % and 71 %), and the bus loses nothing. Not asserted
    here: how few 30 ms deadlines it misses. That update is 70-104 % of Ts, so a busy
    neighbour decides it (measured beside one busy core: 11.9 % and 64.9 % in two runs); the
    modelled answer, none, is the lockstep test's above. The fast companion's %CPU, ~1.26x from
    30 to 20 ms, is no real-time fact either: a changing background load moves it more."""
    r, rows = _realtime("companion_slow", tmp_path)
    assert len(rows) == 2, f"{rows}\n{r.stderr[-2000:]}"
    slow = _by_point(rows, "companion_slow")
    assert float(slow[0.02]["deadline_miss_frac"]) > 0.5, slow[0.02]
    assert float(slow[0.02]["companion_cpu_mean"]) > float(slow[0.03]["companion_cpu_mean"]), slow
    _assert_no_seq_gaps(rows)


def _assert_no_seq_gaps(rows: list[dict[str, str]]) -> None:
    """Nothing lost on the bus (seq gaps over every topic), in every run."""
    gaps = {row["point"]: row["seq_gaps"] for row in rows}
    assert all(g == "0" for g in gaps.values()), gaps
