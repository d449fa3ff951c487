"""The harness around the rig: where it writes (rig/paths.py), the warm step (rig/warm.py), the
run-queue counters a failed real-time test prints (rig/schedstat.py), and the suite's stages
(tests/__main__.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import REPO_ROOT

from rig import schedstat, warm


def test_rig_home_moves_models_and_recordings(tmp_path: Path) -> None:
    code = "from rig import paths; print(paths.MODELS, paths.RECORDINGS, paths.PROFILES)"
    env = {**os.environ, "RIG_HOME": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    models, recordings, profiles = out.stdout.split()
    assert (models, recordings) == (str(tmp_path / "models"), str(tmp_path / "recordings"))
    assert profiles == str(REPO_ROOT / "profiles")  # what ships stays in the checkout
    env.pop("RIG_HOME")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split()[0] == str(REPO_ROOT / "models")  # the default: as before


def test_warm_bad_profile_is_exit_2_and_one_line(tmp_path: Path, capsys) -> None:
    """`python -m rig.warm`'s main, in this process (the same entry point, without a second
    interpreter's imports): a bad profile or --set is exit 2 and one line, nothing built."""
    assert warm.main([str(tmp_path / "nope.yaml"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope.yaml" in err and "Traceback" not in err, err
    assert warm.main(["--set", "nodes.companion.ts_s=abc", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nodes.companion.ts_s" in err, err


def test_schedstat_reads_writes_and_describes(tmp_path: Path) -> None:
    me = schedstat.read()
    assert me is not None and me.cpu_s > 0 and me.wait_s >= 0 and me.slices > 0
    assert schedstat.read(2**22 + 12345) is None  # no such process
    path = tmp_path / schedstat.SCHED_FILE
    schedstat.write(path, {"fc": schedstat.SchedStat(3.0, 1.0, 100), "sim": None})
    assert json.loads(path.read_text())["fc"] == {"cpu_s": 3.0, "wait_s": 1.0, "slices": 100}
    text = schedstat.describe(path)
    assert "fc: ran 3.00 s, waited 1.00 s for a CPU (25 %), 100 slices" in text
    assert "sim: no counters (had exited)" in text


def test_stages_run_lint_warm_then_parallel_then_realtime_alone() -> None:
    sys.path.insert(0, str(REPO_ROOT))
    try:
        from tests.__main__ import STAGES, commands
    finally:
        sys.path.remove(str(REPO_ROOT))
    assert STAGES == ("lint", "warm", "parallel", "realtime")
    par, rt = commands("parallel", ["-x"]), commands("realtime", ["-x"])
    assert par[par.index("-m", 3) + 1] == "not realtime" and "-n" in par and par[-1] == "-x"
    assert rt[rt.index("-m", 3) + 1] == "realtime" and "no:xdist" in rt and "-n" not in rt
