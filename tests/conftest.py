"""Shared fixtures: the repo root, running the real CLI, and a process-tree reaper.

Every process a test starts is registered with `proc_reaper`; at teardown (pass or fail)
whatever is left of it, and of every descendant seen while it ran, is SIGKILLed by PID /
process group. Only processes this test session started are ever signalled: descendants
are identified by (pid, create_time), so a recycled PID is never hit.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import psutil
import pytest

import rig  # noqa: F401,E402 - first, so numpy starts with one BLAS thread (rig/__init__.py)

REPO_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@dataclass
class CliResult:
    returncode: int
    stdout: str
    stderr: str


def run_cli(args: Sequence[str], *, timeout: float = 60.0, cwd: Path | None = None) -> CliResult:
    """`python -m rig.cli ARGS` as a subprocess; a timeout fails the test (never a skip)."""
    cmd = [sys.executable, "-m", "rig.cli", *map(str, args)]
    try:
        cp = subprocess.run(cmd, cwd=cwd or REPO_ROOT, capture_output=True, text=True,
                            timeout=timeout, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"timeout after {timeout:g} s: {' '.join(cmd)}\nstdout: {exc.stdout!r}\n"
                    f"stderr: {exc.stderr!r}")
    return CliResult(cp.returncode, cp.stdout, cp.stderr)


def run_cli_in_process(args: Sequence[str]) -> CliResult:
    """`rig.cli.main(ARGS)` in this process, its stdout, stderr and exit code captured: the
    same entry point `python -m rig.cli` runs, without the ~1 s of interpreter start-up and
    imports a subprocess costs. For commands that start nothing (`rig profile validate`); any
    exception that escapes main() is returned as a traceback on stderr, exit 1, so a test that
    asserts one line and no traceback still fails on it. The real process is exercised by
    run_cli and by every `rig up` test."""
    from rig.cli import main  # noqa: PLC0415 - after `import rig` above, like every rig import here

    out, err = io.StringIO(), io.StringIO()
    handler = signal.getsignal(signal.SIGTERM)  # main() sets its own
    code: int | str | None = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code
        except BaseException:  # noqa: BLE001 - reported as the subprocess would
            traceback.print_exc()
            code = 1
        finally:
            signal.signal(signal.SIGTERM, handler)
    return CliResult(code if isinstance(code, int) else (0 if code is None else 1), out.getvalue(), err.getvalue())


@pytest.fixture(scope="session")
def cli():
    """A function that runs the rig CLI in a subprocess: `cli("profile", "validate", path)`."""
    return run_cli


# -- process-tree bookkeeping ---------------------------------------------------------------
Ident = tuple[int, float]  # (pid, create_time)


def _ident(p: psutil.Process) -> Ident | None:
    try:
        return (p.pid, p.create_time())
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return None


def same_process_alive(ident: Ident) -> bool:
    """True if the process `ident` names still exists (same create time) and is not a zombie."""
    pid, ctime = ident
    try:
        p = psutil.Process(pid)
        if abs(p.create_time() - ctime) > 0.05:
            return False  # PID reused by someone else
        return p.status() != psutil.STATUS_ZOMBIE
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return False


@dataclass
class ProcessTree:
    """A started process and every descendant seen so far (by pid + create time)."""

    root: subprocess.Popen
    seen: dict[int, Ident] = field(default_factory=dict)
    cmdlines: dict[int, str] = field(default_factory=dict)

    def snapshot(self) -> list[psutil.Process]:
        """Record the current descendants; return them (live ones)."""
        try:
            root = psutil.Process(self.root.pid)
            kids = root.children(recursive=True)
        except psutil.NoSuchProcess:
            return []
        for k in kids:
            ident = _ident(k)
            if ident is None:
                continue
            if k.pid not in self.seen:
                self.seen[k.pid] = ident
            if self.seen[k.pid] == ident:
                # refreshed each time: right after fork (before exec) it is still the parent's
                try:
                    self.cmdlines[k.pid] = " ".join(k.cmdline())
                except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                    self.cmdlines.setdefault(k.pid, "?")
        return kids

    def survivors(self) -> list[str]:
        """Descendants (seen at any time) that still run, with their command lines."""
        return [f"{pid}: {self.cmdlines.get(pid, '?')}" for pid, ident in self.seen.items()
                if same_process_alive(ident)]

    def kill_all(self) -> None:
        """SIGKILL every tracked descendant still alive (its own group if it leads one)."""
        for pid, ident in list(self.seen.items()):
            if same_process_alive(ident):
                _kill(pid)
        if self.root.poll() is None:
            _kill(self.root.pid)
        try:
            self.root.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass


def _kill(pid: int) -> None:
    """SIGKILL `pid`; and its process group when it is the group leader (nodes, rig up)."""
    try:
        if os.getpgid(pid) == pid:
            os.killpg(pid, signal.SIGKILL)
        else:
            os.kill(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError, OSError):
        pass


class ProcReaper:
    def __init__(self) -> None:
        self.trees: list[ProcessTree] = []

    def popen(self, cmd: Sequence[str], **kw) -> ProcessTree:
        """Start `cmd` in its own session (so it can be signalled alone) and track it. From a
        background test (nice 19, see "two halves" below) the new session's autogroup gets
        nice 19 too: a new session is a new autogroup, at nice 0 otherwise."""
        kw.setdefault("start_new_session", True)
        kw.setdefault("stdin", subprocess.DEVNULL)
        if os.environ.get("PYTEST_XDIST_WORKER") and os.getpriority(os.PRIO_PROCESS, 0) >= BACKGROUND_NICE:
            kw.setdefault("preexec_fn", _background_autogroup)
        proc = subprocess.Popen(list(map(str, cmd)), **kw)
        tree = ProcessTree(proc)
        self.trees.append(tree)
        return tree

    def cleanup(self) -> None:
        for t in self.trees:
            t.snapshot()
            t.kill_all()


def _background_autogroup() -> None:
    """In the child, after its setsid: its session's autogroup at the background's nice."""
    _set_autogroup_nice(BACKGROUND_NICE)


@pytest.fixture
def proc_reaper() -> Iterator[ProcReaper]:
    """Start processes through this; whatever is left at teardown is SIGKILLed by PID."""
    reaper = ProcReaper()
    try:
        yield reaper
    finally:
        reaper.cleanup()


def wait_until(predicate, timeout: float, interval: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())


# -- two halves on two cores ----------------------------------------------------------------
# The suite runs on pytest-xdist workers (pyproject: `-n auto --dist loadgroup`). Tests marked
# `realtime` assert what only the wall clock shows (latency, %CPU, deadline misses, failsafe
# timing, supervision): they all run in one xdist group, so on one worker and one after
# another, never two real-time flights at once. Every other test (pure cores, lockstep flights,
# analysis, bad input) runs on the other workers at the lowest CPU priority, so the real-time
# flight beside it sees an almost idle machine.
#
# Lowest priority means nice 19 for the worker's process AND for its autogroup: with
# CONFIG_SCHED_AUTOGROUP (on here, /proc/sys/kernel/sched_autogroup_enabled), the scheduler
# shares the CPU between sessions first and applies a process's nice only inside its own
# session, so a nice-19 test in one session still took half of the slow companion's CPU
# (measured: a nice -5 spinner kept 32 % of its CPU beside two nice-19 loops in other
# sessions). So each worker starts a session of its own (an autogroup), and a test sets that
# group's nice (/proc/self/autogroup) as well. The rig's nodes run in their own sessions at
# the group's default nice 0.
REALTIME_GROUP = "realtime"
BACKGROUND_NICE = 19
AUTOGROUP = Path("/proc/self/autogroup")


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """`-n auto`: one worker per core for the background half, plus the real-time one. The
    real-time flights leave most of a core idle (they wait on the wall clock), which a
    background worker at nice 19 fills: on this 2-core machine the suite went from 345 s with
    two workers to the real-time worker's own length with three (the background half's 334 s
    of tests done on the CPU the flights leave)."""
    return (os.cpu_count() or 1) + 1


# -- the model cache, warmed at the start --------------------------------------------------
# The MPC's tests read the rig's cached training flights and models (rig/models.py), building
# what is missing under one file lock. On a fresh clone (CI) that is two training flights and
# four identifications, ~30 s on this machine, and the first tests to need them waited inside
# the run: the slow companion's real-time stage took 30 s instead of 17 s, and background tests
# queued 120 s in all behind the lock. So the controller starts one process that builds them
# at once, while the first tests (which need none) run; a test that needs one still takes the
# lock, so it waits only for what is not built yet. A model not in this list is built by the
# test that needs it, as before.
WARM_MODELS = (
    ("step_mpc.yaml", []),  # Ts 30 ms: step_mpc, companion_slow, the real-time CI stage
    ("step_mpc.yaml", ["nodes.companion.ts_s=0.02"]),  # the CI stability test's other points
    ("step_mpc.yaml", ["nodes.companion.ts_s=0.04"]),
    ("step_mpc.yaml", ["wind.mean_ned_mps=[2.0,1.0,0.0]", "wind.gust_std_mps=0.3"]),  # test_cores
)
_WARM_CODE = """
import json, sys
from rig.fly import fly
from rig.models import REPO_ROOT, ensure_model
from rig.profile import load_profile
for name, sets in json.loads(sys.argv[1]):
    ensure_model(load_profile(REPO_ROOT / "profiles" / name, sets), fly, say=lambda _m: None)
