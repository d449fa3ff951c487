"""Process supervision behind `rig up`: start the nodes, watch them, stop them, keep the record.

    result = launch(profile, run_dir, LaunchOptions())
    result.exit_code   # 0 finished, 3 a node failed or stalled, 130/143 stopped by SIGINT/SIGTERM

Each node is `python -m nodes.<name>` in its own process group (so a signal to the group
reaches any child it starts) with PR_SET_PDEATHSIG (so it dies with us). The launcher hosts
the Zenoh router on a free loopback port and hands the endpoint to every node, waits for
all liveliness tokens (a timeout names the missing node and shows its log tail), sends
`start`, shows progress, and stops everything at the end, on Ctrl-C, or when a node dies.
The recorder is stopped last, so it records the others' final messages; if it dies, its
`.part` file is recovered. No process outlives `launch()`.

A node that stops making progress while alive (SIGSTOP, a deadlock) is caught by the
watchdog on its heartbeat's tick count (rig/watchdog.py): a `node_stalled` event on
`rig/event` (so in the recording), exit 3 naming the node. SIGINT / SIGTERM stop the run
cleanly: every node is stopped, the recording finished, and the result says "stopped by
the user" with exit 128 + signal (130, 143).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rig.access import CREDENTIALS_ENV, SECRETS_ENV, RunSecrets, role_of, router_security
from rig.bus import Bus, config_has, free_port, open_router
from rig.errors import RigError
from rig.messages import CompanionStats, Event, Heartbeat, ProcessStats, RunControl, SimClock
from rig.profile import Profile
from rig.record import PART_SUFFIX, recover
from rig.watchdog import Watchdog, stall_limits

ALL_NODES = ("recorder", "monitor", "sim", "fc", "companion")
STOP_ORDER = ("foxglove", "companion", "sim", "fc", "monitor", "recorder")
VIEWER = "foxglove"  # the live view's node (profile foxglove.enabled / rig up --foxglove)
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
    failed_seen: bool = False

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
    restarts: dict[str, int] = field(default_factory=dict)  # node -> times restarted
    failures: list[str] = field(default_factory=list)  # every node failure seen, one line each
    stopped_by_user: bool = False  # SIGINT / SIGTERM: a clean stop, no verdict


_RUN_CPUS: set[int] = set()
"""The launcher's CPUs before `isolate` pins it (and the other nodes) to the rest."""


def _start_node(name: str, ns: str, endpoint: list[str], run_dir: Path, opts: LaunchOptions,
                zenoh_config: str, secrets: Path | None = None) -> NodeProc:
    log_path = run_dir / "logs" / f"{name}.log"
    cmd = [opts.python, "-u", "-m", f"nodes.{name}", "--ns", ns, "--run-dir", str(run_dir)]
    for ep in endpoint:
        cmd += ["--connect", ep]
    if opts.allow_remote:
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
    env.setdefault("RIG_CPUS", ",".join(map(str, sorted(_RUN_CPUS or os.sched_getaffinity(0)))))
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
    """SIGTERM in STOP_ORDER, wait `grace_s` each, SIGKILL what is left; reap everything."""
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


