"""`rig sweep`'s retries: a real-time point off its expectation is flown again, every attempt
is kept and reported, and a point that is off on every attempt still fails the sweep.

The flights are real (processes, Zenoh on loopback, MuJoCo, MCAP), but 2 s long: the PID
step at t = 5 s never happens, so the verdict is always "marginal" ("no samples after the
step"). That makes the outcome certain: a point expected `unstable` misses on every attempt,
a point expected `any` meets it on the first.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from rig.analysis.sweep import load_sweep
from rig.errors import ProfileError

REPO_ROOT = Path(__file__).resolve().parents[1]


def _write_sweep(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "retry_sweep.yaml"
    path.write_text(f"name: retry_sweep\nbase: {REPO_ROOT / 'profiles/step_pid.yaml'}\n" + body)
    return path


@pytest.mark.integration
def test_retries_fly_a_missed_point_again_and_keep_every_attempt(cli, tmp_path: Path) -> None:
    sweep = _write_sweep(tmp_path, "mode: realtime\nset: [duration_s=2]\nretries: 1\n"
                                   "grid:\n  seed: [1, 2]\n"
                                   "expect:\n  seed=1: unstable\n  seed=2: any\n")
    res = cli(["sweep", sweep, "--out", tmp_path / "out"], timeout=120)
    assert res.returncode == 1, res.stdout + res.stderr  # seed=1 is off on both attempts
    assert "flying it again (attempt 2 of 2" in res.stdout, res.stdout
    assert "seed=1 (marginal, expected unstable; 2 attempts: marginal marginal)" in res.stdout
    out = tmp_path / "out" / "retry_sweep"
    rows = {r["point"]: r for r in csv.DictReader(open(out / "results.csv"))}
    assert rows["seed=1"]["attempts"] == "2" and rows["seed=1"]["verdicts"] == "marginal marginal"
    assert rows["seed=1"]["as_expected"] == "False"
    assert "no samples after the step" in rows["seed=1"]["verdict_reasons"]
    assert rows["seed=2"]["attempts"] == "1" and rows["seed=2"]["as_expected"] == "True"
    # every attempt keeps its own recording; the row points at the last
    assert (out / "seed1" / "summary.json").is_file() and (out / "seed1_try2" / "summary.json").is_file()
    assert rows["seed=1"]["run_dir"].endswith("seed1_try2")
    assert not (out / "seed2_try2").exists()
    report = (out / "report.md").read_text()
    assert "marginal marginal" in report and "2 points, 3 runs" in report

    # resumed: nothing is flown again, the same attempts are read back
    again = cli(["sweep", sweep, "--out", tmp_path / "out"], timeout=60)
    assert again.returncode == 1
    assert "running" not in again.stdout and again.stdout.count("done before, skipped") == 2, again.stdout
    rows2 = {r["point"]: r for r in csv.DictReader(open(out / "results.csv"))}
    assert rows2["seed=1"]["verdicts"] == "marginal marginal"


@pytest.mark.parametrize(("body", "message"), [
    ("mode: lockstep\nretries: 1\ngrid: {seed: [1]}\n", "retries: only for realtime sweeps"),
    ("retries: -1\ngrid: {seed: [1]}\n", "retries: expected a whole number >= 0 and <= 5, got -1"),
    ("retries: two\ngrid: {seed: [1]}\n", "retries: expected a whole number >= 0 and <= 5, got \"two\""),
    ("retries: true\ngrid: {seed: [1]}\n", "retries: expected a whole number >= 0 and <= 5, got true"),
])
def test_bad_retries_named_in_one_line(tmp_path: Path, body: str, message: str) -> None:
    with pytest.raises(ProfileError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_sweep(_write_sweep(tmp_path, body))
