"""The only module that imports zenoh: sessions, keys, publishers, subscriptions, liveliness.

Topology: `rig up` hosts a Zenoh *router* listening on a loopback port; every node is a
*client* that connects to it. Multicast scouting and gossip are off, so nothing is ever
discovered or announced beyond the endpoints named here; by default they are all
`tcp/127.0.0.1:<port>`. A companion on another host connects to the desktop's router the
same way (`rig up --only companion --connect tcp/<desktop>:<port>`).

Usage in a node::

    with Bus(ns="run42", node="fc", connect=["tcp/127.0.0.1:7447"]) as bus:
        state = bus.subscribe("sim/state", SimState)
        actuators = bus.publisher("fc/actuators", ActuatorMotors, control=True)
        bus.announce()                      # liveliness token: rig/run42/alive/fc
        while running:
            msg = state.wait(timeout=0.1)   # blocks on the queue, never in a callback
            ...
            actuators.put(ActuatorMotors(stamp_ns=..., control=[...]))

Callbacks only enqueue raw bytes; decoding happens in the node's own thread, where a
malformed payload is dropped and counted per key (`Subscription.bad`).
"""

from __future__ import annotations

import ipaddress
import json
from pathlib import Path
import queue
import socket
import time
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import msgspec
import zenoh

from rig.errors import RigError
from rig.messages import Message, decoder_for, encode

M = TypeVar("M", bound=Message)

LOOPBACK = "127.0.0.1"


def free_port(host: str = LOOPBACK) -> int:
    """A TCP port that is free on `host` right now (for the router's listening endpoint)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def key(ns: str, topic: str) -> str:
    """The Zenoh key of a topic in run `ns`: `rig/<ns>/<topic>`."""
    return f"rig/{ns}/{topic}"


def check_endpoints(endpoints: list[str], allow_remote: bool, what: str) -> None:
    """Refuse a non-loopback endpoint unless explicitly allowed (one-line RigError)."""
    if allow_remote:
        return
    for ep in endpoints:
        if not _is_loopback_endpoint(ep):
            raise RigError(f"{what}: endpoint {ep!r} is not loopback; pass --listen/--connect "
                           "to allow it")


def _is_loopback_endpoint(endpoint: str) -> bool:
    host = endpoint.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    if host in ("localhost", "::1"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a DNS name: it could resolve anywhere
        return False


def make_config(
    mode: str,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    config_file: str | None = None,
    allow_remote: bool = False,
) -> zenoh.Config:
    """A Zenoh config with scouting off and only the endpoints given.

    Any endpoint that is not loopback is refused unless `allow_remote` (the `--listen` /
    `--connect` flags of `rig up` set it), so no traffic leaves the host by accident.
    """
    listen, connect = list(listen or []), list(connect or [])
    if not allow_remote:
        for ep in listen + connect:
            if not _is_loopback_endpoint(ep):
                raise RigError(
                    f"zenoh: endpoint {ep!r} is not loopback; pass --listen/--connect to allow it"
                )
    if config_file:
        if not Path(config_file).is_file():
            raise RigError(f"zenoh.config_file: {config_file}: no such file")
        try:
            conf = zenoh.Config.from_file(config_file)
        except (zenoh.ZError, ValueError, OSError) as exc:
            raise RigError(f"zenoh.config_file: {config_file}: {str(exc).splitlines()[0]}") from None
    else:
        conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    if mode == "client":
        # Keep retrying the router for a while, so node start order does not matter.
        conf.insert_json5("connect/timeout_ms", "10000")
        conf.insert_json5("connect/exit_on_failure", "true")
    return conf


@dataclass
class Subscription(Generic[M]):
    """A typed inbox fed by a Zenoh callback that only enqueues `(bytes, recv_ns)`."""

    topic: str
    msg_type: type[M]
    maxsize: int
    received: int = 0
    bad: int = 0
    overflow: int = 0
    last_error: str = ""
    _queue: queue.Queue[tuple[bytes, int]] = field(init=False)
    _decoder: msgspec.json.Decoder[M] = field(init=False)

    def __post_init__(self) -> None:
        self._queue = queue.Queue(maxsize=self.maxsize)
        self._decoder = decoder_for(self.msg_type)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        item = (sample.payload.to_bytes(), time.time_ns())
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            # Latest-value semantics: drop the oldest, keep the newest.
            self.overflow += 1
            try:
                self._queue.get_nowait()
                self._queue.put_nowait(item)
            except (queue.Empty, queue.Full):
                pass

    def _decode(self, raw: bytes) -> M | None:
        self.received += 1
        try:
            msg = self._decoder.decode(raw)
            msg.validate()
            return msg
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError, TypeError) as exc:
            self.bad += 1
            self.last_error = str(exc).splitlines()[0][:200]
            return None

    def wait(self, timeout: float | None) -> M | None:
        """Block up to `timeout` s for the next valid message (None on timeout)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                raw, _ = self._queue.get(timeout=remaining)
            except queue.Empty:
                return None
            msg = self._decode(raw)
            if msg is not None:
                return msg

    def drain(self) -> list[M]:
        """All valid messages waiting now, oldest first (never blocks)."""
        out: list[M] = []
        while True:
            try:
                raw, _ = self._queue.get_nowait()
            except queue.Empty:
                return out
            msg = self._decode(raw)
            if msg is not None:
                out.append(msg)

    def latest(self) -> M | None:
        """The newest valid message waiting now, discarding older ones."""
        msgs = self.drain()
        return msgs[-1] if msgs else None


