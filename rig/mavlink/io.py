"""A pymavlink connection with the counters a link report needs (the only I/O in rig/mavlink
besides the UART relay). Non-blocking: `poll()` returns what has arrived, never waits.

    io = MavIO.open("udpin:127.0.0.1:14540", source_system=1, source_component=1, side="fc")
    for msg in io.poll(): ...          # decoded messages; BAD_DATA counted, not returned
    io.send(msg)                       # a pymavlink message object
    stats = io.stats(time.time_ns())   # LinkStats over the window since the last call
"""

from __future__ import annotations

import ipaddress
import os
import termios
import time
import tty
from dataclasses import dataclass, field
from typing import Any

from rig.errors import RigError
from rig.mavlink.px4 import mavutil
from rig.messages import LinkStats

NET_PREFIXES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:")


def check_url(url: str, what: str) -> None:
    """Refuse an endpoint that is not a loopback address or a device path (one-line error)."""
    if not url:
        raise RigError(f"{what}: empty MAVLink endpoint")
    if url.startswith(NET_PREFIXES):
        parts = url.split(":")
        if len(parts) != 3 or not parts[2].isdigit():
            raise RigError(f"{what}: {url!r} is not <kind>:<host>:<port>")
        host = parts[1]
        try:
            ok = host == "localhost" or ipaddress.ip_address(host).is_loopback
        except ValueError:
            ok = False
        if not ok:
            raise RigError(f"{what}: {url!r}: host is not loopback (this rig keeps MAVLink on 127.0.0.1; "
                           "use a serial device for real hardware)")
    elif not url.startswith("/"):
        raise RigError(f"{what}: {url!r}: expected udpin:/udpout:/tcp:/tcpin:<host>:<port> or a device path")


class TtyLink(mavutil.mavfile):  # type: ignore[misc]  # pymavlink's mavfile is untyped
    """A serial device (or pty) as a pymavlink connection, without pyserial: raw mode, the
    baud set with termios, non-blocking reads; a write the driver cannot take is dropped and
    counted (`tx_dropped`), as a full UART transmit buffer loses it."""

    def __init__(self, device: str, baud: int, source_system: int, source_component: int) -> None:
        speed = getattr(termios, f"B{int(baud)}", None)
        if speed is None:
            raise RigError(f"link.baud: {baud} is not a standard baud rate on this system")
        fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            tty.setraw(fd)
            attrs = termios.tcgetattr(fd)
            attrs[2] &= ~getattr(termios, "CRTSCTS", 0)
            attrs[2] |= termios.CLOCAL | termios.CREAD
            attrs[4] = attrs[5] = speed
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except termios.error:
            pass  # a pty accepts what it can; the relay does the throttling
        self.device = device
        self.baud = baud
        self.tx_dropped = 0
        mavutil.mavfile.__init__(self, fd, device, source_system=source_system,
                                 source_component=source_component)

    def recv(self, n: int | None = None) -> bytes:
        if n is None:
            n = self.mav.bytes_needed()
        try:
            return os.read(self.fd, max(1, n))
        except (BlockingIOError, InterruptedError):
            return b""

    def write(self, buf: bytes) -> int:
        data = bytes(buf)
        try:
            w = os.write(self.fd, data)
        except (BlockingIOError, InterruptedError):
            w = 0
        if w < len(data):
            self.tx_dropped += len(data) - w
        return w

    def close(self) -> None:
        try:
            os.close(self.fd)
        except OSError:
            pass


@dataclass
class _Window:
    t_ns: int
    tx_bytes: int = 0
    rx_bytes: int = 0
    tx_msgs: int = 0
    rx_msgs: int = 0


