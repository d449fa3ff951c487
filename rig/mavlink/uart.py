"""The emulated UART between the fc and the companion: two pseudo-terminals and a relay.

    relay = UartRelay(baud=921600, buffer_bytes=4096)
    relay.fc_path, relay.companion_path      # /dev/pts/N: open with pymavlink at any baud
    relay.start(); ...; relay.close()

A real UART moves at most baud/10 bytes/s each way (8N1: 10 bits a byte) and a sender whose
transmit buffer is full loses what does not fit. The relay does exactly that: it reads
everything either side writes at once (the sender never blocks, as a UART driver's ring
buffer), keeps it in a bounded per-direction buffer (a MAVLink frame that does not fit is
dropped whole and counted, as PX4 drops a message when its transmit buffer lacks room; bytes
that are not MAVLink pass through), and writes it to the other
side no faster than baud/10 bytes/s, in chunks of about 1 ms of line time. The slave ends
stay open here too (raw mode, no echo), so a node that has not opened its end yet, or has
closed it, never makes the other side fail.

`stats()` gives one LinkStats per direction ("fc->companion", "companion->fc"): offered load
(bytes/s the sender wrote), delivered bytes/s, drops, utilization = offered / capacity and
`saturated` (offered above 95 % of capacity, or anything dropped in the window).
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field

from rig.messages import LinkStats


def _frames(pending: bytearray) -> list[bytes]:
    """Cut whole MAVLink frames (v2 0xFD, v1 0xFE) off the front of `pending`; bytes that do
    not start a frame go one by one (garbage passes through, to be counted by the receiver)."""
    out: list[bytes] = []
    i = 0
    n = len(pending)
    while i < n:
        b = pending[i]
        if b == 0xFD:
            if n - i < 3:
                break
            size = 12 + pending[i + 1] + (13 if pending[i + 2] & 1 else 0)
        elif b == 0xFE:
            if n - i < 2:
                break
            size = 8 + pending[i + 1]
        else:
            j = i + 1
            while j < n and pending[j] not in (0xFD, 0xFE):
                j += 1
            out.append(bytes(pending[i:j]))
            i = j
            continue
        if n - i < size:
            break
        out.append(bytes(pending[i:i + size]))
        i += size
    del pending[:i]
    return out


@dataclass
class _Dir:
    name: str
    src: int  # master fd we read
    dst: int  # master fd we write
    buf: bytearray = field(default_factory=bytearray)
    pending: bytearray = field(default_factory=bytearray)  # bytes of a frame not complete yet
    offered: int = 0
    dropped_frames: int = 0
    delivered: int = 0
    dropped: int = 0
    tokens: float = 0.0
    win: tuple[int, int, int, int] = (0, 0, 0, 0)  # t_ns, offered, delivered, dropped


class UartRelay:
    def __init__(self, baud: int, buffer_bytes: int = 4096) -> None:
        self.baud = int(baud)
        self.rate = self.baud / 10.0  # bytes/s
        self.buffer_bytes = int(buffer_bytes)
        self._fds: list[int] = []
        fc_m, fc_s = os.openpty()
        co_m, co_s = os.openpty()
        self._fds += [fc_m, fc_s, co_m, co_s]
        for fd in (fc_s, co_s):
            tty.setraw(fd)
        for fd in (fc_m, co_m):
            os.set_blocking(fd, False)
        self.fc_path = os.ttyname(fc_s)
        self.companion_path = os.ttyname(co_s)
        now = time.time_ns()
        self._dirs = (_Dir("fc->companion", fc_m, co_m, win=(now, 0, 0, 0)),
                      _Dir("companion->fc", co_m, fc_m, win=(now, 0, 0, 0)))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.publish: Callable[[LinkStats], None] | None = None  # called once a second
        self.chunk = max(16, int(self.rate * 0.001))  # ~1 ms of line time

    # ------------------------------------------------------------------ the relay
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="uart-relay", daemon=True)
        self._thread.start()

    def _read(self, d: _Dir) -> None:
        while True:
            try:
                data = os.read(d.src, 65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # EIO: no slave open (cannot happen while we hold it)
                return
            if not data:
                return
            with self._lock:
                d.offered += len(data)
                d.pending += data
                for frame in _frames(d.pending):
                    if len(d.buf) + len(frame) <= self.buffer_bytes:
                        d.buf += frame
                    else:  # the transmit buffer is full: the whole message is lost (as PX4 does)
                        d.dropped += len(frame)
                        d.dropped_frames += 1

    def _write(self, d: _Dir, dt: float) -> None:
        d.tokens = min(d.tokens + dt * self.rate, 4.0 * self.chunk)  # jitter allowance
        n = min(int(d.tokens), len(d.buf))
        if n <= 0:
            return
        try:
            w = os.write(d.dst, bytes(d.buf[:n]))
        except (BlockingIOError, InterruptedError):
            w = 0  # the receiver's pty buffer is full: the bytes wait here (and may drop)
        except OSError:
            w = 0
        with self._lock:
            del d.buf[:w]
            d.delivered += w
        d.tokens -= w

    def _run(self) -> None:
        last = time.monotonic()
        next_pub = last + 1.0
        fds = [d.src for d in self._dirs]
        while not self._stop.is_set():
            pending = any(d.buf for d in self._dirs)
            timeout = max(0.0005, self.chunk / self.rate) if pending else 0.05
            try:
                ready, _, _ = select.select(fds, [], [], timeout)
            except (OSError, ValueError):
                return
            for d in self._dirs:
                if d.src in ready:
                    self._read(d)
            now = time.monotonic()
            dt, last = now - last, now
            for d in self._dirs:
                self._write(d, dt)
            if now >= next_pub:
                next_pub = now + 1.0
                pub = self.publish
                if pub is not None:
                    for st in self.stats():
                        try:
                            pub(st)
                        except Exception:  # noqa: BLE001 - a closed bus must not stop the relay
                            pass

    # ------------------------------------------------------------------ reporting
    def stats(self) -> list[LinkStats]:
        """One LinkStats per direction over the window since the previous call."""
        now = time.time_ns()
        out = []
        with self._lock:
            for d in self._dirs:
                t0, off0, del0, drop0 = d.win
                dt = max(1e-9, (now - t0) / 1e9)
                off_r, del_r = (d.offered - off0) / dt, (d.delivered - del0) / dt
                dropped_w = d.dropped - drop0
                util = off_r / self.rate
                sat = util > 0.95 or dropped_w > 0
                detail = (f"offered {off_r / 1e3:.2f} kB/s, delivered {del_r / 1e3:.2f} kB/s, capacity "
                          f"{self.rate / 1e3:.2f} kB/s ({self.baud} baud, 10 bits a byte): "
                          f"{util * 100:.0f} % of capacity, {dropped_w} B dropped in {dt:.1f} s "
                          f"({d.dropped_frames} frames dropped in all)")
                out.append(LinkStats(side="uart", url=d.name, window_s=dt, tx_bytes=d.delivered,
                                     rx_bytes=d.offered, tx_msgs=0, rx_msgs=0, tx_bytes_per_s=del_r,
                                     rx_bytes_per_s=off_r, tx_msgs_per_s=0.0, rx_msgs_per_s=0.0,
                                     bad_frames=0, unknown_msgs=0, ignored_msgs=0,
                                     seq_gaps=d.dropped_frames,
                                     dropped_bytes=d.dropped, capacity_bytes_per_s=self.rate,
                                     utilization=util, saturated=sat, detail=detail))
                d.win = (now, d.offered, d.delivered, d.dropped)
        return out

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds = []

    def __enter__(self) -> UartRelay:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
