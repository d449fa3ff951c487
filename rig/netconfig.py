"""Where the bus may listen and connect, and the config fragments for a multi-host rig
(TLS, the companion's access rules): plain data, no zenoh (rig/bus.py turns it into a
session).

    check_endpoints(["tcp/127.0.0.1:7447"], allow_remote=False, what="--connect")
    key("run42", "sim/state")                      # "rig/run42/sim/state"
    write_zenoh_config("desktop.json5", tls_config(ca, cert, key_file), companion_acl())

Secure by default: an endpoint that is not loopback is refused unless a flag
(`--listen` / `--connect`, i.e. `allow_remote`) says so, so no traffic leaves the host by
accident.
"""

from __future__ import annotations

import ipaddress
import json
import socket
from pathlib import Path
from typing import Any

from rig.access import PUBLISHES
from rig.errors import RigError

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
        if not is_loopback_endpoint(ep):
            raise RigError(f"{what}: endpoint {ep!r} is not loopback; pass --listen/--connect "
                           "to allow it")


def is_loopback_endpoint(endpoint: str) -> bool:
    """Whether a zenoh endpoint (`tcp/127.0.0.1:7447`, `tls/localhost:7447`) is on this host."""
    host = endpoint.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    if host in ("localhost", "::1"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a DNS name: it could resolve anywhere
        return False


def leaves(d: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """`{"a": {"b": 1}}` -> `[("a/b", 1)]`; lists and scalars are leaves (zenoh config paths)."""
    out: list[tuple[str, Any]] = []
    for k, v in d.items():
        path = f"{prefix}/{k}" if prefix else k
        if isinstance(v, dict) and v:
            out += leaves(v, path)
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


__all__ = ["BLOCK_CLOSE_US", "COMPANION_PUBLISHES", "LEASE_MS", "LOOPBACK", "check_endpoints",
           "companion_acl", "free_port", "is_loopback_endpoint", "key", "leaves", "tls_config",
           "write_zenoh_config"]
