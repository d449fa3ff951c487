"""Inboxes fed by the bus: a typed one per topic (`Subscription`), a raw one for the recorder,
the monitor and the live view (`RawInbox`). No zenoh here: rig/bus.py declares the zenoh
subscriber with `inbox.on_sample` as its callback.

The callback runs on zenoh's side and does as little as it can: it puts the zenoh sample
(the raw inbox also its receive time) on a `queue.SimpleQueue`, which is C, and drops the
oldest one beyond `maxsize`. Everything else happens in the node's own thread when it takes
the message: the payload bytes, one typed decode that is also the whole validation
(rig/messages.py: lengths, signs and finiteness are the struct's constraints, checked by
msgspec in C), and the seq gate (rig/seqgate.py, per publisher's zenoh source id). A
malformed payload or an implausible seq is dropped and counted per reason
(`Subscription.bad`, `.reasons`), never raised.

    sub = Subscription("sim/state", SimState, maxsize=4)   # Bus.subscribe makes these
    msg = sub.wait(timeout=0.1)     # the next valid message, or None
    msgs = sub.drain()              # every valid one waiting, oldest first
    pairs = sub.drain_keyed()       # the same as (zenoh key, message): who put it
    newest = sub.latest()           # the newest, discarding the older ones
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import msgspec

from rig.messages import Message, decoder_for
from rig.seqgate import SeqGate

M = TypeVar("M", bound=Message)


def source_of(sample: Any) -> str:
    """The publisher that stamped this sample (zenoh session id and entity id), '' if none."""
    si = sample.source_info
    return "" if si is None else str(si.source_id)


@dataclass
class Subscription(Generic[M]):
    """A typed inbox for one topic; see the module docstring. `key`: the topic's full zenoh
    key (what the seq gate is keyed by), if it has no wildcard."""

    topic: str
    msg_type: type[M]
    maxsize: int
    key: str = ""
    stamped: bool = False  # keep each sample's arrival time (monotonic ns): `drain_stamped`
    received: int = 0
    bad: int = 0
    overflow: int = 0  # samples dropped because `maxsize` newer ones were waiting
    last_error: str = ""
    reasons: dict[str, int] = field(default_factory=dict)  # why messages were dropped
    _queue: queue.SimpleQueue[Any] = field(init=False)
    _decoder: msgspec.json.Decoder[M] = field(init=False)
    gate: SeqGate = field(init=False)  # per (key, publisher): rig/seqgate.py

    def __post_init__(self) -> None:
        self._queue = queue.SimpleQueue()
        self._decoder = decoder_for(self.msg_type)
        self.gate = SeqGate()
        if "*" in self.key:
            self.key = ""  # a pattern: each sample's own key

    def on_sample(self, sample: Any) -> None:
        """The zenoh callback: enqueue, and drop the oldest beyond `maxsize` (latest-value
        semantics for a reader that fell behind)."""
        q = self._queue
        q.put((sample, time.monotonic_ns()) if self.stamped else sample)
        if 0 < self.maxsize < q.qsize():
            try:
                q.get_nowait()
                self.overflow += 1
            except queue.Empty:  # the reader took it meanwhile
                pass

    def _drop(self, reason: str, detail: str) -> None:
        self.bad += 1
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        self.last_error = detail[:200]

    def _take(self, sample: Any) -> M | None:
        """Decode (which validates) and gate one sample; None if it was dropped."""
        got = self._take_keyed(sample)
        return None if got is None else got[1]

    def _take_keyed(self, sample: Any) -> tuple[str, M] | None:
        """(key, message) of one sample, decoded and gated; None if it was dropped."""
        if self.stamped:
            sample = sample[0]
        self.received += 1
        try:
            msg = self._decoder.decode(sample.payload.to_bytes())
        except msgspec.DecodeError as exc:  # ValidationError is one
            self._drop("malformed", str(exc).splitlines()[0])
            return None
        key_expr = self.key or str(sample.key_expr)
        source = source_of(sample)
        reason = self.gate.check(key_expr, msg.seq, msg.sent_ns, source)
        if reason:
            self._drop(reason, f"{key_expr}: seq {msg.seq} from {source or 'no source id'}")
            return None
        return key_expr, msg

    def wait(self, timeout: float | None) -> M | None:
        """Block up to `timeout` s for the next valid message (None on timeout)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                sample = self._queue.get(timeout=remaining)
            except queue.Empty:
                return None
            msg = self._take(sample)
            if msg is not None:
                return msg

    def drain(self) -> list[M]:
        """All valid messages waiting now, oldest first (never blocks)."""
        out: list[M] = []
        get = self._queue.get_nowait
        while True:
            try:
                sample = get()
            except queue.Empty:
                return out
            msg = self._take(sample)
            if msg is not None:
                out.append(msg)

    def drain_keyed(self) -> list[tuple[str, M]]:
        """Like `drain`, with each message's zenoh key: the key a publisher put on is what the
        router's access control let it put on (rig/access.py), so it names the publisher's
        authenticated role, where a field inside the message is only what it says it is."""
        out: list[tuple[str, M]] = []
        get = self._queue.get_nowait
        while True:
            try:
                sample = get()
            except queue.Empty:
                return out
            got = self._take_keyed(sample)
            if got is not None:
                out.append(got)

    def drain_stamped(self) -> list[tuple[int, M]]:
        """Like `drain`, with each message's arrival time (monotonic ns); needs `stamped`."""
        out: list[tuple[int, M]] = []
        get = self._queue.get_nowait
        while True:
            try:
                item = get()
            except queue.Empty:
                return out
            msg = self._take(item)
            if msg is not None:
                out.append((item[1], msg))

    def latest(self) -> M | None:
        """The newest valid message waiting now, discarding older ones."""
        msgs = self.drain()
        return msgs[-1] if msgs else None


