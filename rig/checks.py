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
