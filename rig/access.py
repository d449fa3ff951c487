"""Who may publish what, and the per-run secrets that prove who is who (no zenoh import here).

    secrets = RunSecrets.create(run_dir / "secrets", ROLES)      # rig up, before any node
    env["RIG_ZENOH_CREDENTIALS"] = str(secrets.node_file("fc"))  # each node: its own file
    router_cfg = router_security(ns, secrets)                    # dict for rig.bus.open_router

Every `rig up` run is authenticated and access-controlled by default, with nothing to set up:
- zenoh user/password authentication (`transport/auth/usrpwd`): the launcher makes a random
  password per role per run. The router's dictionary and each role's credentials are files of
  mode 0600 in `<run>/secrets/` (mode 0700). A node gets the *path* of its file in its
  environment (`RIG_ZENOH_CREDENTIALS`), never the password on its command line, where `ps`
  would show it. A client without a valid user and password is refused when it connects.
  The dictionary is deleted when the run ends.
- zenoh access control keyed on those usernames, from the one table below (`PUBLISHES`):
  each role may put only on its own keys under `rig/<ns>/`; everyone may subscribe, query
  and declare liveliness, and receive everything. A put on another role's key is dropped at
  the router (default deny).
- the egress toward the recorder and the live view (OFF_CONTROL_PATH) is congestion-
  controlled `drop` at the router (`qos/network` overwrite keyed on their zenoh ids, which
  the launcher fixes per run), so a stalled recorder loses its own messages (seq gaps in its
  recording) instead of blocking the router for the others.

Why user/password and not TLS or a unix socket: usrpwd works on the loopback TCP endpoint
every node already uses and on the multi-host TCP path, needs no certificate generation,
and gives the ACL a per-node subject (`usernames`). A unix socket would authenticate nobody
per node (any process of the user may connect, so no per-role ACL). Per-run TLS would need
a CA and a certificate per node for every run. The multi-host mutual-TLS profile
(`tls_config` + `companion_acl`, tests/test_security.py) still works on top of this.
"""

from __future__ import annotations

import json
import os
import secrets as _secrets
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig import registry
from rig.errors import RigError

CREDENTIALS_ENV = "RIG_ZENOH_CREDENTIALS"
"""A node's own credential file (JSON: zenoh config fragment), set by the launcher."""
SECRETS_ENV = "RIG_SECRETS"
"""A credentials folder to use instead of fresh ones: for `rig up --connect` on another host,
the desktop run's `secrets/` folder (copied over); for the desktop's `rig up`, a folder made
once with `python -m rig.access DIR` and shared with the other hosts (kept after the run)."""

PUBLISHES: dict[str, tuple[str, ...]] = registry.acl_table()
"""Who may put what (keys under `rig/<ns>/`), from rig/registry.py: each node its own topics,
event and heartbeat. `rig` is the launcher (start command, its events, the emulated UART's
stats). `fuzz` (rig/fuzz.py) and `replay` (`rig replay --connect`) are the user's own
fault-injection and playback tools: they may put anywhere, but only with the run's
credentials, which only the user can read. `viewer` (a live view, a test's observer) reads
everything and puts nothing."""

ROLES = tuple(PUBLISHES)
MAVLINK_KEY_FILE = "mavlink.key"
"""The run's MAVLink 2 signing key (32 bytes, hex) in the secrets folder (rig/mavlink/trust.py)."""
OFF_PATH_RCVBUF = 4 * 1024 * 1024
"""SO_RCVBUF of the recorder's and live view's links (Linux doubles it; capped by
net.core.rmem_max): ~10 s of a normal run's traffic."""
OFF_CONTROL_PATH = registry.OFF_CONTROL_PATH
"""Consumers of every topic that must never slow the others down: the router drops toward
them when they do not keep up (`drop_qos`), keyed on the zenoh id the launcher fixes for them."""

_READS = ["declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
          "declare_liveliness_subscriber", "liveliness_query"]