@dataclass
class MavIO:
    conn: Any
    url: str
    side: str
    capacity_bytes_per_s: float = 0.0  # baud / 10 on a UART, 0 on UDP/TCP
    tx_msgs: int = 0
    rx_msgs: int = 0
    bad_frames: int = 0
    unknown_msgs: int = 0
    ignored_msgs: int = 0  # set by the owner (its endpoint's ignored count)
    seq_gaps: int = 0
    last_bad: str = ""
    _last_seq: dict[tuple[int, int], int] = field(default_factory=dict)
    _win: _Window | None = None

    @classmethod
    def open(cls, url: str, *, source_system: int, source_component: int, side: str,
             baud: int = 921600, capacity_bytes_per_s: float = 0.0) -> MavIO:
        check_url(url, f"mavlink ({side})")
        try:
            if url.startswith("/"):
                conn = TtyLink(url, baud, source_system, source_component)
            else:
                conn = mavutil.mavlink_connection(url, source_system=source_system,
                                                  source_component=source_component,
                                                  autoreconnect=True, dialect="common")
        except RigError:
            raise
        except Exception as exc:  # noqa: BLE001 - pymavlink raises whatever the OS says
            raise RigError(f"mavlink ({side}): cannot open {url}: {exc}") from None
        conn.mav.robust_parsing = True
        return cls(conn, url, side, capacity_bytes_per_s)

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001 - closing a dead link is harmless
            pass

    def poll(self, limit: int = 500) -> list[Any]:
        """Every decoded message waiting now (at most `limit`); bad frames are counted."""
        out: list[Any] = []
        for _ in range(limit):
            try:
                m = self.conn.recv_msg()
            except (OSError, ValueError) as exc:  # a peer that went away (tcp) or a dead pty
                self.last_bad = str(exc)[:100]
                break
            if m is None:
                break
            mtype = m.get_type()
            if mtype.startswith("UNKNOWN_"):  # pymavlink's MAVLink_unknown: an id we cannot decode
                self.unknown_msgs += 1
                self.last_bad = mtype
                continue
            if mtype == "BAD_DATA":
                reason = str(getattr(m, "reason", ""))
                if "unknown MAVLink message ID" in reason:
                    self.unknown_msgs += 1
                else:
                    self.bad_frames += 1
                self.last_bad = reason[:100]
                continue
            self.rx_msgs += 1
            key = (m.get_srcSystem(), m.get_srcComponent())
            seq = m.get_seq()
            last = self._last_seq.get(key)
            if last is not None:
                self.seq_gaps += (seq - last - 1) % 256  # under heavy loss: a lower bound
            self._last_seq[key] = seq
            out.append(m)
        return out

    def send(self, msg: Any) -> None:
        try:
            self.conn.mav.send(msg)
            self.tx_msgs += 1
        except (OSError, ValueError) as exc:
            self.last_bad = f"send: {exc}"[:100]

    def send_all(self, msgs: list[Any]) -> None:
        for m in msgs:
            self.send(m)

    @property
    def tx_bytes(self) -> int:
        return int(self.conn.mav.total_bytes_sent)

    @property
    def rx_bytes(self) -> int:
        return int(self.conn.mav.total_bytes_received)

    def stats(self, wall_ns: int | None = None, *, latency_ms: float = 0.0, latency_n: int = 0,
              detail: str = "") -> LinkStats:
        """Counters since the link opened, rates over the window since the previous call."""
        now = time.time_ns() if wall_ns is None else int(wall_ns)
        w = self._win or _Window(now)
        dt = max(1e-9, (now - w.t_ns) / 1e9) if self._win else 0.0
        rate = (lambda a, b: (a - b) / dt) if dt > 0 else (lambda a, b: 0.0)
        txb, rxb = rate(self.tx_bytes, w.tx_bytes), rate(self.rx_bytes, w.rx_bytes)
        util = max(txb, rxb) / self.capacity_bytes_per_s if self.capacity_bytes_per_s > 0 else 0.0
        st = LinkStats(side=self.side, url=self.url, window_s=dt, tx_bytes=self.tx_bytes,
                       rx_bytes=self.rx_bytes, tx_msgs=self.tx_msgs, rx_msgs=self.rx_msgs,
                       tx_bytes_per_s=txb, rx_bytes_per_s=rxb,
                       tx_msgs_per_s=rate(self.tx_msgs, w.tx_msgs), rx_msgs_per_s=rate(self.rx_msgs, w.rx_msgs),
                       bad_frames=self.bad_frames, unknown_msgs=self.unknown_msgs,
                       ignored_msgs=self.ignored_msgs, seq_gaps=self.seq_gaps,
                       capacity_bytes_per_s=self.capacity_bytes_per_s, utilization=util,
                       saturated=util > 0.95, latency_ms=latency_ms, latency_n=latency_n, detail=detail)
        self._win = _Window(now, self.tx_bytes, self.rx_bytes, self.tx_msgs, self.rx_msgs)
        return st
