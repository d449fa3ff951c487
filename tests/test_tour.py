"""Every command of the README's quick tour, as written: the ```bash block under the "quick
tour" heading, parsed from whatever README.md says now (so a rewrite keeps it tested).

Placeholders become runs this test makes (`recordings/<run>`, `<pid>`, `<mpc>`, ...), flown
by the tour's own `rig up` lines: those run in lockstep for `UP_S` s of sim time (`RUN_S`
for the run the commands read), except the
first real-time MPC line, which flies in real time (the `<realtime run>` that `rig calibrate`
reads); a shortened flight's verdict is not its profile's claim, so they expect `any` (a lost
vehicle still fails). `A | B` lists two commands, `[...]` an option run both ways. Everything runs in this
process (`run_cli_in_process`: no interpreter start-up per command) from a temporary folder,
so default outputs (models/, recordings/compare) land there, never in the repo. Commands that
need a live rig, a cluster or minutes of real time are in `SKIP`, each with its reason and the
test that covers it; any other command must exit 0 without a traceback.
"""

from __future__ import annotations

import re
import shlex
import shutil
import time
from pathlib import Path

import pytest
from conftest import REPO_ROOT, run_cli_in_process

UP_S = 2.0  # s of sim time per tour flight...
RUN_S = 7.0  # ...but the one the commands read (`recordings/<run>`): past the 5 s step, and
# `rig render --t 6.6`

SKIP = [  # (what the command line matches, why it is not run here)
    (r"--foxglove", "serves a live view until stopped (tests/test_foxglove.py)"),
    (r"^rig fuzz ", "needs a running rig (tests/test_faults.py fuzzes one)"),
    (r"^rig bench ", "a benchmark of minutes, beside its floor (rig results: docs/results.md)"),
    (r"^rig results", "regenerates docs/results.md from every benchmark (minutes)"),
    (r"--scheduler", "needs a Dask cluster (tests/test_sweep_parallel.py starts a local one)"),
    (r"^rig sweep profiles/ci_stability\.yaml", "tests/test_ci_stability.py runs this sweep"),
    (r"^rig sweep profiles/sweep_q\.yaml",
     "real-time flights of 20 s per point (tests/test_sweep.py sweeps a short grid)"),
]


def tour_commands(readme: Path) -> list[str]:
    """The quick tour's commands: comments dropped, `A | B` split, `[opt]` expanded."""
    text = readme.read_text()
    m = re.search(r"^#+[^\n]*quick tour[^\n]*\n.*?```bash\n(.*?)```", text, re.IGNORECASE | re.MULTILINE | re.DOTALL)
    assert m, f"{readme}: no ```bash block under a 'quick tour' heading"
    out: list[str] = []
    for line in m.group(1).splitlines():
        line = re.split(r"\s+#\s", " " + line, maxsplit=1)[0].strip()
        if not line:
            continue
        parts = [p.strip() for p in line.split(" | ")]
        if all(p.startswith("rig ") for p in parts):
            cmds = parts
        else:  # `rig bench rig | lockstep | ...`: alternatives of the last word
            head = parts[0].rsplit(" ", 1)[0]
            cmds = [parts[0]] + [f"{head} {p}" for p in parts[1:]]
        for c in cmds:
            opt = re.search(r"\s*\[([^\]]*)\]", c)
            out += [c[:opt.start()] + c[opt.end():], c[:opt.start()] + " " + opt.group(1) + c[opt.end():]] \
                if opt else [c]
    return out


def _run(argv: list[str]) -> None:
    t0 = time.perf_counter()
    res = run_cli_in_process(argv)
    print(f"{time.perf_counter() - t0:6.1f} s  rig {' '.join(argv)}")
    assert res.returncode == 0 and "Traceback" not in res.stderr, (
        f"rig {' '.join(argv)}: exit {res.returncode}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")


@pytest.mark.integration
def test_quick_tour(tmp_path: Path, monkeypatch) -> None:
    from rig.fly import fly
    from rig.models import training_recording
    from rig.profile import load_profile

    cmds = tour_commands(REPO_ROOT / "README.md")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "recordings"
    skipped, runs = [], {}
    realtime_done = False
    for i, c in enumerate(c for c in cmds if c.startswith("rig up ")):  # the flights first: they make the runs
        if any(re.search(p, c) for p, _ in SKIP):
            continue
        argv = shlex.split(c)[1:]
        lockstep = "--lockstep" in argv or realtime_done or "step_mpc.yaml" not in c
        realtime_done |= not lockstep
        main = lockstep and "step_mpc.yaml" in c and ("step_mpc", True) not in runs
        argv = [str(REPO_ROOT / a) if a.startswith("profiles/") else a for a in argv]
        folder = out / f"up{i}"
        _run([*argv, *([] if "--lockstep" in argv or not lockstep else ["--lockstep"]),
              "--set", f"duration_s={RUN_S if main else UP_S:g}", "--set", "expect.verdict=any",
              "--out", str(folder), "--quiet"])
        (run,) = folder.iterdir()
        runs.setdefault((Path(argv[1]).stem, lockstep), run)
    pid, mpc = runs[("step_pid", True)], runs[("step_mpc", True)]
    probe_dir = tmp_path / "probe"  # a run that swings freely: what estimate-length reads
    fly(load_profile(REPO_ROOT / "profiles" / "length_probe.yaml", ["duration_s=20"]),
        probe_dir, "lockstep", ns="tourprobe", say=lambda _m: None)
    part_dir = tmp_path / "killed"  # a killed recorder's file: a copy of a recording cut short
    part_dir.mkdir()
    data = (mpc / "run.mcap").read_bytes()
    (part_dir / "run.mcap.part").write_bytes(data[: len(data) * 2 // 3])
    train = training_recording(load_profile(REPO_ROOT / "profiles" / "train_pid.yaml"), fly,
                               say=lambda _m: None).parent
    subst = {"recordings/<pid>": pid, "recordings/<mpc>": mpc, "recordings/<train>": train,
             "recordings/<realtime run>": runs.get(("step_mpc", False), mpc),
             "<run.mcap>": mpc / "run.mcap", "FILE": REPO_ROOT / "profiles" / "step_pid.yaml"}
    for c in cmds:
        why = next((w for p, w in SKIP if re.search(p, c)), None)
        if why or c.startswith("rig up "):
            if why:
                skipped.append(f"{c}: {why}")
            continue
        run = probe_dir if c.startswith("rig estimate-length") else mpc
        if c.startswith("rig recover"):
            run = part_dir
        line = c.replace("recordings/<run>", str(run))
        for k, v in subst.items():
            line = line.replace(k, str(v))
        assert "<" not in line, f"a placeholder this test does not know: {c}"
        argv = [str(REPO_ROOT / a) if a.startswith("profiles/") else a for a in shlex.split(line)[1:]]
        _run(argv)
    print("skipped, with reasons:\n  " + "\n  ".join(skipped))
    shutil.rmtree(out, ignore_errors=True)