class Publisher(Generic[M]):
    """Stamps `seq` and `sent_ns` on every message and puts it as JSON."""

    def __init__(self, pub: zenoh.Publisher, topic: str) -> None:
        self._pub = pub
        self.topic = topic
        self.seq = 0

    def put(self, msg: M) -> None:
        msg.seq = self.seq
        msg.sent_ns = time.time_ns()
        self.seq += 1
        self._pub.put(encode(msg))


@dataclass
class RawSample:
    """A message as the recorder sees it: key, payload bytes, receive wall time."""

    key: str
    payload: bytes
    recv_ns: int


class Bus:
    """One node's Zenoh session: typed publishers and subscriptions under `rig/<ns>/`."""

    def __init__(
        self,
        ns: str,
        node: str,
        *,
        connect: list[str] | None = None,
        listen: list[str] | None = None,
        mode: str = "client",
        config_file: str | None = None,
        allow_remote: bool = False,
    ) -> None:
        self.ns = ns
        self.node = node
        conf = make_config(
            mode, listen=listen, connect=connect, config_file=config_file, allow_remote=allow_remote
        )
        try:
            self._session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise RigError(f"zenoh: cannot open a session for {node}: {exc}") from None
        self._subs: list[tuple[Subscription[Any], Any]] = []
        self._pubs: list[Any] = []
        self._tokens: list[Any] = []
        self._closed = False

    # -- context manager: a session is always closed -------------------------------------
    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for tok in self._tokens:
            _undeclare(tok)
        for _, zsub in self._subs:
            _undeclare(zsub)
        for pub in self._pubs:
            _undeclare(pub)
        self._session.close()

    # -- typed pub/sub ------------------------------------------------------------------
    def publisher(self, topic: str, msg_type: type[M], *, control: bool = False) -> Publisher[M]:
        """A publisher for `topic`.

        control=True: express (no batching) at real-time priority; otherwise data priority.
        Both are reliable and block under congestion rather than drop: every message must
        reach the recorder (zero seq gaps). Latest-value semantics for control live on the
        receiving side (`Subscription.latest()`, bounded inboxes that drop the oldest).
        """
        del msg_type  # the type documents the topic; encoding is by the message itself
        if control:
            zpub = self._session.declare_publisher(
                key(self.ns, topic),
                express=True,
                priority=zenoh.Priority.REAL_TIME,
                congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE,
            )
        else:
            zpub = self._session.declare_publisher(
                key(self.ns, topic),
                priority=zenoh.Priority.DATA,
                congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE,
            )
        self._pubs.append(zpub)
        return Publisher(zpub, topic)

    def subscribe(self, topic: str, msg_type: type[M], *, maxsize: int = 64) -> Subscription[M]:
        """A typed inbox for `topic` (oldest dropped beyond `maxsize`)."""
        sub: Subscription[M] = Subscription(topic, msg_type, maxsize)
        zsub = self._session.declare_subscriber(key(self.ns, topic), sub._on_sample)
        self._subs.append((sub, zsub))
        return sub

    def subscribe_raw(self, pattern: str = "**", maxsize: int = 0) -> queue.Queue[RawSample]:
        """Every sample under `rig/<ns>/<pattern>`, undecoded, for the recorder (unbounded)."""
        inbox: queue.Queue[RawSample] = queue.Queue(maxsize=maxsize)

        def on_sample(sample: zenoh.Sample) -> None:
            inbox.put(RawSample(str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

        zsub = self._session.declare_subscriber(key(self.ns, pattern), on_sample)
        self._subs.append((Subscription(pattern, Message, 1), zsub))
        return inbox

    def put_raw(self, topic: str, payload: bytes) -> None:
        """Put bytes on a topic as-is (replay, fault injection)."""
        self._session.put(key(self.ns, topic), payload)

    def bad_counts(self) -> dict[str, int]:
        """Malformed messages dropped, per subscribed topic."""
        return {s.topic: s.bad for s, _ in self._subs if s.bad}

    # -- presence -----------------------------------------------------------------------
    def announce(self) -> None:
        """Declare this node's liveliness token `rig/<ns>/alive/<node>`."""
        self._tokens.append(self._session.liveliness().declare_token(key(self.ns, f"alive/{self.node}")))

    def alive(self, timeout: float = 1.0) -> set[str]:
        """Names of the nodes whose liveliness token is present now."""
        found: set[str] = set()
        for reply in self._session.liveliness().get(key(self.ns, "alive/*"), timeout=timeout):
            if reply.ok is not None:
                found.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        return found


def _undeclare(entity: Any) -> None:
    try:
        entity.undeclare()
    except Exception:  # noqa: BLE001 - closing twice or after the session died is harmless
        pass


def open_router(ns: str, listen: list[str], *, config_file: str | None = None,
                allow_remote: bool = False) -> Bus:
    """The run's router (hosted by `rig up`): the endpoint every node connects to."""
    return Bus(ns, "rig", listen=listen, mode="router", config_file=config_file,
               allow_remote=allow_remote)


def wait_for(predicate: Any, timeout: float, interval: float = 0.05) -> bool:
    """Poll `predicate()` until true or `timeout` s pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())


__all__ = ["Bus", "Publisher", "Subscription", "RawSample", "open_router", "free_port", "key",
           "make_config", "wait_for"]
