"""A pymavlink connection with the counters a link report needs (the only I/O in rig/mavlink
besides the UART relay). Non-blocking: `poll()` returns what has arrived, never waits.

    gate = TrustGate(peers={(1, 191)}, key=key)         # rig/mavlink/trust.py; None: admit all
    io = MavIO.open("udpin:127.0.0.1:14540", source_system=1, source_component=1, side="fc",
                    gate=gate, bind="127.0.0.1")
    for msg in io.poll(): ...          # decoded, trusted messages; the rest counted in gate.refused
    io.send(msg)                       # a pymavlink message object (signed if the gate has a key)
    stats = io.stats(time.time_ns())   # LinkStats over the window since the last call

UDP is this module's own socket (`UdpLink`), not pymavlink's: bound to `bind` (127.0.0.1
unless the profile opens it), never SO_REUSEADDR (a port another run holds is an error, not
a shared port), `udpout` answers only to its destination and `udpin` only to the address of
the newest trusted frame (never to whoever sent last). Each `poll` is bounded (frames parsed,
datagrams read, time), so a flood costs the caller at most that budget; what the kernel then
drops from the full socket queue is counted exactly (SO_RXQ_OVFL).
"""

from __future__ import annotations

import ipaddress
import os
import socket
import termios
import time
import tty
from dataclasses import dataclass, field
from typing import Any

from rig.errors import RigError
from rig.mavlink.px4 import mavlink, mavutil
from rig.mavlink.trust import TrustGate, keep_time, sign_outgoing
from rig.messages import LinkStats

NET_PREFIXES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:")
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)  # Linux: the socket's drop count on each datagram
UNLOCK_AFTER_S = 3.0
"""A listening (udpin) end locks onto the first sender the gate trusts; silent this long, it
listens to all again (a peer restarted on another port is heard again)."""
RCVBUF = 1 << 18
"""The socket queue (Linux doubles it; capped by net.core.rmem_max): a burst of genuine frames
is absorbed; a flood fills it and the kernel drops the rest (counted: `queue overflow`)."""
MAX_FRAMES, MAX_DATAGRAMS, MAX_POLL_S = 100, 256, 0.0003
"""One poll's budget: frames parsed, datagrams read, wall time. The fc polls once a state
(250 Hz) after its actuators are out, so a flood delays no output and costs it <= 7.5 % of a
core (its genuine traffic is ~1 frame a state); the kernel drops the rest, counted."""


def udp_bound(url: str, bind: str) -> tuple[str, int]:
    """The local address a UdpLink binds for `url`: udpin its own host:port, udpout `bind`:0."""
    kind, host, port = url.split(":")
    return (host, int(port)) if kind in ("udpin", "udp") else (bind, 0)


def check_port_free(url: str, what: str, bind: str = "127.0.0.1") -> None:
    """Refuse (one line) a udpin endpoint whose port is already bound (another run, or a client)."""
    addr = udp_bound(url, bind)
    if addr[1] == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(addr)
        except OSError as exc:
            raise RigError(f"{what}: {url!r}: UDP port {addr[1]} on {addr[0]} is in use "
                           f"({exc.strerror}); another run or program holds it") from None


def check_url(url: str, what: str, allow_remote: bool = False) -> None:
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
        if not ok and not allow_remote:
            raise RigError(f"{what}: {url!r}: host is not loopback (this rig keeps MAVLink on 127.0.0.1; "
                           "use a serial device for real hardware, or link.bind with rig up --listen)")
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


