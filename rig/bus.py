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
malformed payload is dropped and counted per key (`Subscription.bad`), and so is one whose
seq is not plausible for its publisher (rig/seqgate.py: every `Publisher.put` stamps zenoh
source info, so the gate is per publisher, not per key).

Security (rig/access.py): `rig up`'s router takes only clients with the run's credentials
(user/password per role; a node finds its file through $RIG_ZENOH_CREDENTIALS), lets each
role put only on its own keys, and never waits for the recorder (its egress drops).
"""

from __future__ import annotations

import ipaddress
import json
import os
from pathlib import Path
import queue
import socket
import time
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import msgspec
import zenoh

from rig.access import CREDENTIALS_ENV, PUBLISHES, load_client_config
from rig.errors import RigError
from rig.messages import Message, decoder_for, encode
from rig.seqgate import MAX_FIRST_SEQ, MAX_SEQ_JUMP, SeqGate

M = TypeVar("M", bound=Message)

LOOPBACK = "127.0.0.1"
BLOCK_CLOSE_US = 300_000
"""A link that has blocked a publisher this long (0.3 s) is closed rather than stalling the
router: zenoh's default is 5 s, which a hovering quadrotor does not survive."""
LEASE_MS = 3000
"""A peer silent this long is gone (zenoh's default is 10 s)."""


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
        for path, value in _leaves(frag):
            conf.insert_json5(path, json.dumps(value))
    if mode == "client":
        # Keep retrying the router for a while, so node start order does not matter.
        conf.insert_json5("connect/timeout_ms", "10000")
        conf.insert_json5("connect/exit_on_failure", "true")
    return conf


def _leaves(d: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """`{"a": {"b": 1}}` -> `[("a/b", 1)]`; lists and scalars are leaves."""
    out: list[tuple[str, Any]] = []
    for k, v in d.items():
        path = f"{prefix}/{k}" if prefix else k
        if isinstance(v, dict) and v:
            out += _leaves(v, path)
        else:
            out.append((path, v))
    return out


def tls_config(ca: str | Path, cert: str | Path, key_file: str | Path, *, mtls: bool = True) -> dict[str, Any]:
    """Zenoh 1.x `transport/link/tls` settings: this side's certificate and key (used both to
    listen and to connect) and the CA that signs the peers'. `mtls`: both sides must present
    a certificate signed by `ca` (a client without one cannot connect)."""
    ca, cert, key_file = str(ca), str(cert), str(key_file)
    return {"transport": {"link": {"tls": {
        "root_ca_certificate": ca,
        "listen_certificate": cert, "listen_private_key": key_file,
        "connect_certificate": cert, "connect_private_key": key_file,
        "enable_mtls": mtls, "verify_name_on_connect": True,
    }}}}


COMPANION_PUBLISHES = PUBLISHES["companion"]
"""What a companion may put on the bus: its row of the one table (rig/access.py)."""


def companion_acl(*, companion_cn: str = "companion",
                  trusted_cns: tuple[str, ...] = ("desktop", "sim", "fc", "monitor", "recorder", "rig"),
                  ns: str = "*", may_publish: tuple[str, ...] = COMPANION_PUBLISHES) -> dict[str, Any]:
    """Zenoh 1.x `access_control` for the router (default deny; zenoh gives deny precedence
    over allow, so each subject gets only allow rules):
    - subjects whose TLS certificate common name is in `trusted_cns`: everything;
    - the companion (`companion_cn`): put only on `may_publish` (under rig/<ns>/), and
      subscribe / query / liveliness anywhere (it must see fc/odometry); any other put from
      it is refused at the router.
    Anyone else (no certificate or another CN) can do nothing."""
    keys = [key(ns, t) for t in may_publish]
    everything = ["rig/**", "@/**"]
    reads = ["declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
             "declare_liveliness_subscriber", "liveliness_query"]
    return {"access_control": {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {"id": "all", "permission": "allow", "flows": ["ingress", "egress"],
             "messages": ["put", "delete", *reads], "key_exprs": everything},
            {"id": "companion_puts", "permission": "allow", "flows": ["ingress", "egress"],
             "messages": ["put", "delete"], "key_exprs": keys},
            {"id": "companion_reads", "permission": "allow", "flows": ["ingress", "egress"],
             "messages": reads, "key_exprs": everything},
            {"id": "to_companion", "permission": "allow", "flows": ["egress"],
             "messages": ["put", "delete"], "key_exprs": everything},
        ],
        "subjects": [{"id": "trusted", "cert_common_names": list(trusted_cns)},
                     {"id": "companion", "cert_common_names": [companion_cn]}],
        "policies": [{"id": "trusted_policy", "rules": ["all"], "subjects": ["trusted"]},
                     {"id": "companion_policy", "rules": ["companion_puts", "companion_reads",
                                                          "to_companion"],
                      "subjects": ["companion"]}],
    }}


