"""A companion that is any program: `nodes.companion.command: [argv...]`.

    check_companion(profile, model_file, mode, nodes)   # before anything starts (exit 2)
    env = companion_env(profile, run_dir, connect)      # what the program is handed
    run_external(ctx)                                   # the companion node's body

The companion node (nodes/companion.py) starts the program as its child, in its own
process group, so the rig supervises the program as one of its nodes:
- started: the node comes up (its liveliness token) once the program has run for
  STARTUP_S; a program that exits before that fails the start (exit 3, named);
- ready: it must talk within `nodes.companion.ready_timeout_s`: over MAVLink (`link.mode:
  mavlink`) its first message at the fc's companion endpoint (`mavlink/fc` rx count), over
  Zenoh its first `fc/setpoint`; else the run ends with exit 3;
- dead: the program's exit while flying ends the node with exit 3, naming the program
  and its exit code; stopped with the run (SIGTERM, then SIGKILL after the grace);
- measured: the monitor samples the program's process tree (%CPU, %RAM, RSS, its children
  included: rig/proctree.py) as `monitor/companion`.

How it connects (the variables `companion_env` sets; the one place to hand over more, e.g.
a MAVLink signing key):
- MAVLink: `RIG_MAVLINK_URL` (pymavlink form, e.g. `udpin:127.0.0.1:14540`) and
  `RIG_MAVSDK_URL` (MAVSDK's form, `udpin://127.0.0.1:14540`): the fc's companion endpoint.
  The fc records what it receives (`mavlink/setpoint`, `mavlink/fc`). With `link.signing`
  (the default) `RIG_MAVLINK_KEY_FILE` is the path of the run's signing key (unsigned frames
  are dropped; MAVSDK cannot sign: set `link.signing: false` and `link.companion_compid: 195`
  for it), and `RIG_MAVLINK_SYSID` / `RIG_MAVLINK_COMPID` the ids the fc takes commands from.
- Zenoh: `RIG_ZENOH_ENDPOINT` (the run's router), `RIG_NS` (the key prefix is `rig/<ns>/`),
  `RIG_ZENOH_CREDENTIALS` (the path of the companion's credential file: the run's ACL lets
  it put `fc/setpoint` and the companion's own keys); `rig.bus.Bus(ns, "companion",
  connect=[endpoint])` opens such a session.
Both: `RIG_RUN_DIR` (the run folder), `RIG_TS_S`, `RIG_DURATION_S`, `RIG_PROFILE` (its
resolved profile.yaml).

An external program has no compute model: lockstep cannot fly it (exit 2 before anything
starts), and the summary says that cause and margin are not available for it.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from rig.access import CREDENTIALS_ENV, MAVLINK_KEY_FILE
from rig.control.plugin import check_plugin, is_plugin
from rig.errors import RigError
from rig.messages import LinkStats, TrajectorySetpoint
from rig.node import NodeContext, log, parse_args
from rig.profile import Profile

STARTUP_S = 0.5
"""The program must stay up this long before the companion node reports ready."""
WHERE = "nodes.companion.command"
PDEATHSIG_SHIM = ("import ctypes, os, signal, sys; ctypes.CDLL(None).prctl(1, signal.SIGTERM); "
                  "os.execv(sys.argv[1], sys.argv[1:])")
"""Run argv[1:] with PR_SET_PDEATHSIG (1) = SIGTERM: the program dies with the companion node."""


def check_companion(profile: Profile, model_file: Path | None, mode: str, nodes: tuple[str, ...]) -> None:
    """Bad input before a flight: a plug-in that cannot be built, or a program that cannot run."""
    cfg = profile.nodes.companion
    if cfg.command:
        if mode == "lockstep":
            raise RigError(f"{WHERE}: lockstep cannot fly an external program (it has no compute "
                           "model); fly it in real time (rig up without --lockstep)")
        if "companion" in nodes:
            resolve_program(cfg.command)
    elif is_plugin(cfg.controller) and "companion" in nodes:
        check_plugin(profile, model_file)


def resolve_program(argv: list[str]) -> str:
    """The program's path (`argv[0]` on $PATH, or a path from the start directory)."""
    prog = argv[0]
    found = shutil.which(prog) if os.sep not in prog else (prog if os.access(prog, os.X_OK) else None)
    if found is None or not os.path.isfile(found):
        raise RigError(f"{WHERE}[0]: {prog!r}: no such program (not on $PATH, or not executable)")
    return os.path.abspath(found)


