"""`rig sweep` flies every point once: a point off its expectation fails the sweep and is not
flown again (verdicts are never retried), a resumed sweep flies nothing that is
done, and `retries:` in a sweep file is a one-line error.

The flights are lockstep and 2 s long: the PID step at t = 5 s never happens, so the verdict
is always "marginal" ("no samples after the step"), whatever the machine.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from rig.analysis.sweep import load_sweep
from rig.errors import ProfileError

REPO_ROOT = Path(__file__).resolve().parents[1]


def _write_sweep(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "once_sweep.yaml"
    path.write_text(f"name: once_sweep\nbase: {REPO_ROOT / 'profiles/step_pid.yaml'}\n" + body)
    return path


def test_a_missed_point_fails_once_and_a_resume_flies_nothing(cli, tmp_path: Path) -> None:
    sweep = _write_sweep(tmp_path, "mode: lockstep\nset: [duration_s=2]\n"
                                   "grid:\n  seed: [1, 2]\n"
                                   "expect:\n  seed=1: unstable\n  seed=2: any\n")
    res = cli(["sweep", sweep, "--out", tmp_path / "out", "--workers", "1"], timeout=120)
    assert res.returncode == 1, res.stdout + res.stderr  # seed=1 is off its expectation
    assert "seed=1 (marginal, expected unstable" in res.stdout, res.stdout
    out = tmp_path / "out" / "once_sweep"
    rows = {r["point"]: r for r in csv.DictReader(open(out / "results.csv"))}
    assert rows["seed=1"]["attempts"] == "1" and rows["seed=1"]["as_expected"] == "False"
    assert "no samples after the step" in rows["seed=1"]["verdict_reasons"]
    assert rows["seed=2"]["as_expected"] == "True"
    assert not (out / "seed1_try2").exists()
    # resumed: nothing is flown again
    again = cli(["sweep", sweep, "--out", tmp_path / "out", "--workers", "1"], timeout=60)
    assert again.returncode == 1
    assert again.stdout.count("done before, skipped") == 2, again.stdout


@pytest.mark.parametrize("body", ["mode: realtime\nretries: 1\ngrid: {seed: [1]}\n",
                                  "mode: lockstep\nretries: 0\ngrid: {seed: [1]}\n"])
def test_retries_refused_in_one_line(tmp_path: Path, body: str) -> None:
    with pytest.raises(ProfileError, match="retries: not supported: a verdict is never retried"):
        load_sweep(_write_sweep(tmp_path, body))