@dataclass(slots=True)
class RawSample:
    """A message as the recorder sees it: key, payload bytes, receive wall time."""

    key: str
    payload: bytes
    recv_ns: int
    source: str = ""  # the publisher's zenoh source id ('' if it stamped none)


class RawInbox:
    """Every sample under a key pattern, undecoded, stamped with its receive time in the
    callback (the recorder's MCAP log time: wall time that does not jump, see __init__). Reads
    like a `queue.Queue` of `RawSample`:
    `get_nowait()` (raises queue.Empty), `get(timeout=...)`, `empty()`, `qsize()`.
    Unbounded unless `maxsize` > 0 (then the oldest is dropped and counted in `overflow`)."""

    def __init__(self, maxsize: int = 0) -> None:
        self.maxsize = maxsize
        self.overflow = 0
        # the receive time: the wall clock as of now, advanced on CLOCK_MONOTONIC, so a step
        # of the host's clock (NTP) neither reorders the recording (MCAP log time) nor opens
        # a hole in it; only the latency against the senders' `sent_ns` shows the step
        self._wall_base_ns = time.time_ns() - time.monotonic_ns()
        self._queue: queue.SimpleQueue[tuple[Any, int]] = queue.SimpleQueue()

    def on_sample(self, sample: Any) -> None:
        """The zenoh callback: the sample and when it arrived."""
        q = self._queue
        q.put((sample, self._wall_base_ns + time.monotonic_ns()))
        if 0 < self.maxsize < q.qsize():
            try:
                q.get_nowait()
                self.overflow += 1
            except queue.Empty:
                pass

    @staticmethod
    def _raw(item: tuple[Any, int]) -> RawSample:
        sample, recv_ns = item
        return RawSample(str(sample.key_expr), sample.payload.to_bytes(), recv_ns, source_of(sample))

    def get_nowait(self) -> RawSample:
        return self._raw(self._queue.get_nowait())

    def get(self, block: bool = True, timeout: float | None = None) -> RawSample:
        return self._raw(self._queue.get(block, timeout))

    def empty(self) -> bool:
        return self._queue.empty()

    def qsize(self) -> int:
        return self._queue.qsize()


__all__ = ["RawInbox", "RawSample", "Subscription", "source_of"]