def companion_env(profile: Profile, run_dir: Path, ns: str, connect: list[str]) -> dict[str, str]:
    """The variables the program is handed (the only place; see the module docstring)."""
    env = {"RIG_RUN_DIR": str(run_dir), "RIG_TS_S": repr(profile.nodes.companion.ts_s),
           "RIG_DURATION_S": repr(profile.duration_s), "RIG_PROFILE": str(run_dir / "profile.yaml"),
           "RIG_NS": ns, "RIG_ZENOH_ENDPOINT": connect[0] if connect else ""}
    if profile.link.mode == "mavlink":
        from rig.mavlink.link import resolve  # noqa: PLC0415 - pymavlink only over MAVLink

        urls = resolve(profile, run_dir)
        env["RIG_MAVLINK_URL"] = urls.companion
        env["RIG_MAVSDK_URL"] = mavsdk_url(urls.companion, urls.baud)
    creds = os.environ.get(CREDENTIALS_ENV)
    if creds:
        env[CREDENTIALS_ENV] = creds  # the path of the companion's file, never the secret
        if profile.link.mode == "mavlink" and profile.link.signing:
            # the run's MAVLink 2 signing key (32 bytes), by path: sign with it, link id any
            env["RIG_MAVLINK_KEY_FILE"] = str(Path(creds).parent / MAVLINK_KEY_FILE)
        if profile.link.mode == "mavlink":  # the ids the fc takes commands from on this link
            env["RIG_MAVLINK_SYSID"] = str(profile.link.companion_sysid)
            env["RIG_MAVLINK_COMPID"] = str(profile.link.companion_compid)
    return env


def mavsdk_url(url: str, baud: int = 57600) -> str:
    """pymavlink's `udpin:H:P` as MAVSDK's `udpin://H:P` (tcp alike; a device `serial://DEV:BAUD`)."""
    kind, _, rest = url.partition(":")
    scheme = {"udpin": "udpin", "udpout": "udpout", "tcp": "tcpout", "tcpin": "tcpin"}.get(kind)
    return f"{scheme}://{rest}" if scheme else f"serial://{url}:{baud}"


class Program:
    """The user's process, in a process group of its own (its children die with it)."""

    def __init__(self, argv: list[str], env: dict[str, str], log_path: Path) -> None:
        self.argv = argv
        self.name = os.path.basename(argv[0])
        full = dict(os.environ)
        full.update(env)
        self.log = open(log_path, "ab")  # noqa: SIM115 - closed in stop()
        # its own process group (stop() signals the program and its children), and SIGTERM if
        # this node dies first, even by SIGKILL: the shim sets PR_SET_PDEATHSIG and execs the
        # program (same pid; a preexec_fn is unsafe beside the Zenoh session's threads)
        self.proc = subprocess.Popen([sys.executable, "-c", PDEATHSIG_SHIM, resolve_program(argv), *argv[1:]],
                                     stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=full, start_new_session=True)

    def died(self) -> str | None:
        """Why the program is gone (None while it runs)."""
        code = self.proc.poll()
        if code is None:
            return None
        how = f"killed by signal {-code}" if code < 0 else f"exited with code {code}"
        return f"companion program {self.name} (pid {self.proc.pid}) {how}"

    def stop(self, grace_s: float = 3.0) -> None:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except (ProcessLookupError, PermissionError):
                break
            try:
                self.proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                continue
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # what it left behind in its group
        except (ProcessLookupError, PermissionError):
            pass
        if self.proc.poll() is None:
            self.proc.wait(timeout=5)
        self.log.close()


def run_external(ctx: NodeContext) -> None:
    """The companion node's body when the companion is a program: see the module docstring."""
    prof = ctx.profile
    cfg = prof.nodes.companion
    env = companion_env(prof, ctx.run_dir, ctx.ns, parse_args().connect)
    prog = Program(cfg.command, env, ctx.run_dir / "logs" / "companion_program.log")
    log(f"companion program: {' '.join(cfg.command)} (pid {prog.proc.pid}); "
        f"{'MAVLink on ' + env['RIG_MAVLINK_URL'] if 'RIG_MAVLINK_URL' in env else 'Zenoh'}")
    (ctx.run_dir / "companion_program.pid").write_text(str(prog.proc.pid))
    try:
        t_end = time.monotonic() + STARTUP_S
        while time.monotonic() < t_end:
            if (why := prog.died()) is not None:
                raise RigError(f"{why} at start-up (its output: logs/companion_program.log)")
            ctx.beat()
            time.sleep(0.05)
        mavlink = prof.link.mode == "mavlink"
        heard = (ctx.bus.subscribe("mavlink/fc", LinkStats, maxsize=8) if mavlink
                 else ctx.bus.subscribe("fc/setpoint", TrajectorySetpoint, maxsize=8))
        ctx.bus.announce()
        ready_by = time.monotonic() + cfg.ready_timeout_s
        ready = False
        while not ctx.stopping:
            ctx.beat()
            if (why := prog.died()) is not None:
                raise RigError(f"{why} while flying (its output: logs/companion_program.log)")
            if not ready:
                msg = heard.latest()
                ready = msg is not None and (not mavlink or msg.rx_msgs > 0)  # type: ignore[union-attr]
                if ready:
                    ctx.event("program_ready", f"{prog.name} is talking "
                              f"({'MAVLink' if mavlink else 'fc/setpoint'})")
                elif time.monotonic() > ready_by:
                    raise RigError(f"companion program {prog.name} sent no "
                                   f"{'MAVLink message' if mavlink else 'fc/setpoint'} within "
                                   f"{cfg.ready_timeout_s:g} s ({WHERE}; ready_timeout_s)")
            time.sleep(0.05)
    finally:
        prog.stop()

