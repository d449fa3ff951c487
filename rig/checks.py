"""The checks `rig` makes on its command line before anything starts: one line each (RigError,
exit 2) naming the flag and what was wrong."""

from __future__ import annotations

import argparse
import math
import os
import re
from pathlib import Path

from rig.errors import RigError

NS_PATTERN = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
"""A run namespace is one Zenoh key segment without wildcards (`*`, `$`) or separators."""
ENDPOINT_PATTERN = re.compile(
    r"^(tcp|udp|tls|quic|ws)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):([0-9]{1,5})(#[^\s]*)?$"
    r"|^unixsock-stream/[^\s\x00]+$")
"""A Zenoh locator: <protocol>/<host>:<port> (or unixsock-stream/<path>)."""


def check_out(out: Path) -> None:
    """--out must be (or become) a writable directory; checked before anything starts."""
    if out.exists() and not out.is_dir():
        raise RigError(f"--out {out}: not a directory")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise RigError(f"--out {out}: {probe} is not writable")


HOST_TAG_PATTERN = re.compile(r"^[A-Za-z0-9_]{1,32}$")
"""A host tag names a key segment (`monitor_<tag>/...`): letters, digits and _, no wildcard."""


def check_writable(folder: Path, flag: str) -> None:
    """An output folder must be (or become) a writable directory: checked before any work, so
    a read-only place is one line and nothing half-written."""
    if folder.exists() and not folder.is_dir():
        raise RigError(f"{flag} {folder}: not a directory")
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise RigError(f"{flag} {folder}: {probe} is not writable")


MIN_OPEN_FILES = 256
"""RLIMIT_NOFILE `rig up` needs. Measured: the launcher (with its router) holds 32 file
descriptors while flying, each node 18-19; 256 leaves room for the live view, the MAVLink
link and a multi-host rig's links. Below it the Zenoh runtime panics (exit 134) at some
socket; the default limit (1024) is above it."""


def check_open_files(minimum: int = MIN_OPEN_FILES) -> None:
    """Raise the soft RLIMIT_NOFILE to `minimum` if the hard limit allows, else one line."""
    import resource  # noqa: PLC0415 - Unix only, and only rig up needs it

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft >= minimum or soft == resource.RLIM_INFINITY:
        return
    if hard == resource.RLIM_INFINITY or hard >= minimum:
        resource.setrlimit(resource.RLIMIT_NOFILE, (minimum, hard))
        return
    raise RigError(f"open files limit {soft} (ulimit -n): rig up needs at least {minimum}; "
                   f"raise it (ulimit -n {minimum})")


CONNECT_WAIT_S = 8.0
"""How long `--connect` waits for the other host's router: both hosts' `rig up` are often
started together, and the desktop's takes a few seconds to listen."""


def check_reachable(endpoints: list[str], flag: str, timeout_s: float = 2.0,
                    wait_s: float = CONNECT_WAIT_S) -> None:
    """A `--connect` endpoint over TCP (tcp/, tls/, ws/) must answer a TCP connect within
    `wait_s` (refused connections are tried again): a router nobody runs is one line before
    anything starts, not a Zenoh timeout after the nodes."""
    import socket  # noqa: PLC0415 - only rig up --connect needs it
    import time  # noqa: PLC0415 - only rig up --connect needs it

    for ep in endpoints:
        m = ENDPOINT_PATTERN.match(ep)
        if not m or m.group(1) not in ("tcp", "tls", "ws"):
            continue  # udp/quic/unix: no cheap probe; Zenoh says it
        host, port = m.group(2).strip("[]"), int(m.group(3))
        deadline = time.monotonic() + wait_s
        while True:
            try:
                with socket.create_connection((host, port), timeout=timeout_s):
                    break
            except OSError as exc:
                if time.monotonic() < deadline:
                    time.sleep(0.25)
                    continue
                why = exc.strerror or type(exc).__name__.replace("Error", "").lower() or "no answer"
                raise RigError(f"{flag} {ep}: no router answers there within {wait_s:g} s ({why}); "
                               "start the other host's rig up first") from None


def check_ns(ns: str, flag: str = "--ns") -> None:
    if not NS_PATTERN.match(ns):
        raise RigError(f"{flag} {ns!r}: expected 1-64 letters, digits, _ or - (one key segment, "
                       "no wildcard)")


def check_endpoint_syntax(endpoints: list[str], what: str) -> None:
    for ep in endpoints:
        m = ENDPOINT_PATTERN.match(ep)
        port = m.group(3) if m else None
        if not m or (port is not None and not 0 <= int(port) <= 65535):
            raise RigError(f"{what}: {ep!r} is not a Zenoh endpoint (expected e.g. "
                           "tcp/127.0.0.1:7447)")


def check_up_flags(args: argparse.Namespace) -> None:
    if args.ns:
        check_ns(args.ns)
    if args.host_tag and not HOST_TAG_PATTERN.match(args.host_tag):
        raise RigError(f"--host-tag {args.host_tag!r}: expected 1-32 letters, digits or _ (it names "
                       "the key segment monitor_<tag>)")
    check_endpoint_syntax(args.listen, "--listen")
    check_endpoint_syntax(args.connect, "--connect")
    if args.lockstep:
        given = [f for f, v in (("--only", args.only), ("--except", args.except_),
                                ("--listen", args.listen), ("--connect", args.connect),
                                ("--host-tag", args.host_tag)) if v]
        if given:
            raise RigError(f"--lockstep runs every node in this one process: {', '.join(given)} "
                           "does not apply")
    elif args.no_compute_delay:
        raise RigError("--no-compute-delay: only with --lockstep")


def check_finite(value: float, flag: str, lo: float, hi: float) -> None:
    if not (math.isfinite(value) and lo < value <= hi):
        raise RigError(f"{flag}: expected a number > {lo:g} and <= {hi:g}, got {value!r}")
