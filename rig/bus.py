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

Callbacks only enqueue the zenoh sample (rig/inbox.py); decoding happens in the node's own
thread, where a malformed payload is dropped and counted per key (`Subscription.bad`), and
so is one whose seq is not plausible for its publisher (rig/seqgate.py: every
`Publisher.put` stamps zenoh source info, so the gate is per publisher, not per key).
Endpoint policy, keys and the TLS / access-control fragments are plain data in
rig/netconfig.py; this module turns them into sessions.

Security (rig/access.py): `rig up`'s router takes only clients with the run's credentials
(user/password per role; a node finds its file through $RIG_ZENOH_CREDENTIALS), lets each
role put only on its own keys, and never waits for the recorder (its egress drops).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any, Generic, TypeVar

import zenoh

from rig.access import CREDENTIALS_ENV, load_client_config
from rig.errors import RigError
from rig.inbox import RawInbox, RawSample, Subscription
from rig.messages import Message, encode
from rig.netconfig import (
    BLOCK_CLOSE_US,
    COMPANION_PUBLISHES,
    LEASE_MS,
    LOOPBACK,
    check_endpoints,
    companion_acl,
    free_port,
    is_loopback_endpoint,
    key,
    leaves,
    tls_config,
    write_zenoh_config,
)
from rig.seqgate import MAX_FIRST_SEQ, MAX_SEQ_JUMP, SeqGate

M = TypeVar("M", bound=Message)


def make_config(
    mode: str,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    config_file: str | None = None,
    allow_remote: bool = False,
    credentials: str | None = None,
    extra: dict[str, Any] | None = None,
) -> zenoh.Config:
    """A Zenoh config with scouting off and only the endpoints given.

    `credentials`: a role's credential file (rig/access.py; a client's user/password, the
    recorder's fixed id); a client defaults to the file named by $RIG_ZENOH_CREDENTIALS,
    which `rig up` sets for every node. `extra`: config fragments set last (the router's
    dictionary, access control and QoS from rig.access.router_security).

    Any endpoint that is not loopback is refused unless `allow_remote` (the `--listen` /
    `--connect` flags of `rig up` set it), so no traffic leaves the host by accident.
    """
    listen, connect = list(listen or []), list(connect or [])
    if not allow_remote:
        for ep in listen + connect:
            if not is_loopback_endpoint(ep):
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
    # Every topic is reliable and blocks under congestion (the recorder must see every
    # message). A peer that stops reading (a cut link, a hung process) must not stall the
    # rest for long: a link blocked for BLOCK_CLOSE_US is closed, and a silent peer is
    # declared gone after LEASE_MS (keep-alives every LEASE_MS / 4).
    conf.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                      str(BLOCK_CLOSE_US))
    conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    conf.insert_json5("transport/link/tx/keep_alive", "4")
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    if mode == "client" and credentials is None:
        credentials = os.environ.get(CREDENTIALS_ENV) or None
    fragments = [extra or {}]
    if credentials:
        try:
            fragments.insert(0, load_client_config(credentials))
        except (OSError, ValueError) as exc:
            raise RigError(f"zenoh credentials: {credentials}: {exc}") from None
    for frag in fragments:
        for path, value in leaves(frag):
            conf.insert_json5(path, json.dumps(value))
    if mode == "client":
        # Keep retrying the router for a while, so node start order does not matter.
        conf.insert_json5("connect/timeout_ms", "10000")
        conf.insert_json5("connect/exit_on_failure", "true")
    return conf