def _password() -> str:
    return _secrets.token_urlsafe(24)


def _zid() -> str:
    """A zenoh id: 128-bit hex, lowercase, no leading zero."""
    return "1" + _secrets.token_hex(15)


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)


@dataclass
class RunSecrets:
    """One run's credentials: a password per role, and the fixed zenoh ids of the roles off
    the control path (OFF_CONTROL_PATH)."""

    folder: Path
    passwords: dict[str, str] = field(default_factory=dict)
    zids: dict[str, str] = field(default_factory=dict)

    @property
    def recorder_zid(self) -> str:
        return self.zids.get("recorder", "")

    @classmethod
    def create(cls, folder: Path, roles: tuple[str, ...] = ROLES) -> RunSecrets:
        folder = Path(folder)
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        os.chmod(folder, 0o700)
        s = cls(folder, {r: _password() for r in roles},
                {r: _zid() for r in roles if r in OFF_CONTROL_PATH})
        _write_private(s.dictionary_file, "".join(f"{u}:{p}\n" for u, p in s.passwords.items()))
        for role in roles:
            _write_private(s.node_file(role), json.dumps(s.client_config(role)))
        # the MAVLink signing key of the run's fc, companion and (optionally) ground station
        _write_private(folder / MAVLINK_KEY_FILE, _secrets.token_hex(32))
        return s

    @classmethod
    def load(cls, folder: Path) -> RunSecrets:
        """Credentials made earlier (`python -m rig.access DIR`, for a multi-host rig whose
        hosts share them): refused unless the folder is the user's alone (mode 0700)."""
        folder = Path(folder)
        try:
            mode = folder.stat().st_mode & 0o777
            lines = (folder / "router.txt").read_text().split()
            zids = {r: json.loads((folder / f"{r}.json").read_text())["id"]
                    for r in OFF_CONTROL_PATH if (folder / f"{r}.json").is_file()}
        except (OSError, ValueError, KeyError) as exc:
            raise RigError(f"{SECRETS_ENV}={folder}: not a credentials folder ({exc})") from None
        if mode & 0o077:
            raise RigError(f"{SECRETS_ENV}={folder}: mode {mode:o}, must be 0700 (it holds passwords)")
        return cls(folder, dict(line.split(":", 1) for line in lines), zids)

    @property
    def dictionary_file(self) -> Path:
        return self.folder / "router.txt"

    def node_file(self, role: str) -> Path:
        return self.folder / f"{role}.json"

    def client_config(self, role: str) -> dict[str, Any]:
        conf: dict[str, Any] = {"transport": {"auth": {"usrpwd": {
            "user": role, "password": self.passwords[role]}}}}
        if role in self.zids:
            conf["id"] = self.zids[role]
            # a large fixed receive buffer: a reader that pauses (GIL, zstd, a stall) is
            # absorbed by its socket before the router's queue toward it fills and drops
            conf["transport"]["link"] = {"tcp": {"so_rcvbuf": OFF_PATH_RCVBUF}}
        return conf

    def remove(self) -> None:
        """Delete every secret (the run is over; nothing may connect any more)."""
        for p in self.folder.glob("*"):
            p.unlink(missing_ok=True)
        try:
            self.folder.rmdir()
        except OSError:
            pass


def role_of(node: str) -> str:
    """The role whose credentials a node uses (a tagged monitor `monitor_b` is a monitor)."""
    return "monitor" if node.startswith("monitor") else node


