"""A node as a child process of the launcher: start it, pin it, stop it.

    p = start_node("fc", ns, ["tcp/127.0.0.1:7447"], run_dir, zenoh_config="", secrets=folder)
    stop_nodes({"fc": p}, grace_s=3.0)

Each node is `python -m nodes.<name>` in its own process group (so a signal to the group
reaches any child it starts), with its output appended to `logs/<name>.log`, the path of its
own credential file (never the secret) and one BLAS thread. `stop_nodes` stops them in
STOP_ORDER (the recorder last, so it records the others' final messages) and reaps every
process group. rig/launch.py runs a rig with these; rig/supervise.py watches it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from rig import schedstat
from rig.access import CREDENTIALS_ENV, role_of
from rig.errors import RigError
from rig.profile import Profile

STOP_ORDER = ("foxglove", "companion", "sim", "fc", "monitor", "recorder")


@dataclass
class NodeProc:
    name: str
    proc: subprocess.Popen[bytes]
    log_path: Path
    failed_seen: bool = False

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return "(no log)"
        return "\n".join("    " + line for line in text[-lines:]) or "    (empty log)"


RUN_CPUS: set[int] = set()
"""The launcher's CPUs before `isolate` pins it (and the other nodes) to the rest."""


def start_node(name: str, ns: str, endpoint: list[str], run_dir: Path, zenoh_config: str,
               secrets: Path | None = None, *, python: str = sys.executable,
               allow_remote: bool = False) -> NodeProc:
    """Start node `name` connected to `endpoint`, in a process group of its own."""
    log_path = run_dir / "logs" / f"{name}.log"
    cmd = [python, "-u", "-m", f"nodes.{name}", "--ns", ns, "--run-dir", str(run_dir)]
    for ep in endpoint:
        cmd += ["--connect", ep]
    if allow_remote:
        cmd.append("--allow-remote")
    if zenoh_config:
        cmd += ["--zenoh-config", zenoh_config]
    env = dict(os.environ)
    env.pop(CREDENTIALS_ENV, None)
    if secrets is not None:  # the path of the node's own 0600 credential file, never the secret
        env[CREDENTIALS_ENV] = str(secrets / f"{role_of(name)}.json")
    # One BLAS thread per node: a node's compute is its own, not spread over the other core.
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    # the CPUs the run may use, for the profile check in nodes this launcher pins to fewer
    env.setdefault("RIG_CPUS", ",".join(map(str, sorted(RUN_CPUS or os.sched_getaffinity(0)))))
    env.setdefault("OMP_NUM_THREADS", "1")
    # Pin glibc's mmap threshold. By default it grows each time a large block is freed, after
    # which blocks of that size come from the heap and stay resident: a one-time RSS step of
    # ~8 MB minutes into a run, which a soak cannot tell from a leak. Pinned, blocks of 128 KiB
    # and more are always mmapped and returned to the kernel when freed.
    env.setdefault("MALLOC_MMAP_THRESHOLD_", str(128 * 1024))
    repo = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = repo + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with open(log_path, "ab") as log:  # append: a restarted node keeps its first run's log
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True, env=env, cwd=repo)
    return NodeProc(name, proc, log_path)


def _signal_group(p: NodeProc, sig: int) -> None:
    try:
        os.killpg(p.proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def stop_nodes(procs: dict[str, NodeProc], grace_s: float) -> None:
    """SIGTERM in STOP_ORDER, wait `grace_s` each, SIGKILL what is left; reap everything.
    First, each node's and this launcher's run-queue wait go to `logs/sched.json`."""
    record_sched(procs)
    order = [n for n in STOP_ORDER if n in procs] + [n for n in procs if n not in STOP_ORDER]
    for name in order:
        p = procs[name]
        if p.proc.poll() is None:
            _signal_group(p, signal.SIGTERM)
            _signal_group(p, signal.SIGCONT)  # a stopped (SIGSTOP) node must run to handle it
            grace = grace_s * (4 if name == "recorder" else 1)
            try:
                p.proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                _signal_group(p, signal.SIGKILL)
                p.proc.wait(timeout=5)
        # Children the node may have started in its group.
        _signal_group(p, signal.SIGKILL)


def isolate_companion(profile: Profile, procs: dict[str, NodeProc]) -> None:
    """emulation.isolate: the companion's CPUs are its own; everyone else (this process, the
    router, included) runs on the rest, as when the companion is a separate computer."""
    emu = profile.nodes.companion.emulation
    if not emu.isolate or "companion" not in procs:
        return
    rest = os.sched_getaffinity(0) - set(emu.cpu_affinity)
    if not rest:
        raise RigError("nodes.companion.emulation.isolate: no CPU left for the other nodes")
    for name, p in procs.items():
        if name != "companion":
            try:
                os.sched_setaffinity(p.proc.pid, rest)
            except OSError:
                pass
    os.sched_setaffinity(0, rest)


def record_sched(procs: dict[str, NodeProc]) -> None:
    """The nodes' and the launcher's (the router's) CPU and run-queue wait so far
    (rig/schedstat.py), in the run's logs folder; nothing if no node was started."""
    if not procs:
        return
    stats = {name: schedstat.read(p.proc.pid) if p.proc.poll() is None else None for name, p in procs.items()}
    stats["rig up"] = schedstat.read()
    try:
        schedstat.write(next(iter(procs.values())).log_path.parent / schedstat.SCHED_FILE, stats)
    except OSError:
        pass  # a full disk: the run's own outcome is reported elsewhere; this is diagnostics


def raise_priority() -> str | None:
    """The router runs in this process: give it the control path's priority (see
    rig.node.NICENESS) where we may; restored when launch() returns. Returns why not, if
    the system refused (not root and no CAP_SYS_NICE), for the run's journal."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, -10)
    except OSError as exc:
        return f"priority: the router stays at nice {os.getpriority(os.PRIO_PROCESS, 0)} (nice -10 refused: {exc})"
    return None