def launch(profile: Profile, run_dir: Path, ns: str, opts: LaunchOptions) -> LaunchResult:
    """Run one profile to the end. Never leaves a process behind."""
    say = opts.progress or (lambda s: None)
    zcfg = profile.zenoh.config_file
    connect = opts.connect or profile.zenoh.connect
    listen = opts.listen or profile.zenoh.listen
    router: Bus | None = None
    link = None  # MAVLink endpoints / emulated UART (rig/mavlink/link.py), if link.mode mavlink
    procs: dict[str, NodeProc] = {}
    secrets: RunSecrets | None = None
    t_start = time.monotonic()
    result = LaunchResult(EXIT_OK, "finished")

    interrupted = {"flag": False, "signum": 0}

    def on_sigint(signum: int, _frame: object) -> None:
        interrupted["flag"] = True
        interrupted["signum"] = signum

    old_nice = os.getpriority(os.PRIO_PROCESS, 0)
    old_affinity = os.sched_getaffinity(0)
    _RUN_CPUS.clear()
    _RUN_CPUS.update(old_affinity)
    # Ctrl-C/SIGTERM end the run cleanly; only the main thread may set handlers (a sweep's
    # point on a Dask worker runs in a worker thread: the worker's own handling applies).
    main = threading.current_thread() is threading.main_thread()
    old_int = signal.signal(signal.SIGINT, on_sigint) if main else None
    old_term = signal.signal(signal.SIGTERM, on_sigint) if main else None
    try:
        # Start the nodes before opening any Zenoh session here: never fork after opening one.
        if connect:
            endpoint = list(connect)
        else:
            endpoint = list(listen) if listen else [f"tcp/127.0.0.1:{free_port()}"]
        result.endpoint = endpoint[0]
        dial = endpoint if connect else [ep.replace("0.0.0.0", "127.0.0.1") for ep in endpoint]
        from rig.mavlink.link import start_link  # noqa: PLC0415 - pymavlink only when needed

        link = start_link(profile, run_dir, opts.nodes)
        if connect:  # another host's router: the credentials copied from its run, if given
            folder = Path(os.environ[SECRETS_ENV]) if os.environ.get(SECRETS_ENV) else None
            if folder is None:
                say(f"no ${SECRETS_ENV}: connecting without credentials (a rig up router refuses "
                    f"that; copy its run's secrets/ folder here and set {SECRETS_ENV} to it)")
        elif os.environ.get(SECRETS_ENV):  # our router, with credentials made beforehand
            folder = RunSecrets.load(Path(os.environ[SECRETS_ENV])).folder
        else:  # our router: fresh credentials for this run (rig/access.py), removed at the end
            secrets = RunSecrets.create(run_dir / "secrets")
            folder = secrets.folder
        for name in opts.nodes:
            procs[name] = _start_node(name, ns, dial, run_dir, opts, zcfg, folder)
        _isolate_companion(profile, procs)
        result.pids = {n: p.proc.pid for n, p in procs.items()}
        _raise_priority()  # the router is on every message's path
        if connect:
            creds = str(folder / "rig.json") if folder is not None else None
            router = Bus(ns, "rig", connect=connect, allow_remote=opts.allow_remote,
                         config_file=zcfg or None, credentials=creds)
        else:
            assert folder is not None
            # A profile's own zenoh config with access control (the mutual-TLS path) keeps its
            # ACL; the run's authentication and the recorder's drop path apply on top of it.
            own_acl = bool(zcfg) and config_has(zcfg, "access_control/enabled")
            router = open_router(ns, endpoint, config_file=zcfg or None, allow_remote=opts.allow_remote,
                                 security=router_security(ns, secrets or RunSecrets.load(folder),
                                                          acl=not own_acl))
        if link is not None:
            link.attach(router)  # the emulated UART's stats on mavlink/uart
        say(f"router on {endpoint[0]}; starting {', '.join(opts.nodes)}")

        _wait_ready(router, procs, opts, result, interrupted)
        if result.exit_code != EXIT_OK:
            return result
        if VIEWER in procs:
            say(f"foxglove: open {_viewer_url(run_dir)} in Foxglove (layout docs/foxglove/layout.json)")
        clock = router.subscribe("sim/clock", SimClock, maxsize=16)
        stats = router.subscribe("companion/stats", CompanionStats, maxsize=256)
        mon = router.subscribe("monitor/*", ProcessStats, maxsize=256)
        beats = router.subscribe("*/heartbeat", Heartbeat, maxsize=256)
        time.sleep(0.2)  # let the subscriptions reach the router before the go
        start_pub = router.publisher("ctl", RunControl)
        start_pub.put(RunControl(command="start"))
        say("all nodes ready; running")
        events = router.publisher("rig/event", Event)

        # A launcher connected to another host's router hears its nodes only through that
        # link: when the link is cut (the multi-host test cuts it) every node falls silent,
        # and a stall cannot be told from the cut, so it watches liveness only.
        dog = None if connect else Watchdog(stall_limits(profile, tuple(procs)), time.monotonic())

        def restart(name: str) -> NodeProc:
            p = _start_node(name, ns, dial, run_dir, opts, zcfg, folder)
            procs[name] = p
            result.pids[name] = p.proc.pid
            if dog is not None:
                dog.restarted(name)
            return p

        _supervise(profile, procs, opts, result, interrupted, clock, stats, mon, say, t_start,
                   events=events, restart=restart, journal=run_dir / "logs" / "rig.log",
                   beats=beats, dog=dog)
        return result
    finally:
        stop_nodes(procs, opts.grace_s)
        if link is not None:
            link.close()
        if router is not None:
            router.close()
        if secrets is not None:
            secrets.remove()
        if main:
            signal.signal(signal.SIGINT, old_int)
            signal.signal(signal.SIGTERM, old_term)
        try:
            os.setpriority(os.PRIO_PROCESS, 0, old_nice)
            os.sched_setaffinity(0, old_affinity)
        except (OSError, PermissionError):
            pass
        result.wall_s = time.monotonic() - t_start
        part = run_dir / ("run.mcap" + PART_SUFFIX)
        if part.exists() and not (run_dir / "run.mcap").exists():
            rr = recover(part)
            say(f"recorder did not finish; recovered {rr.messages} messages into {rr.out_path.name}")
            _journal(run_dir / "logs" / "rig.log", f"recovered {rr.messages} messages from {part.name}")
            part.unlink(missing_ok=True)