def table_acl(ns: str, roles: tuple[str, ...] = ROLES,
              publishes: dict[str, tuple[str, ...]] | None = None) -> dict[str, Any]:
    """Zenoh `access_control` from PUBLISHES: default deny; per role, ingress put/delete on its
    own keys only; for all, reads and liveliness anywhere, and egress of every put (so every
    node receives everything it subscribes to). Zenoh gives deny precedence over allow, so
    only allow rules are used."""
    table = publishes or PUBLISHES
    everything = ["rig/**", "@/**"]
    rules: list[dict[str, Any]] = [
        {"id": "reads", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": _READS, "key_exprs": everything},
        {"id": "receive", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete"], "key_exprs": everything},
    ]
    subjects, policies = [], []
    for role in roles:
        own = ["reads", "receive"]
        if table[role]:
            rules.append({"id": f"{role}_puts", "permission": "allow", "flows": ["ingress"],
                          "messages": ["put", "delete"],
                          "key_exprs": [f"rig/{ns}/{t}" for t in table[role]]})
            own.append(f"{role}_puts")
        subjects.append({"id": role, "usernames": [role]})
        policies.append({"id": f"{role}_policy", "rules": own, "subjects": [role]})
    return {"access_control": {"enabled": True, "default_permission": "deny", "rules": rules,
                               "subjects": subjects, "policies": policies}}


ROUTER_QUEUE_BATCHES = 16
"""Batches (64 KiB each, allocated lazily) per priority in each of the router's tx queues:
zenoh's maximum, instead of its default 2, so a short stall of the router's own tx task or
of the recorder's reading is absorbed rather than dropped."""
DROP_WAIT_US = 1_000
"""How long the router waits for room in the recorder's full queue before it drops (zenoh's
default). It blocks the router's routing for the others once per congestion episode (zenoh
then drops at once until the queue drains): 10 ms showed as a 12-14 ms latency blip at the
stall's onset in tests/test_bus.py::test_stalled_recorder_and_the_control_path."""


def drop_qos(zids: list[str]) -> dict[str, Any]:
    """`qos/network`: everything the router sends to the recorder (and the live view) is congestion-controlled
    `drop`, whatever the publisher asked for, after DROP_WAIT_US. A stalled recorder then
    loses its own messages (counted as seq gaps in its recording) instead of blocking every
    publisher's path (up to rig.bus.BLOCK_CLOSE_US, after which zenoh closes the link)."""
    return {"qos": {"network": [{
        "id": "off_control_path_drops", "zids": list(zids), "messages": ["put", "delete"],
        "flows": ["egress"], "key_exprs": ["rig/**"],
        "overwrite": {"congestion_control": "drop"}}]},
        "transport": {"link": {"tx": {"queue": {
            "size": {"real_time": ROUTER_QUEUE_BATCHES, "data": ROUTER_QUEUE_BATCHES},
            "congestion_control": {"drop": {"wait_before_drop": DROP_WAIT_US}}}}}}}


def router_security(ns: str, s: RunSecrets, *, acl: bool = True) -> dict[str, Any]:
    """The router's config fragment: the usrpwd dictionary, the table's ACL (unless the
    user's own zenoh config brings one), and the recorder's drop path."""
    qos = drop_qos(list(s.zids.values()))
    conf: dict[str, Any] = {"qos": qos["qos"], "transport": {
        "auth": {"usrpwd": {"dictionary_file": str(s.dictionary_file)}}, **qos["transport"]}}
    if acl:
        conf.update(table_acl(ns))
    return conf


def load_client_config(path: str | Path) -> dict[str, Any]:
    """A credential file written by RunSecrets (a zenoh config fragment)."""
    return json.loads(Path(path).read_text())


__all__ = [
    "CREDENTIALS_ENV",
    "PUBLISHES",
    "ROLES",
    "SECRETS_ENV",
    "RunSecrets",
    "load_client_config",
    "drop_qos",
    "role_of",
    "router_security",
    "table_acl",
]


def main(argv: list[str] | None = None) -> None:
    """`python -m rig.access DIR`: make a credentials folder for RIG_SECRETS."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m rig.access DIR", file=sys.stderr)
        sys.exit(2)
    s = RunSecrets.create(Path(args[0]))
    print(f"credentials for {', '.join(s.passwords)} in {s.folder} (mode 0700)")


if __name__ == "__main__":
    main()
