"""The MAVLink link's settings checked before anything starts (one line each, exit 2).

    check_link_fields(profile)   # in load_profile: baud, URL ports (no host needed)
    check_link_host(profile)     # in `rig up`: the serial device exists and is a terminal

A baud that the serial driver has no constant for, a URL port outside 1-65535, a device
that is missing, a regular file or /dev/null used to reach the fc as exit 3 after the nodes
had started (the fc's open or bind failed); they are refused here instead.
"""

from __future__ import annotations

import os
import re
import stat
import termios
from typing import Any

from rig.errors import ProfileError, RigError

STANDARD_BAUDS = tuple(sorted(int(name[1:]) for name in dir(termios)
                              if re.fullmatch(r"B\d+", name) and int(name[1:]) > 0))
"""The rates termios has a constant for (B300 ... B4000000 on Linux): a UART takes no other."""
_PORT = re.compile(r":(\d+)$")


def check_link_fields(p: Any) -> None:
    """Profile-level rules of `link.*` (ProfileError, one line)."""
    ln = p.link
    if ln.baud not in STANDARD_BAUDS:
        near = min(STANDARD_BAUDS, key=lambda b: abs(b - ln.baud))
        raise ProfileError(f"link.baud: {ln.baud} is not a standard baud rate (nearest {near}; "
                           f"{STANDARD_BAUDS[0]} ... {STANDARD_BAUDS[-1]})")
    for key in ("fc_url", "companion_url", "gcs_url"):
        url = getattr(ln, key)
        m = _PORT.search(url) if url and not url.startswith("/") else None
        if m and not 1 <= int(m.group(1)) <= 65535:
            raise ProfileError(f"link.{key}: port {m.group(1)} in {url!r} is outside 1-65535")


def check_link_host(p: Any, nodes: tuple[str, ...]) -> None:
    """`link.device` on this host, if the fc (or companion) here opens it (RigError)."""
    ln = p.link
    if ln.mode != "mavlink" or ln.transport != "uart" or not ln.device or not {"fc", "companion"} & set(nodes):
        return
    dev = ln.device
    try:
        st = os.stat(dev)
    except OSError as exc:
        raise RigError(f"link.device {dev}: {exc.strerror}") from None
    if not stat.S_ISCHR(st.st_mode):
        kind = "regular file" if stat.S_ISREG(st.st_mode) else "non-character file"
        raise RigError(f"link.device {dev}: not a serial device (a {kind})")
    try:
        fd = os.open(dev, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as exc:
        raise RigError(f"link.device {dev}: cannot open it ({exc.strerror})") from None
    try:
        if not os.isatty(fd):
            raise RigError(f"link.device {dev}: a character device but not a terminal (a serial port "
                           "or pty is)")
    finally:
        os.close(fd)