def _viewer_url(run_dir: Path) -> str:
    try:
        return str(json.loads((run_dir / "foxglove.json").read_text())["url"])
    except (OSError, ValueError, KeyError):
        return "(address not found: see logs/foxglove.log)"


def _isolate_companion(profile: Profile, procs: dict[str, NodeProc]) -> None:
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


def _raise_priority() -> None:
    """The router runs in this process: give it the control path's priority (see
    rig.node.NICENESS) where we may; restored when launch() returns."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, -10)
    except (OSError, PermissionError):
        pass


def _wait_ready(router: Bus, procs: dict[str, NodeProc], opts: LaunchOptions,
                result: LaunchResult, interrupted: dict[str, bool]) -> None:
    deadline = time.monotonic() + opts.ready_timeout_s
    want = set(procs)
    present: set[str] = set()
    while time.monotonic() < deadline:
        if interrupted["flag"]:
            _stopped(result, interrupted["signum"], "before start")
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


def _stopped(result: LaunchResult, signum: int, when: str) -> None:
    """SIGINT / SIGTERM: a clean stop by the user, exit 128 + signal (130, 143)."""
    result.exit_code = 128 + signum
    result.reason = f"stopped by the user ({signal.Signals(signum).name}) {when}"
    result.stopped_by_user = True


def _fail(result: LaunchResult, name: str, reason: str, p: NodeProc, at_s: float | None) -> None:
    result.exit_code = EXIT_NODE_FAILED
    result.reason = reason
    result.failed_node = name
    result.failed_at_s = at_s
    result.log_tail = p.tail()


def _journal(path: Path | None, line: str) -> None:
    """One line with the Unix time in `logs/rig.log` (what the launcher saw, when)."""
    if path is None:
        return
    try:
        with open(path, "a") as f:
            f.write(f"{time.time():.3f} {line}\n")
    except OSError:
        pass


def _supervise(profile: Profile, procs: dict[str, NodeProc], opts: LaunchOptions, result: LaunchResult,
               interrupted: dict[str, bool], clock, stats, mon, say, t_start: float,
               events=None, restart=None, journal: Path | None = None, beats=None,
               dog: Watchdog | None = None) -> None:
    """Watch the run. A node's death is seen within one loop (50 ms) and handled by the
    profile's `supervise` policy: restart (on-failure), continue, or (default) end the run
    with exit 3 -- for the companion only after the fc's offboard timeout + 0.5 s, so that
    the failsafe it triggers is recorded. A stall (no progress for the node's watchdog limit)
    ends the run with exit 3 whatever the policy: the node is alive, so neither a restart nor
    the fc's failsafe is sure to follow."""
    duration = profile.duration_s
    policy = profile.supervise
    done_ns = round(duration * 1e9) - 2_000_000  # a `done` before this is not the sim's
    linger_until: float | None = None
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
            _stopped(result, interrupted["signum"], f"at sim t={sim_t:.2f} s")
            _journal(journal, result.reason)
            result.sim_time_s = sim_t
            return
        if linger_until is not None and time.monotonic() >= linger_until:
            result.sim_time_s = sim_t
            return
        for name, p in list(procs.items()):
            if p.failed_seen or p.proc.poll() is None:
                continue
            p.failed_seen = True
            code = p.proc.returncode
            how = f"killed by signal {-code}" if code < 0 else f"exited with code {code}"
            line = f"node {name} {how} at sim t={sim_t:.2f} s"
            result.failures.append(line)
            _journal(journal, "failed " + line)
            if events is not None:
                events.put(Event(stamp_ns=round(sim_t * 1e9), node="rig", kind="node_failed",
                                 detail=line))
            n = result.restarts.get(name, 0)
            if name in policy.restart and n < policy.max_restarts and restart is not None:
                say(f"{line}; restarting it ({n + 1}/{policy.max_restarts})")
                time.sleep(policy.restart_delay_s)
                restart(name)
                result.restarts[name] = n + 1
                _journal(journal, f"restarted {name} ({n + 1})")
                if events is not None:
                    events.put(Event(stamp_ns=round(sim_t * 1e9), node="rig", kind="node_restarted",
                                     detail=f"{name} ({n + 1}/{policy.max_restarts})"))
                continue
            if result.failed_node is None:
                _fail(result, name, line, p, sim_t)
            if name in policy.continue_on_failure:
                result.reason = f"{result.reason} (run continued: on_failure continue)"
                say(f"{line}; continuing (on_failure: continue)")
                continue
            if name == "companion" and "fc" in procs and "sim" in procs and linger_until is None:
                # Let the fc's offboard timeout expire, so the failsafe is in the record.
                linger_until = time.monotonic() + profile.nodes.fc.offboard_timeout_s + 0.5
                say(f"{line}; stopping after the fc failsafe")
                continue
            result.sim_time_s = sim_t
            return
        msg = clock.latest()
        if msg is not None:
            sim_t, rtf = msg.stamp_ns / 1e9, msg.realtime_factor
            last_clock = time.monotonic()
            if msg.done and msg.stamp_ns >= done_ns:
                result.sim_time_s = sim_t
                return
        for s in stats.drain():
            solve_ms = s.solve_wall_s * 1e3
        for m in mon.drain():
            cpu[m.node] = m.cpu_percent
        now = time.monotonic()
        if dog is not None and beats is not None:
            for hb in beats.drain():
                dog.beat(hb.node, hb.ticks, now)
            alive = {n for n, p in procs.items() if p.proc.poll() is None}
            for name, silent in dog.check(now, alive):
                line = (f"node {name} stalled: no progress for {silent:.2f} s (limit "
                        f"{dog.limits[name]:g} s) at sim t={sim_t:.2f} s")
                _journal(journal, line)
                if events is not None:
                    events.put(Event(stamp_ns=round(sim_t * 1e9), node="rig", kind="node_stalled",
                                     detail=line))
                result.failures.append(line)
                if result.failed_node is None:
                    _fail(result, name, line, procs[name], sim_t)
                if name == "companion" and "fc" in procs and "sim" in procs and linger_until is None:
                    # as for its death: let the fc's offboard timeout expire, so the failsafe
                    # is in the record
                    linger_until = time.monotonic() + profile.nodes.fc.offboard_timeout_s + 0.5
                    say(f"{line}; stopping after the fc failsafe")
                    continue
                time.sleep(0.2)  # let the event reach the recorder before the stop
                result.sim_time_s = sim_t
                return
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
