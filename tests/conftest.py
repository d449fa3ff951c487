"""Shared fixtures: the repo root, running the real CLI, and a process-tree reaper.

Every process a test starts is registered with `proc_reaper`; at teardown (pass or fail)
whatever is left of it, and of every descendant seen while it ran, is SIGKILLed by PID /
process group. Only processes this test session started are ever signalled: descendants
are identified by (pid, create_time), so a recycled PID is never hit.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import psutil
import pytest

import rig  # noqa: F401 - first, so numpy starts with one BLAS thread (rig/__init__.py)
from rig import schedstat
from rig.paths import REPO_ROOT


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
    from rig.cli import main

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
        """Start `cmd` in its own session (so it can be signalled alone) and track it."""
        kw.setdefault("start_new_session", True)
        kw.setdefault("stdin", subprocess.DEVNULL)
        proc = subprocess.Popen(list(map(str, cmd)), **kw)
        tree = ProcessTree(proc)
        self.trees.append(tree)
        return tree

    def cleanup(self) -> None:
        for t in self.trees:
            t.snapshot()
            t.kill_all()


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


# -- the stages --------------------------------------------------------------------------
# `python -m tests` (tests/__main__.py) runs the suite as CI does: ruff, the caches warmed
# (rig/warm.py), every test not marked `realtime` on one xdist worker per core, then the
# `realtime` tests alone, one after another. A real-time test asserts what only the wall clock
# shows, so it never shares the machine with another test of this suite; refused on a worker.


def pytest_collection_finish(session: pytest.Session) -> None:
    """After `-m` and `-k` deselected what they do: no real-time test on an xdist worker."""
    if os.environ.get("PYTEST_XDIST_WORKER") and any(it.get_closest_marker("realtime") for it in session.items):
        raise pytest.UsageError("real-time tests run alone, not on xdist workers: "
                                "`python -m tests`, or `-m realtime -n 0` (`-m 'not realtime'` for the rest)")


# -- a failed real-time test says whether the host took the CPU -------------------------------
_SETUP_START = pytest.StashKey[float]()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):
    """On a failed real-time test, each node's run-queue wait (rig/schedstat.py): from every
    run folder this test made (`logs/sched.json`, written when `rig up` stops its nodes; its
    module-scoped fixtures' runs included) and from every process it started that still runs."""
    outcome = yield
    report = outcome.get_result()
    if report.when == "setup":
        item.stash[_SETUP_START] = call.start
    if report.failed and item.get_closest_marker("realtime") is not None:
        report.sections.append(("run-queue wait (the CPU the host gave each process)", _sched_report(item)))


def _sched_report(item: pytest.Item) -> str:
    lines = []
    since = item.stash.get(_SETUP_START, 0.0)
    base = item.config._tmp_path_factory.getbasetemp()  # the tmp_path root; pytest has no public handle in a hook
    for path in sorted(p for p in base.rglob(f"logs/{schedstat.SCHED_FILE}") if p.stat().st_mtime >= since):
        lines += [f"{path.parent.parent.name}:", *("  " + x for x in schedstat.describe(path).splitlines())]
    reaper = getattr(item, "funcargs", {}).get("proc_reaper")
    for tree in reaper.trees if reaper else []:
        for p in tree.snapshot():
            s = schedstat.read(p.pid)
            if s is not None:
                lines.append(f"pid {p.pid} {tree.cmdlines.get(p.pid, '?')[:80]}: ran {s.cpu_s:.2f} s, "
                             f"waited {s.wait_s:.2f} s ({100 * s.wait_frac:.0f} %)")
    me = schedstat.read()
    if me is not None:
        lines.append(f"this test process: ran {me.cpu_s:.2f} s, waited {me.wait_s:.2f} s ({100 * me.wait_frac:.0f} %)")
    try:
        lines.append("host /proc/pressure/cpu: " + Path("/proc/pressure/cpu").read_text().splitlines()[0])
    except OSError:
        pass
    return "\n".join(lines) or "no run folder with logs/sched.json from this test, and no process left"
