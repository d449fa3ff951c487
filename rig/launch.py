"""Process supervision behind `rig up`: start the nodes, watch them, stop them, keep the record.

    result = launch(profile, run_dir, LaunchOptions())
    result.exit_code   # 0 ok, 1 verdict not as expected, 2 bad profile/usage, 3 a node failed

Each node is `python -m nodes.<name>` in its own process group (so a signal to the group
reaches any child it starts) with PR_SET_PDEATHSIG (so it dies with us). The launcher hosts
the Zenoh router on a free loopback port and hands the endpoint to every node, waits for
all liveliness tokens (a timeout names the missing node and shows its log tail), sends
`start`, shows progress, and stops everything at the end, on Ctrl-C, or when a node dies.
The recorder is stopped last, so it records the others' final messages; if it dies, its
`.part` file is recovered. No process outlives `launch()`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rig.bus import Bus, free_port, open_router
from rig.errors import RigError
from rig.messages import CompanionStats, ProcessStats, RunControl, SimClock
from rig.profile import Profile
from rig.record import PART_SUFFIX, recover

ALL_NODES = ("recorder", "monitor", "sim", "fc", "companion")
STOP_ORDER = ("companion", "sim", "fc", "monitor", "recorder")
EXIT_OK, EXIT_VERDICT, EXIT_USAGE, EXIT_NODE_FAILED = 0, 1, 2, 3


@dataclass
class LaunchOptions:
    nodes: tuple[str, ...] = ALL_NODES
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    allow_remote: bool = False
    ready_timeout_s: float = 45.0
    grace_s: float = 3.0
    progress: Callable[[str], None] | None = None
    python: str = sys.executable


@dataclass
class NodeProc:
    name: str
    proc: subprocess.Popen[bytes]
    log_path: Path

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return "(no log)"
        return "\n".join("    " + line for line in text[-lines:]) or "    (empty log)"


@dataclass
class LaunchResult:
    exit_code: int
    reason: str
    failed_node: str | None = None
    failed_at_s: float | None = None
    log_tail: str = ""
    wall_s: float = 0.0
    sim_time_s: float = 0.0
    endpoint: str = ""
    pids: dict[str, int] = field(default_factory=dict)


class _Interrupted(Exception):
    pass


def _start_node(name: str, ns: str, endpoint: list[str], run_dir: Path, opts: LaunchOptions,
                zenoh_config: str) -> NodeProc:
    log_path = run_dir / "logs" / f"{name}.log"
    cmd = [opts.python, "-u", "-m", f"nodes.{name}", "--ns", ns, "--run-dir", str(run_dir)]
    for ep in endpoint:
        cmd += ["--connect", ep]
    if opts.allow_remote:
        cmd.append("--allow-remote")
    if zenoh_config:
        cmd += ["--zenoh-config", zenoh_config]
    env = dict(os.environ)
    # One BLAS thread per node: a node's compute is its own, not spread over the other core.
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    repo = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = repo + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True, env=env, cwd=repo)
    return NodeProc(name, proc, log_path)


def _signal_group(p: NodeProc, sig: int) -> None:
    try:
        os.killpg(p.proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def stop_nodes(procs: dict[str, NodeProc], grace_s: float) -> None:
    """SIGTERM in STOP_ORDER, wait `grace_s` each, SIGKILL what is left; reap everything."""
    order = [n for n in STOP_ORDER if n in procs] + [n for n in procs if n not in STOP_ORDER]
    for name in order:
        p = procs[name]
        if p.proc.poll() is None:
            _signal_group(p, signal.SIGTERM)
            grace = grace_s * (4 if name == "recorder" else 1)
            try:
                p.proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                _signal_group(p, signal.SIGKILL)
                p.proc.wait(timeout=5)
        # Children the node may have started in its group.
        _signal_group(p, signal.SIGKILL)


def launch(profile: Profile, run_dir: Path, ns: str, opts: LaunchOptions) -> LaunchResult:
    """Run one profile to the end. Never leaves a process behind."""
    say = opts.progress or (lambda s: None)
    zcfg = profile.zenoh.config_file
    connect = opts.connect or profile.zenoh.connect
    listen = opts.listen or profile.zenoh.listen
    router: Bus | None = None
    procs: dict[str, NodeProc] = {}
    t_start = time.monotonic()
    result = LaunchResult(EXIT_OK, "finished")

    interrupted = {"flag": False}

    def on_sigint(_signum: int, _frame: object) -> None:
        interrupted["flag"] = True

    old_int = signal.signal(signal.SIGINT, on_sigint)
    old_term = signal.signal(signal.SIGTERM, on_sigint)
    try:
        # Start the nodes before opening any Zenoh session here: never fork after opening one.
        if connect:
            endpoint = list(connect)
        else:
            endpoint = list(listen) if listen else [f"tcp/127.0.0.1:{free_port()}"]
        result.endpoint = endpoint[0]
        dial = endpoint if connect else [ep.replace("0.0.0.0", "127.0.0.1") for ep in endpoint]
        for name in opts.nodes:
            procs[name] = _start_node(name, ns, dial, run_dir, opts, zcfg)
        result.pids = {n: p.proc.pid for n, p in procs.items()}
        if connect:
            router = Bus(ns, "rig", connect=connect, allow_remote=opts.allow_remote,
                         config_file=zcfg or None)
        else:
            router = open_router(ns, endpoint, config_file=zcfg or None, allow_remote=opts.allow_remote)
        say(f"router on {endpoint[0]}; starting {', '.join(opts.nodes)}")

        _wait_ready(router, procs, opts, result, interrupted)
        if result.exit_code != EXIT_OK:
            return result
        clock = router.subscribe("sim/clock", SimClock, maxsize=16)
        stats = router.subscribe("companion/stats", CompanionStats, maxsize=256)
        mon = router.subscribe("monitor/*", ProcessStats, maxsize=256)
        time.sleep(0.2)  # let the subscriptions reach the router before the go
        start_pub = router.publisher("ctl", RunControl)
        start_pub.put(RunControl(command="start"))
        say("all nodes ready; running")
        _supervise(profile, procs, opts, result, interrupted, clock, stats, mon, start_pub, say, t_start)
        return result
    except _Interrupted:
        result.exit_code, result.reason = EXIT_NODE_FAILED, "interrupted"
        return result
    finally:
        stop_nodes(procs, opts.grace_s)
        if router is not None:
            router.close()
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
        result.wall_s = time.monotonic() - t_start
        part = run_dir / ("run.mcap" + PART_SUFFIX)
        if part.exists() and not (run_dir / "run.mcap").exists():
            rr = recover(part)
            say(f"recorder did not finish; recovered {rr.messages} messages into {rr.out_path.name}")
            part.unlink(missing_ok=True)


def _wait_ready(router: Bus, procs: dict[str, NodeProc], opts: LaunchOptions,
                result: LaunchResult, interrupted: dict[str, bool]) -> None:
    deadline = time.monotonic() + opts.ready_timeout_s
    want = set(procs)
    present: set[str] = set()
    while time.monotonic() < deadline:
        if interrupted["flag"]:
            result.exit_code, result.reason = EXIT_NODE_FAILED, "interrupted before start"
            return
        for name, p in procs.items():
            if p.proc.poll() is not None:
                _fail(result, name, f"node {name} exited with code {p.proc.returncode} during start-up",
                      p, None)
                return
        present = router.alive(timeout=0.5) & want
        if present == want:
            return
        time.sleep(0.1)
    missing = sorted(want - present)
    p = procs[missing[0]]
    _fail(result, missing[0], f"timeout after {opts.ready_timeout_s:g} s waiting for "
          f"{', '.join(missing)} to come up", p, None)


def _fail(result: LaunchResult, name: str, reason: str, p: NodeProc, at_s: float | None) -> None:
    result.exit_code = EXIT_NODE_FAILED
    result.reason = reason
    result.failed_node = name
    result.failed_at_s = at_s
    result.log_tail = p.tail()


def _supervise(profile: Profile, procs: dict[str, NodeProc], opts: LaunchOptions, result: LaunchResult,
               interrupted: dict[str, bool], clock, stats, mon, start_pub, say, t_start: float) -> None:
    duration = profile.duration_s
    wall_limit = duration * 2.0 + 30.0
    t_run = time.monotonic()
    last_print = 0.0
    sim_t = 0.0
    rtf = 0.0
    solve_ms = 0.0
    cpu: dict[str, float] = {}
    last_clock = time.monotonic()
    while True:
        if interrupted["flag"]:
            result.exit_code, result.reason = EXIT_NODE_FAILED, "interrupted (Ctrl-C)"
            result.sim_time_s = sim_t
            return
        for name, p in procs.items():
            if p.proc.poll() is not None:
                code = p.proc.returncode
                how = f"killed by signal {-code}" if code < 0 else f"exited with code {code}"
                _fail(result, name, f"node {name} {how} at sim t={sim_t:.2f} s", p, sim_t)
                result.sim_time_s = sim_t
                return
        msg = clock.latest()
        if msg is not None:
            sim_t, rtf = msg.stamp_ns / 1e9, msg.realtime_factor
            last_clock = time.monotonic()
            if msg.done:
                result.sim_time_s = sim_t
                return
        for s in stats.drain():
            solve_ms = s.solve_wall_s * 1e3
        for m in mon.drain():
            cpu[m.node] = m.cpu_percent
        now = time.monotonic()
        if "sim" in procs and now - last_clock > 5.0:
            _fail(result, "sim", f"sim stopped publishing its clock at sim t={sim_t:.2f} s "
                  "(hung?)", procs["sim"], sim_t)
            return
        if now - t_run > wall_limit:
            _fail(result, "sim", f"run took longer than {wall_limit:.0f} s of wall time",
                  procs.get("sim", next(iter(procs.values()))), sim_t)
            return
        if now - last_print >= 1.0:
            last_print = now
            cpus = " ".join(f"{k} {v:.0f}%" for k, v in sorted(cpu.items()) if k != "monitor")
            say(f"t={sim_t:5.1f}/{duration:.0f} s  rtf {rtf:.2f}  solve {solve_ms:.2f} ms  cpu {cpus}")
        time.sleep(0.05)
