"""Watching a started rig: readiness, node deaths, stalls, the launcher's journal, the result.

    wait_ready(router, procs, timeout_s, result, interrupted)   # every liveliness token, or a failure
    supervise(profile, procs, result, interrupted, clock, stats, mon, say, t_start, ...)

A node's death is handled by the profile's `supervise` policy (restart, continue, or end the
run with exit 3); a node that stops making progress while alive (SIGSTOP, a deadlock) is
caught by the watchdog on its heartbeat's tick count (rig/watchdog.py): a `node_stalled`
event on `rig/event` (so in the recording), exit 3 naming the node. SIGINT / SIGTERM stop
the run cleanly: the result says "stopped by the user" with exit 128 + signal (130, 143).
What the launcher saw, and when, goes to `logs/rig.log`. Both fill a `LaunchResult`.
"""

from __future__ import annotations

import errno
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

from rig.bus import Bus
from rig.messages import Event
from rig.nodeproc import NodeProc
from rig.profile import Profile
from rig.watchdog import Watchdog, role_of_key

EXIT_OK, EXIT_VERDICT, EXIT_USAGE, EXIT_NODE_FAILED = 0, 1, 2, 3
NODE_IO_EXIT = 64
"""A node that ends on an I/O error (the recorder on a full disk) exits NODE_IO_EXIT + errno:
the launcher names the errno from the exit code alone (the node's log may be on that disk)."""


ROUTER_STALL_S = 0.5
"""A gap this long in the launcher's own 50 ms loop: the launcher, and the Zenoh router it
hosts, did not run (SIGSTOP of `rig up`, a host stall): every message between the nodes
waited for it. Named as such (a `router_stalled` event, the journal, the failure's reason),
so what follows is not blamed on a node alone. The watchdog already forgives its stalls."""


def exit_how(code: int) -> str:
    """How a node's process ended, in words (its errno for an I/O error exit)."""
    if code < 0:
        return f"killed by signal {-code}"
    e = code - NODE_IO_EXIT
    if 0 < e < 64 and e in errno.errorcode:
        return f"failed on an I/O error: {errno.errorcode[e]} ({os.strerror(e)})"
    return f"exited with code {code}"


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
    router_stalls: list[str] = field(default_factory=list)  # the launcher's own stalls (ROUTER_STALL_S)

    def name_router_stalls(self) -> None:
        """A failure after the router stalled says so: the stall may be its cause."""
        if self.router_stalls and self.exit_code not in (EXIT_OK,) and not self.stopped_by_user:
            self.reason = f"{self.reason} (after {'; '.join(self.router_stalls)})"


def wait_ready(router: Bus, procs: dict[str, NodeProc], timeout_s: float,
               result: LaunchResult, interrupted: dict[str, bool]) -> None:
    """Wait for every node's liveliness token; a node's exit, the timeout or a signal fails it."""
    deadline = time.monotonic() + timeout_s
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
    _fail(result, missing[0], f"timeout after {timeout_s:g} s waiting for "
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


def journal_line(path: Path | None, line: str) -> None:
    """One line with the Unix time in `logs/rig.log` (what the launcher saw, when)."""
    if path is None:
        return
    try:
        with open(path, "a") as f:
            f.write(f"{time.time():.3f} {line}\n")
    except OSError:
        pass


def supervise(profile: Profile, procs: dict[str, NodeProc], result: LaunchResult,
              interrupted: dict[str, bool], clock, stats, mon, say, t_start: float,
              events=None, restart=None, journal: Path | None = None, beats=None,
              dog: Watchdog | None = None, ns: str = "") -> None:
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
    last_loop = time.monotonic()
    while True:
        gap = time.monotonic() - last_loop
        last_loop = time.monotonic()
        if gap > ROUTER_STALL_S:
            line = (f"the launcher and its Zenoh router did not run for {gap:.2f} s at sim t={sim_t:.2f} s "
                    "(rig up stopped, or the host stalled): the nodes' messages waited")
            result.router_stalls.append(f"the router stalled for {gap:.2f} s at sim t={sim_t:.2f} s")
            say(line)
            journal_line(journal, line)
            if events is not None:
                events.put(Event(stamp_ns=round(sim_t * 1e9), node="rig", kind="router_stalled", detail=line))
        if interrupted["flag"]:
            _stopped(result, interrupted["signum"], f"at sim t={sim_t:.2f} s")
            journal_line(journal, result.reason)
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
            how = exit_how(code)
            line = f"node {name} {how} at sim t={sim_t:.2f} s"
            result.failures.append(line)
            journal_line(journal, "failed " + line)
            if events is not None:
                events.put(Event(stamp_ns=round(sim_t * 1e9), node="rig", kind="node_failed",
                                 detail=line))
            n = result.restarts.get(name, 0)
            if name in policy.restart and n < policy.max_restarts and restart is not None:
                say(f"{line}; restarting it ({n + 1}/{policy.max_restarts})")
                time.sleep(policy.restart_delay_s)
                restart(name)
                result.restarts[name] = n + 1
                journal_line(journal, f"restarted {name} ({n + 1})")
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
            for key, hb in beats.drain_keyed():  # by the key's authenticated role, not hb.node
                dog.beat(role_of_key(key, ns), hb.ticks, now)
            alive = {n for n, p in procs.items() if p.proc.poll() is None}
            for name, silent in dog.check(now, alive):
                line = (f"node {name} stalled: no progress for {silent:.2f} s (limit "
                        f"{dog.limits[name]:g} s) at sim t={sim_t:.2f} s")
                journal_line(journal, line)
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

