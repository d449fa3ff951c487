"""What every node process shares: arguments, signals, parent-death watchdog, heartbeat.

A node module is a thin `main()`:

    def run(ctx: NodeContext) -> None:
        sub = ctx.bus.subscribe(...)
        ctx.bus.announce()
        while not ctx.stopping:
            ...
            ctx.beat()

    def main() -> None:
        run_node("fc", run)

`rig up` starts each node as `python -m nodes.<name> --ns NS --connect EP --run-dir DIR`;
the node reads the resolved profile from `DIR/profile.yaml`. SIGTERM/SIGINT set
`ctx.stopping`; the node then returns and its Zenoh session is closed. If `rig up` dies, the
kernel sends the node SIGTERM (PR_SET_PDEATHSIG), so no node outlives its launcher.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import signal
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rig.bus import Bus, Publisher
from rig.errors import RigError
from rig.messages import Event, Heartbeat
from rig.profile import Profile, load_profile

NODE_FAILED = 3
HEARTBEAT_HZ = 5.0
"""Heartbeats a second: the watchdog in rig/supervise.py sees a stall within 1 / HEARTBEAT_HZ
of its limit."""


@dataclass
class NodeContext:
    name: str
    ns: str
    profile: Profile
    run_dir: Path
    bus: Bus
    stopping: bool = False
    _heartbeat: Publisher[Heartbeat] | None = None
    _events: Publisher[Event] | None = None
    _beats: int = 0
    _ticks: int = 0
    _last_beat: float = 0.0
    started_ns: int = field(default_factory=time.time_ns)

    def beat(self, force: bool = False) -> None:
        """Count one tick of the node's loop and publish the heartbeat at HEARTBEAT_HZ (call it
        from the node's own loop on every pass, never from a thread: it is the node's proof of
        progress to the launcher's watchdog)."""
        self._ticks += 1
        now = time.monotonic()
        if force or now - self._last_beat >= 1.0 / HEARTBEAT_HZ:
            self._last_beat = now
            if self._heartbeat is None:
                self._heartbeat = self.bus.publisher(f"{self.name}/heartbeat", Heartbeat)
            self._heartbeat.put(Heartbeat(node=self.name, counter=self._beats, ticks=self._ticks,
                                          pid=os.getpid(), host=socket.gethostname()))
            self._beats += 1

    def event(self, kind: str, detail: str = "", stamp_ns: int = 0) -> None:
        """Publish an event on `<node>/event` and log it."""
        self.publish_event(Event(stamp_ns=stamp_ns, node=self.name, kind=kind, detail=detail))

    def publish_event(self, ev: Event) -> None:
        """Publish a core's event on `<node>/event` and log it."""
        if self._events is None:
            self._events = self.bus.publisher(f"{self.name}/event", Event)
        self._events.put(ev)
        log(f"event {ev.kind}: {ev.detail}")


def log(text: str) -> None:
    """A timestamped line on stdout (the node's log file)."""
    try:
        print(f"{time.strftime('%H:%M:%S')} {text}", flush=True)
    except OSError:  # the log's disk is full: control must not stop for its log
        pass


def _die_with_parent() -> None:
    """Ask Linux to SIGTERM us when the launcher dies (no orphans)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux: the launcher's kill still applies
        pass


#: Scheduling niceness per node: the control path (sim, fc) ahead of the bookkeeping
#: (recorder's zstd chunks, monitor), so a compression burst does not delay a motor command.
#: Negative values need root (or CAP_SYS_NICE); without it the node keeps its priority.
NICENESS = {"sim": -10, "fc": -10, "companion": -5, "monitor": 5, "recorder": 5, "foxglove": 10}


def _set_priority(name: str) -> None:
    """This node's NICENESS; a refusal is said in its log (the run then measures the node at
    the priority it had), never passed over."""
    want = NICENESS.get(name, 0)
    try:
        os.nice(want)
    except OSError as exc:
        print(f"priority: {name} stays at nice {os.getpriority(os.PRIO_PROCESS, 0)} "
              f"(nice {want:+d} refused: {exc})", file=sys.stderr, flush=True)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ns", required=True, help="run namespace (keys under rig/<ns>/)")
    ap.add_argument("--connect", action="append", default=[], help="router endpoint")
    ap.add_argument("--run-dir", required=True, type=Path)
    ap.add_argument("--allow-remote", action="store_true")
    ap.add_argument("--zenoh-config", default="")
    return ap.parse_args(argv)


def _launcher_gone(ppid: int) -> bool:
    """Whether the launcher died. Its death signal (PR_SET_PDEATHSIG) comes when the thread
    that started us exits, which for a SIGKILLed launcher can be before its other threads:
    we are then still its child for a moment, but its main thread is already a zombie."""
    if os.getppid() != ppid:
        return True
    try:
        with open(f"/proc/{ppid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state in ("Z", "X")


def _remove_run_secrets(run_dir: Path) -> None:
    """The launcher died (SIGKILL) without removing the run's credentials: whoever outlives it
    removes them -- only the run's own `secrets/` (a shared RIG_SECRETS folder is kept)."""
    own = run_dir / "secrets"
    cred = os.environ.get("RIG_ZENOH_CREDENTIALS", "")
    if not cred or Path(cred).parent != own:
        return
    for p in own.glob("*"):
        p.unlink(missing_ok=True)
    try:
        own.rmdir()
        log(f"removed {own} (the launcher could not)")
    except OSError:
        pass  # another survivor did


def run_node(name: str, body: Callable[[NodeContext], None], argv: list[str] | None = None) -> None:
    """Set up a node process, run `body(ctx)`, and exit 0 on a clean stop, 3 on failure."""
    _die_with_parent()
    _set_priority(name)
    args = parse_args(argv)
    ppid = os.getppid()
    ctx_holder: list[NodeContext] = []

    def on_signal(signum: int, _frame: object) -> None:
        if ctx_holder:
            ctx_holder[0].stopping = True
        else:
            sys.exit(0)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        profile = load_profile(args.run_dir / "profile.yaml")
        if "rig.jit" in sys.modules:  # this node has kernels: load them (the launcher compiled them) before its loop
            sys.modules["rig.jit"].warm(all_modules=False)
        with Bus(args.ns, name, connect=args.connect, allow_remote=args.allow_remote,
                 config_file=args.zenoh_config or None) as bus:
            ctx = NodeContext(name=name, ns=args.ns, profile=profile, run_dir=args.run_dir, bus=bus)
            ctx_holder.append(ctx)
            log(f"{name} started (pid {os.getpid()}, ns {args.ns}, router {args.connect})")
            ctx.beat(force=True)
            body(ctx)
            if _launcher_gone(ppid):
                log("launcher gone; stopped")
                _remove_run_secrets(args.run_dir)
            log(f"{name} stopped")
    except RigError as exc:
        log(f"error: {exc}")
        print(f"{name}: {exc}", file=sys.stderr, flush=True)
        sys.exit(NODE_FAILED)