class UdpLink(mavutil.mavfile):  # type: ignore[misc]
    """A UDP MAVLink socket as a pymavlink connection (for sending; `poll` reads it).

    udpout:H:P: bound to (bind, ephemeral) and connected to H:P: it sends there and the
    kernel hands it datagrams from H:P only (others are refused with ICMP, never queued).
    udpin:H:P: bound to H:P, takes datagrams from anyone (the gate decides) and answers only
    `reply_to`: the address of the newest frame the gate trusted (MavIO sets it), so nothing
    is ever sent to an untrusted sender."""

    def __init__(self, url: str, bind: str, source_system: int, source_component: int) -> None:
        kind, host, port = url.split(":")
        self.kind = kind
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
            self.sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
            self.sock.bind(udp_bound(url, bind))
        except OSError as exc:
            self.sock.close()
            raise RigError(f"mavlink: cannot bind {url} ({exc.strerror})") from None
        self.sock.setblocking(False)
        self.dest: tuple[str, int] | None = None
        if kind == "udpout":
            self.dest = (socket.gethostbyname(host), int(port))
            # connected: the kernel delivers datagrams from the destination only, so a flood
            # from any other address never reaches this socket (nothing to read or count)
            self.sock.connect(self.dest)
        self.reply_to: tuple[str, int] | None = None
        self.locked_s = 0.0  # udpin: when it locked onto its peer (0: listening to all)
        self.kernel_drops = 0  # datagrams the kernel dropped from the full queue (SO_RXQ_OVFL)
        self.unsent = 0  # udpin: frames not sent because no trusted peer was heard yet
        self._cmsg = socket.CMSG_SPACE(4)
        mavutil.mavfile.__init__(self, self.sock.fileno(), url, source_system=source_system,
                                 source_component=source_component)

    def local(self) -> tuple[str, int]:
        return self.sock.getsockname()  # type: ignore[no-any-return]

    def lock(self, peer: tuple[str, int]) -> None:
        """udpin: from now on this socket is point to point with `peer` (a trusted sender):
        the kernel refuses every other source, as for udpout."""
        self.sock.connect(peer)
        self.dest = self.reply_to = peer
        self.locked_s = time.monotonic()

    def unlock(self) -> None:
        """udpin: the locked peer went silent (restarted on a new port?): listen to all again,
        on the same port (a connected UDP socket cannot be unconnected in Python: reopen it)."""
        addr = self.sock.getsockname()
        old = self.sock
        new = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        new.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
        new.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
        old.close()
        new.bind(addr)
        new.setblocking(False)
        self.sock, self.fd = new, new.fileno()
        self.dest = None
        self.kernel_drops = 0

    def recv_datagram(self) -> tuple[bytes, tuple[str, int]] | None:
        try:
            data, anc, _flags, addr = self.sock.recvmsg(65535, self._cmsg)
        except (BlockingIOError, InterruptedError):
            return None
        except ConnectionRefusedError:  # an ICMP for an earlier send: nobody listens yet
            return b"", ("", 0)
        for level, typ, val in anc:
            if level == socket.SOL_SOCKET and typ == SO_RXQ_OVFL and len(val) >= 4:
                self.kernel_drops = int.from_bytes(val[:4], "little")
        return data, addr

    def recv(self, n: int | None = None) -> bytes:  # pymavlink API; MavIO reads recv_datagram
        got = self.recv_datagram()
        return got[0] if got else b""

    def write(self, buf: bytes) -> int:
        to = self.dest if self.kind == "udpout" else self.reply_to
        if to is None:
            self.unsent += 1
            return 0
        try:
            return self.sock.sendto(bytes(buf), to)
        except OSError:  # nobody listening yet (ECONNREFUSED), or a full send buffer
            return 0

    def close(self) -> None:
        self.sock.close()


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
    gate: TrustGate | None = None  # None: every well-formed frame is trusted
    tx_msgs: int = 0
    rx_msgs: int = 0
    bad_frames: int = 0
    unknown_msgs: int = 0
    ignored_msgs: int = 0  # set by the owner (its endpoint's ignored count)
    seq_gaps: int = 0
    last_bad: str = ""
    rx_raw_bytes: int = 0
    _last_seq: dict[tuple[int, int], int] = field(default_factory=dict)
    _win: _Window | None = None
    _tail: bytes = b""
    _drops0: int = 0
    _parser: Any = None
    _trusted_s: float = 0.0

    @classmethod
    def open(cls, url: str, *, source_system: int, source_component: int, side: str,
             baud: int = 921600, capacity_bytes_per_s: float = 0.0, gate: TrustGate | None = None,
             bind: str = "127.0.0.1", allow_remote: bool = False) -> MavIO:
        check_url(url, f"mavlink ({side})", allow_remote)
        try:
            if url.startswith("/"):
                conn = TtyLink(url, baud, source_system, source_component)
            elif url.startswith(("udpin:", "udpout:", "udp:")):
                conn = UdpLink(url.replace("udp:", "udpin:", 1) if url.startswith("udp:") else url,
                               bind, source_system, source_component)
            else:
                conn = mavutil.mavlink_connection(url, source_system=source_system,
                                                  source_component=source_component,
                                                  autoreconnect=True, dialect="common")
        except RigError:
            raise
        except Exception as exc:  # noqa: BLE001 - pymavlink raises whatever the OS says
            raise RigError(f"mavlink ({side}): cannot open {url}: {exc}") from None
        conn.mav.robust_parsing = True
        if gate is not None and gate.key is not None:
            # link id: one per signing stream of ours (fc 1, gcs 2, companion 3)
            sign_outgoing(conn.mav, gate.key, {"fc": 1, "gcs": 2}.get(side, 3))
        io = cls(conn, url, side, capacity_bytes_per_s, gate or TrustGate(set(), None, side, any_sender=True))
        io._parser = mavlink.MAVLink(None)
        io._parser.robust_parsing = True
        return io

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001 - closing a dead link is harmless
            pass

    @property
    def refused(self) -> dict[str, int]:
        return dict(self.gate.refused) if self.gate is not None else {}

    def poll(self, limit: int = MAX_FRAMES, max_datagrams: int = MAX_DATAGRAMS,
             max_s: float = MAX_POLL_S) -> list[Any]:
        """The trusted, decoded messages waiting now, within the budget (at most `limit`
        parsed, `max_datagrams` read, `max_s` spent); every refused or dropped frame counted."""
        frames: list[bytes] = []
        gate = self.gate
        assert gate is not None
        t_end = time.perf_counter() + max_s
        if isinstance(self.conn, UdpLink):
            for _ in range(max_datagrams):
                got = self.conn.recv_datagram()
                if got is None:
                    break
                data, addr = got
                if not data:
                    continue
                self.rx_raw_bytes += len(data)
                if self.conn.dest is not None and addr != self.conn.dest:
                    gate.refuse_unread("foreign address", 1, _sysid(data))
                    continue
                mine = gate.admit(data)
                if mine:
                    self._trusted_s = time.monotonic()
                    if self.conn.kind != "udpout" and self.conn.dest is None:
                        self.conn.lock(addr)
                frames.extend(mine)
                if len(frames) >= limit or time.perf_counter() > t_end:
                    break
            if (self.conn.kind != "udpout" and self.conn.dest is not None
                    and time.monotonic() - self._trusted_s > UNLOCK_AFTER_S):
                self.conn.unlock()
                self._drops0 = 0
            drops = self.conn.kernel_drops - self._drops0
            if drops > 0:  # the full socket queue: datagrams never read, sender unknown
                gate.refuse_unread("queue overflow", drops)
                self._drops0 = self.conn.kernel_drops
        else:
            for _ in range(max_datagrams):
                try:
                    data = self.conn.recv(65536)  # all that is there (pymavlink asks for a frame's worth)
                except (OSError, ValueError) as exc:  # a peer that went away (tcp) or a dead pty
                    self.last_bad = str(exc)[:100]
                    break
                if not data:
                    break
                data = bytes(data)
                self.rx_raw_bytes += len(data)
                buf = self._tail + data
                cut = _whole_frames(buf)
                self._tail = buf[cut:][-4096:]
                frames.extend(gate.admit(buf[:cut]))
                if len(frames) >= limit or time.perf_counter() > t_end:
                    break
        if len(frames) > limit:
            for f in frames[limit:]:
                gate.refuse_unread("over budget", 1, _sysid(f))
            del frames[limit:]
        self.bad_frames = gate.malformed + gate.bad_crc
        self.unknown_msgs = gate.unknown
        return self._decode(frames)

    def _decode(self, frames: list[bytes]) -> list[Any]:
        out: list[Any] = []
        for fr in frames:
            try:
                msgs = self._parser.parse_buffer(fr) or []
            except Exception as exc:  # noqa: BLE001 - pymavlink's MAVError and struct errors
                self.bad_frames += 1
                self.last_bad = str(exc)[:100]
                continue
            for m in msgs:
                if m.get_type() in ("BAD_DATA",) or m.get_type().startswith("UNKNOWN_"):
                    self.bad_frames += 1
                    self.last_bad = str(getattr(m, "reason", m.get_type()))[:100]
                    continue
                self.rx_msgs += 1
                key = (m.get_srcSystem(), m.get_srcComponent())
                seq = m.get_seq()
                last = self._last_seq.get(key)
                if last is not None:
                    gap = (seq - last - 1) % 256
                    # a jump of more than half the window is a reordered or repeated frame
                    # (or a sender that does not count), not 200 lost ones
                    self.seq_gaps += gap if gap < 128 else 0
                self._last_seq[key] = seq
                out.append(m)
        return out

    def send(self, msg: Any) -> None:
        if self.conn.mav.signing.sign_outgoing:
            keep_time(self.conn.mav)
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
        return int(self.rx_raw_bytes)

    def stats(self, wall_ns: int | None = None, *, latency_ms: float = 0.0, latency_n: int = 0,
              detail: str = "", refused: dict[str, int] | None = None) -> LinkStats:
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
                       saturated=util > 0.95, latency_ms=latency_ms, latency_n=latency_n, detail=detail,
                       refused=dict(refused) if refused is not None else self.refused)
        self._win = _Window(now, self.tx_bytes, self.rx_bytes, self.tx_msgs, self.rx_msgs)
        return st


def _sysid(data: bytes) -> int | str:
    """The sender's system id in a frame's header (for counting), "?" if it is not a frame."""
    if len(data) >= 6 and data[0] == 0xFD:
        return data[5]
    if len(data) >= 4 and data[0] == 0xFE:
        return data[3]
    return "?"


def _whole_frames(buf: bytes) -> int:
    """How much of a serial buffer is whole frames or garbage (the rest waits for more bytes)."""
    i, n = 0, len(buf)
    while i < n:
        b = buf[i]
        if b == 0xFD:
            if i + 3 > n:
                return i
            size = 12 + buf[i + 1] + (13 if buf[i + 2] & 1 else 0)
        elif b == 0xFE:
            if i + 2 > n:
                return i
            size = 8 + buf[i + 1]
        else:
            i += 1
            continue
        if i + size > n:
            return i
        i += size
    return n
