"""The test suite as CI runs it, in four stages, from the checkout's root:

    python -m tests                       # lint, warm, parallel, realtime
    python -m tests --stage parallel -x   # one stage; other arguments go to pytest

1. lint: `ruff check .` (configured in pyproject.toml).
2. warm: the numba kernels and the models the suite reads (rig/warm.py), built once here
   instead of by the first tests that need them, and checked: a failed build stops the suite.
3. parallel: every test not marked `realtime`, on one xdist worker per CPU (`--dist
   loadscope`: a module's tests on one worker, so a module-scoped fixture is made once).
4. realtime: the tests marked `realtime`, one after another, with nothing else running:
   they assert what only the wall clock shows, so they do not share the machine.

Each stage prints its wall time and the CPU time of everything it ran; the first stage that
fails ends the run with its exit code.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
STAGES = ("lint", "warm", "parallel", "realtime")

#: The models the suite's MPC tests read (rig/models.py), built by the warm stage.
SUITE_MODELS = (
    ("step_mpc.yaml", []),  # Ts 30 ms: step_mpc, companion_slow, the real-time CI stage
    ("step_mpc.yaml", ["nodes.companion.ts_s=0.02"]),  # the CI stability test's other points
    ("step_mpc.yaml", ["nodes.companion.ts_s=0.04"]),
    ("step_mpc.yaml", ["wind.mean_ned_mps=[2.0,1.0,0.0]", "wind.gust_std_mps=0.3"]),  # test_cores
)

def commands(stage: str, pytest_args: list[str]) -> list[str]:
    """The command line of one stage."""
    py = sys.executable
    if stage == "lint":
        return [py, "-m", "ruff", "check", "."]
    if stage == "parallel":
        workers = len(os.sched_getaffinity(0))
        return [py, "-m", "pytest", "-q", "-m", "not realtime", "-n", str(workers), "--dist", "loadscope",
                *pytest_args]
    return [py, "-m", "pytest", "-q", "-m", "realtime", "-p", "no:xdist", *pytest_args]


def warm() -> int:
    """rig.warm in this process (the stages after it are processes of their own)."""
    from rig.errors import RigError  # the rig is imported only by this stage
    from rig.warm import warm as warm_caches  # the rig is imported only by this stage

    try:
        warm_caches(SUITE_MODELS, say=lambda m: print(f"   {m}", flush=True))
    except RigError as exc:
        print(f"warm: {exc}", file=sys.stderr)
        return 1
    return 0


def _cpu_s() -> float:
    """CPU time of this process and of every child it has waited for."""
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))


COUNTS = {"passed": 0, "failed": 0, "errors": 0}
"""What the pytest stages reported (their closing lines), for the suite's own closing line."""
_CLOSING = re.compile(r"(\d+) (passed|failed|errors?)\b")


def _call_counting(cmd: list[str]) -> int:
    """Run a stage, its output passed through as it comes; add up its pytest closing line."""
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, text=True, bufsize=1)
    last = ""
    assert proc.stdout is not None
    for line in proc.stdout:
        sys.stdout.write(line)
        if " in " in line and _CLOSING.search(line):
            last = line
    for n, kind in _CLOSING.findall(last):
        COUNTS["errors" if kind.startswith("error") else kind] += int(n)
    return proc.wait()


def _closing_line() -> str:
    """'N passed, N failed' alone on a line: the suite's result over both pytest stages."""
    return f"{COUNTS['passed']} passed, {COUNTS['failed'] + COUNTS['errors']} failed"


def run_stage(stage: str, pytest_args: list[str]) -> int:
    t0, c0 = time.monotonic(), _cpu_s()
    if stage == "warm":
        print("== warm: numba kernels, and the models the suite reads", flush=True)
        code = warm()
    else:
        cmd = commands(stage, pytest_args)
        print(f"== {stage}: {' '.join(cmd)}", flush=True)
        code = _call_counting(cmd)
        if code == 5 and pytest_args:  # pytest: no test selected; -k picked tests of the other stage
            code = 0
    cpu = _cpu_s() - c0
    print(f"== {stage}: exit {code}, {time.monotonic() - t0:.1f} s wall, {cpu:.1f} s CPU", flush=True)
    return code


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests", description="the suite in its stages (see tests/__main__.py)")
    ap.add_argument("--stage", action="append", choices=STAGES, help="run only this stage (repeatable)")
    args, pytest_args = ap.parse_known_args(argv)
    env_path = os.environ.get("PYTHONPATH", "")
    os.environ["PYTHONPATH"] = str(REPO) + (os.pathsep + env_path if env_path else "")  # this checkout's rig
    t0 = time.monotonic()
    for stage in args.stage or STAGES:
        code = run_stage(stage, pytest_args if stage in ("parallel", "realtime") else [])
        if code != 0:
            print(_closing_line(), flush=True)
            return code
    print(f"== suite passed in {time.monotonic() - t0:.1f} s", flush=True)
    print(_closing_line(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