"""
_warm: list[subprocess.Popen[bytes]] = []


def pytest_configure(config: pytest.Config) -> None:
    if os.environ.get("PYTEST_XDIST_WORKER"):
        try:
            os.setsid()  # this worker's own session, so its own autogroup
        except OSError:
            pass  # already a session leader
    elif not config.option.collectonly:
        _warm_kernels()
        _warm.append(subprocess.Popen([sys.executable, "-c", _WARM_CODE, json.dumps(WARM_MODELS)],
                                      cwd=REPO_ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL))


def _warm_kernels() -> None:
    """The numba kernels compiled (or found in the cache) once, before any worker starts: workers
    compiling one cache entry at once can crash numba, and a test would pay the compile inside
    its own time. A failure stops the suite here, with the compiler's last line."""
    cp = subprocess.run([sys.executable, "-c", "from rig.jit import warm; warm()"], cwd=REPO_ROOT,
                        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300)
    if cp.returncode != 0:
        last = (cp.stderr.strip().splitlines() or ["no output"])[-1]
        raise pytest.UsageError(f"warming the numba kernels failed (exit {cp.returncode}): {last}")


def pytest_unconfigure(config: pytest.Config) -> None:
    for p in _warm:  # done long before the suite is; a suite stopped early does not wait for it
        if p.poll() is None:
            p.kill()
        p.wait()


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The real-time tests first (the longest unit of work starts first), each kept in its
    module's order; every other test grouped by module, so a module-scoped fixture (a lockstep
    sweep several tests read) is made once, on one worker."""
    items.sort(key=lambda it: it.get_closest_marker("realtime") is None)  # stable
    for item in items:
        realtime = item.get_closest_marker("realtime") is not None
        item.add_marker(pytest.mark.xdist_group(REALTIME_GROUP if realtime else item.nodeid.split("::")[0]))


def _set_nice(value: int) -> None:
    try:
        os.setpriority(os.PRIO_PROCESS, 0, value)
    except (OSError, PermissionError):
        pass  # not root: lowering the niceness again is refused; the priority stays as it is
    _set_autogroup_nice(value)  # this worker's session (see above)


def _set_autogroup_nice(value: int) -> None:
    """The nice of this process's session's autogroup (see "two halves" above)."""
    try:
        AUTOGROUP.write_text(str(value))
    except OSError:
        pass  # no autogroup scheduling here, or not root


# A test marked `exclusive` (besides `realtime`) needs the machine to itself: the slow
# companion's 30 ms deadline has 3.9 ms of room, and beside the background half it missed
# 10-13 % of them (0-3 % alone). It takes _LOCK exclusively; every background test holds it
# shared while it runs, so the background half pauses for that test only. flock gives a
# waiting exclusive lock no priority: with two background workers one of them always held the
# lock shared, and the exclusive test waited 129 s for it. So a gate comes first (a
# turnstile): the exclusive test holds _GATE exclusively while it waits for and holds _LOCK; a
# background test passes the gate (shared, released at once) before it takes _LOCK shared, so
# none starts while an exclusive test waits.
_LOCK = Path(tempfile.gettempdir()) / f"hitl-rig-tests-{os.environ.get('PYTEST_XDIST_TESTRUNUID', 'serial')}.lock"
_GATE = _LOCK.with_suffix(".gate")
_held: dict[str, list[Any]] = {}


def _flock(path: Path, mode: int) -> Any:
    f = open(path, "a+")  # noqa: SIM115 - released in pytest_runtest_teardown
    fcntl.flock(f, mode)
    return f


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    """A real-time test at normal priority, everything else at nice 19; before any fixture,
    module-scoped ones included (only under xdist: a plain serial `pytest` leaves it alone)."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    realtime = item.get_closest_marker("realtime") is not None
    _set_nice(0 if realtime else BACKGROUND_NICE)
    if item.get_closest_marker("exclusive") is not None:
        _held[item.nodeid] = [_flock(_GATE, fcntl.LOCK_EX), _flock(_LOCK, fcntl.LOCK_EX)]
    elif not realtime:
        gate = _flock(_GATE, fcntl.LOCK_SH)
        _held[item.nodeid] = [_flock(_LOCK, fcntl.LOCK_SH)]
        gate.close()  # closing releases the lock


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item: pytest.Item) -> None:
    for f in reversed(_held.pop(item.nodeid, [])):
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()