class Publisher(Generic[M]):
    """Stamps `seq` and `sent_ns` on every message and puts it as JSON, with the zenoh source
    info (this publisher's global id, seq) that keys the receivers' seq gates."""

    def __init__(self, pub: zenoh.Publisher, topic: str) -> None:
        self._pub = pub
        self._id = pub.id
        self.topic = topic
        self.seq = 0

    def put(self, msg: M) -> None:
        msg.seq = seq = self.seq
        msg.sent_ns = time.time_ns()
        self.seq += 1
        self._pub.put(encode(msg), source_info=zenoh.SourceInfo(self._id, seq))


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
        credentials: str | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        self.ns = ns
        self.node = node
        conf = make_config(
            mode, listen=listen, connect=connect, config_file=config_file, allow_remote=allow_remote,
            credentials=credentials, extra=extra,
        )
        try:
            self._session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise RigError(f"zenoh: cannot open a session for {node}: {exc}") from None
        self._subs: list[tuple[Subscription[Any], Any]] = []
        self._raw_subs: list[Any] = []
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
        for zsub in [z for _, z in self._subs] + self._raw_subs:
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

    def subscribe(self, topic: str, msg_type: type[M], *, maxsize: int = 64,
                  stamped: bool = False) -> Subscription[M]:
        """A typed inbox for `topic` (oldest dropped beyond `maxsize`); `stamped`: it keeps
        each sample's arrival time too (`Subscription.drain_stamped`)."""
        k = key(self.ns, topic)
        sub: Subscription[M] = Subscription(topic, msg_type, maxsize, key=k, stamped=stamped)
        zsub = self._session.declare_subscriber(k, _direct(sub.on_sample))
        self._subs.append((sub, zsub))
        return sub

    def subscribe_raw(self, pattern: str = "**", maxsize: int = 0) -> RawInbox:
        """Every sample under `rig/<ns>/<pattern>`, undecoded, with its receive time, for the
        recorder, the monitor and the live view (unbounded unless `maxsize`)."""
        inbox = RawInbox(maxsize)
        zsub = self._session.declare_subscriber(key(self.ns, pattern), _direct(inbox.on_sample))
        self._raw_subs.append(zsub)
        return inbox

    def put_raw(self, topic: str, payload: bytes) -> None:
        """Put bytes on a topic as-is (replay, fault injection)."""
        self._session.put(key(self.ns, topic), payload)

    def bad_counts(self) -> dict[str, int]:
        """Bad messages dropped (malformed, stale or implausible seq), per subscribed topic."""
        return {s.topic: s.bad for s, _ in self._subs if s.bad}

    def bad_reasons(self) -> dict[str, dict[str, int]]:
        """Per subscribed topic: {reason: count} of dropped messages."""
        return {s.topic: dict(s.reasons) for s, _ in self._subs if s.reasons}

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


def _direct(on_sample: Any) -> zenoh.handlers.Callback[zenoh.Sample]:
    """A callback run on zenoh's receiving thread itself (`indirect=False`), not handed to a
    Python thread of zenoh's first: that hop is one more thread wake-up per sample (tens of
    microseconds of CPU on a VM, and latency). Safe because the inbox callbacks only put
    the sample on a `queue.SimpleQueue` (rig/inbox.py): they never block."""
    return zenoh.handlers.Callback(on_sample, indirect=False)


def _undeclare(entity: Any) -> None:
    try:
        entity.undeclare()
    except Exception:  # noqa: BLE001 - closing twice or after the session died is harmless
        pass


def open_router(ns: str, listen: list[str], *, config_file: str | None = None,
                allow_remote: bool = False, security: dict[str, Any] | None = None) -> Bus:
    """The run's router (hosted by `rig up`): the endpoint every node connects to.
    `security`: rig.access.router_security (authentication, access control, QoS)."""
    return Bus(ns, "rig", listen=listen, mode="router", config_file=config_file,
               allow_remote=allow_remote, extra=security)


def config_has(config_file: str, path: str) -> bool:
    """Whether a zenoh config file sets `path` to something (e.g. `access_control/enabled`)."""
    try:
        return zenoh.Config.from_file(config_file).get_json(path) not in (None, "null", "false", "[]")
    except (zenoh.ZError, ValueError, OSError):
        return False


def wait_for(predicate: Any, timeout: float, interval: float = 0.05) -> bool:
    """Poll `predicate()` until true or `timeout` s pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())


__all__ = ["Bus", "Publisher", "Subscription", "RawInbox", "RawSample", "open_router", "free_port",
           "key", "make_config", "wait_for", "tls_config", "companion_acl", "write_zenoh_config",
           "config_has", "check_endpoints", "SeqGate", "MAX_FIRST_SEQ", "MAX_SEQ_JUMP",
           "BLOCK_CLOSE_US", "LEASE_MS", "LOOPBACK", "COMPANION_PUBLISHES"]