def write_zenoh_config(path: str | Path, *parts: dict[str, Any]) -> Path:
    """Merge config fragments (tls_config, companion_acl, ...) into a JSON5 file for the
    profile's `zenoh.config_file` (merged under the rig's own settings by make_config)."""
    merged: dict[str, Any] = {}

    def merge(dst: dict[str, Any], src: dict[str, Any]) -> None:
        for k, v in src.items():
            if isinstance(v, dict) and isinstance(dst.get(k), dict):
                merge(dst[k], v)
            else:
                dst[k] = v
    for part in parts:
        merge(merged, part)
    p = Path(path)
    p.write_text(json.dumps(merged, indent=2))
    return p


def _source(sample: zenoh.Sample) -> str:
    """The publisher that stamped this sample (zenoh session id and entity id), '' if none."""
    si = sample.source_info
    return "" if si is None else str(si.source_id)


@dataclass
class Subscription(Generic[M]):
    """A typed inbox fed by a Zenoh callback that only enqueues `(bytes, recv_ns, key, source)`."""

    topic: str
    msg_type: type[M]
    maxsize: int
    received: int = 0
    bad: int = 0
    overflow: int = 0
    last_error: str = ""
    reasons: dict[str, int] = field(default_factory=dict)  # why messages were dropped
    _queue: queue.Queue[tuple[bytes, int, str, str]] = field(init=False)
    _decoder: msgspec.json.Decoder[M] = field(init=False)
    gate: SeqGate = field(init=False)  # per (key, publisher): rig/seqgate.py

    def __post_init__(self) -> None:
        self._queue = queue.Queue(maxsize=self.maxsize)
        self._decoder = decoder_for(self.msg_type)
        self.gate = SeqGate()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        item = (sample.payload.to_bytes(), time.time_ns(), str(sample.key_expr), _source(sample))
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

    def _drop(self, reason: str, detail: str) -> None:
        self.bad += 1
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        self.last_error = detail[:200]

    def _decode(self, raw: bytes, key_expr: str = "", source: str = "") -> M | None:
        self.received += 1
        try:
            msg = self._decoder.decode(raw)
            msg.validate()
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError, TypeError) as exc:
            self._drop("malformed", str(exc).splitlines()[0])
            return None
        reason = self.gate.check(key_expr, msg.seq, msg.sent_ns, source)
        if reason:
            self._drop(reason, f"{key_expr}: seq {msg.seq} from {source or 'no source id'}")
            return None
        return msg

    def wait(self, timeout: float | None) -> M | None:
        """Block up to `timeout` s for the next valid message (None on timeout)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                raw, _, key_expr, source = self._queue.get(timeout=remaining)
            except queue.Empty:
                return None
            msg = self._decode(raw, key_expr, source)
            if msg is not None:
                return msg

    def drain(self) -> list[M]:
        """All valid messages waiting now, oldest first (never blocks)."""
        out: list[M] = []
        while True:
            try:
                raw, _, key_expr, source = self._queue.get_nowait()
            except queue.Empty:
                return out
            msg = self._decode(raw, key_expr, source)
            if msg is not None:
                out.append(msg)

    def latest(self) -> M | None:
        """The newest valid message waiting now, discarding older ones."""
        msgs = self.drain()
        return msgs[-1] if msgs else None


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


@dataclass
class RawSample:
    """A message as the recorder sees it: key, payload bytes, receive wall time."""

    key: str
    payload: bytes
    recv_ns: int
    source: str = ""  # the publisher's zenoh source id ('' if it stamped none)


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
            inbox.put(RawSample(str(sample.key_expr), sample.payload.to_bytes(), time.time_ns(),
                                _source(sample)))

        zsub = self._session.declare_subscriber(key(self.ns, pattern), on_sample)
        self._subs.append((Subscription(pattern, Message, 1), zsub))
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


__all__ = ["Bus", "Publisher", "Subscription", "RawSample", "open_router", "free_port", "key",
           "make_config", "wait_for", "tls_config", "companion_acl", "write_zenoh_config",
           "config_has", "SeqGate", "MAX_FIRST_SEQ", "MAX_SEQ_JUMP"]
