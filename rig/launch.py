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

This module plans and runs one rig (endpoints, credentials, router, the start, the clean
stop); a node's process (start, pinning, stop) is rig/nodeproc.py, and watching the running
rig (readiness, deaths, stalls, the result) is rig/supervise.py.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rig import registry
from rig.access import SECRETS_ENV, RunSecrets, router_security
from rig.bus import Bus, config_has, free_port, open_router
from rig.errors import RigError
from rig.messages import CompanionStats, Event, Heartbeat, ProcessStats, RunControl, SimClock
from rig.nodeproc import RUN_CPUS, NodeProc, isolate_companion, raise_priority, start_node, stop_nodes
from rig.profile import Profile
from rig.record import PART_SUFFIX, recover
from rig.supervise import EXIT_OK, LaunchResult, journal_line, supervise, wait_ready
from rig.watchdog import Watchdog, stall_limits

ALL_NODES = registry.RIG_NODES  # in start order (rig/registry.py)
VIEWER = registry.VIEWER  # the live view's node (profile foxglove.enabled / rig up --foxglove)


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
    RUN_CPUS.clear()
    RUN_CPUS.update(old_affinity)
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

        link = start_link(profile, run_dir, opts.nodes, opts.allow_remote)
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
            procs[name] = start_node(name, ns, dial, run_dir, zcfg, folder, python=opts.python,
                                     allow_remote=opts.allow_remote)
        isolate_companion(profile, procs)
        result.pids = {n: p.proc.pid for n, p in procs.items()}
        journal_line(run_dir / "logs" / "rig.log", raise_priority() or "priority: the router at nice -10")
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

        wait_ready(router, procs, opts.ready_timeout_s, result, interrupted)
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
            p = start_node(name, ns, dial, run_dir, zcfg, folder, python=opts.python,
                           allow_remote=opts.allow_remote)
            procs[name] = p
            result.pids[name] = p.proc.pid
            if dog is not None:
                dog.restarted(name)
            return p

        supervise(profile, procs, result, interrupted, clock, stats, mon, say, t_start,
                  events=events, restart=restart, journal=run_dir / "logs" / "rig.log",
                  beats=beats, dog=dog, ns=ns)
        result.name_router_stalls()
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
        _recover_part(run_dir, result, say)


def _recover_part(run_dir: Path, result: LaunchResult, say: Callable[[str], None]) -> None:
    """A recorder that did not finish left `run.mcap.part`: made valid here, or, when that
    cannot be written (the disk that stopped the recorder is full), kept as it is, with how
    to recover it elsewhere in the result's reason."""
    part = run_dir / ("run.mcap" + PART_SUFFIX)
    if not part.exists() or (run_dir / "run.mcap").exists():
        return
    try:
        rr = recover(part)
    except RigError as exc:
        hint = (f"the recording stays in {part} (recover it onto a disk with room: "
                f"rig recover {part} -o OTHER)")
        say(f"recorder did not finish, and {exc}; {hint}")
        result.reason = f"{result.reason}; {hint}"
        return
    say(f"recorder did not finish; recovered {rr.messages} messages into {rr.out_path.name}")
    journal_line(run_dir / "logs" / "rig.log", f"recovered {rr.messages} messages from {part.name}")
    part.unlink(missing_ok=True)


def _viewer_url(run_dir: Path) -> str:
    try:
        return str(json.loads((run_dir / "foxglove.json").read_text())["url"])
    except (OSError, ValueError, KeyError):
        return "(address not found: see logs/foxglove.log)"

