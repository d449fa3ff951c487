"""Every command of the README's quick tour, as written: the ```bash block under the "quick
tour" heading, parsed from whatever README.md says now (so a rewrite keeps it tested).

The commands run in order, in this process (`run_cli_in_process`: no interpreter start-up per
command), from a temporary folder that holds links to profiles/ and tests/, so the runs the tour makes
(`recordings/tour/...`) and reads back (its `*` globs, expanded as a shell would) land there,
never in the repo. Two changes to what a reader types, both to keep the suite short: a
real-time `rig up` flies `UP_S` s instead of its profile's 20 s, and every `rig up` expects
`any` verdict (the tour shows the commands work; verdicts are the lockstep tests' to assert:
a lockstep flight that loses the vehicle still fails here, a real-time one may, beside the
parallel stage's load, and must still end with its summary). `A | B` lists two commands,
`[...]` an option run both ways. Commands that need a live rig, a cluster or minutes are in
`SKIP`, each with its reason and the test that covers it; any other command must exit 0 without a traceback.
"""

from __future__ import annotations

import glob
import re
import shlex
import time
from pathlib import Path

import pytest
from conftest import REPO_ROOT, run_cli_in_process

UP_S = 3.0  # s of wall time for the tour's real-time flight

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


def _run(argv: list[str], ok: tuple[int, ...] = (0,)) -> None:
    t0 = time.perf_counter()
    res = run_cli_in_process(argv)
    print(f"{time.perf_counter() - t0:6.1f} s  rig {' '.join(argv)}")
    assert res.returncode in ok and "Traceback" not in res.stderr, (
        f"rig {' '.join(argv)}: exit {res.returncode}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")


def _expand(arg: str) -> list[str]:
    """A shell's glob expansion of one argument (none matching: the argument as it is)."""
    return sorted(glob.glob(arg)) or [arg] if "*" in arg else [arg]


@pytest.mark.integration
def test_quick_tour(tmp_path: Path, monkeypatch) -> None:
    cmds = tour_commands(REPO_ROOT / "README.md")
    for shipped in ("profiles", "tests"):  # what the tour reads: profiles, the vendored ULog
        (tmp_path / shipped).symlink_to(REPO_ROOT / shipped)
    monkeypatch.chdir(tmp_path)
    skipped = []
    for c in cmds:
        why = next((w for p, w in SKIP if re.search(p, c)), None)
        if why:
            skipped.append(f"{c}: {why}")
            continue
        argv = [x for a in shlex.split(c)[1:] for x in _expand(a)]
        ok = (0,)
        if argv[0] == "up":
            argv += ["--set", "expect.verdict=any", "--quiet"]
            if "--lockstep" not in argv:  # beside the parallel stage's load a real-time flight
                argv += ["--set", f"duration_s={UP_S:g}"]  # may be lost (exit 1); it must run,
                ok = (0, 1)  # record and summarise (a node failure, exit 3, fails here)
        _run(argv, ok)
    assert len(skipped) < len(cmds) // 2, skipped
    print("skipped, with reasons:\n  " + "\n  ".join(skipped))
