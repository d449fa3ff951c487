"""Where the MAVLink endpoints of a run are, and what `rig up` sets up for them.

    urls = resolve(profile, run_dir)       # in a node: LinkUrls(fc=..., companion=..., gcs=...)
    rt = start_link(profile, run_dir, nodes)   # in the launcher (None unless link.mode mavlink)
    rt.attach(router_bus); ...; rt.close()

- udp: `link.fc_url` / `link.companion_url`, or a free loopback port with the fc sending to the
  companion (`udpout:127.0.0.1:P` / `udpin:127.0.0.1:P`, PX4 SITL's layout).
- uart: `link.device` (a real serial device for the fc; the companion's device is
  `link.companion_url`), or, when `rig up` runs both fc and companion, an emulated pty pair
  throttled to `link.baud` (rig/mavlink/uart.py) whose stats go on `mavlink/uart`.
The launcher writes what it chose to `<run>/mavlink.json`; nodes read it from there.
"""

from __future__ import annotations

import ipaddress
import json
import socket
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from rig.errors import RigError
from rig.messages import LinkStats
from rig.profile import Profile

LINK_FILE = "mavlink.json"


@dataclass
class LinkUrls:
    fc: str
    companion: str
    gcs: str
    baud: int
    capacity_bytes_per_s: float  # 0: not limited (udp)
    transport: str
    bind: str = "127.0.0.1"  # where the UDP sockets bind (link.bind, checked by the launcher)

    @property
    def remote(self) -> bool:
        """Opened beyond loopback (link.bind with rig up --listen)."""
        return not _loopback(self.bind)


def _loopback(host: str) -> bool:
    try:
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def free_udp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def peer_url(url: str) -> str:
    """The other end of a pymavlink network URL (udpout <-> udpin, tcpin <-> tcp)."""
    kind, _, rest = url.partition(":")
    other = {"udpout": "udpin", "udpin": "udpout", "udp": "udpout", "tcpin": "tcp", "tcp": "tcpin"}
    if kind not in other:
        raise RigError(f"link.companion_url: cannot derive the peer of {url!r}; set it")
    return f"{other[kind]}:{rest}"


def _urls(profile: Profile, fc: str = "", companion: str = "") -> LinkUrls:
    ln = profile.link
    uart = ln.transport == "uart"
    if not fc:
        fc = ln.device if uart else ln.fc_url
    if not companion:
        companion = ln.companion_url or (peer_url(fc) if fc and not uart else "")
    return LinkUrls(fc=fc, companion=companion, gcs=ln.gcs_url, baud=ln.baud,
                    capacity_bytes_per_s=ln.baud / 10.0 if uart else 0.0, transport=ln.transport,
                    bind=ln.bind)


def resolve(profile: Profile, run_dir: Path | None) -> LinkUrls:
    """The endpoints for this run: `<run>/mavlink.json` if the launcher wrote one."""
    f = Path(run_dir) / LINK_FILE if run_dir is not None else None
    if f is not None and f.is_file():
        data = json.loads(f.read_text())
        return LinkUrls(**data)
    urls = _urls(profile)
    if not urls.fc:
        raise RigError("link: no fc endpoint (set link.fc_url, link.device, or run under rig up)")
    return urls


class LinkRuntime:
    """What the launcher keeps for a MAVLink run: the pty relay (uart) and its publisher."""

    def __init__(self, urls: LinkUrls, relay: Any | None) -> None:
        self.urls = urls
        self.relay = relay

    def attach(self, bus: Any) -> None:
        """Publish the relay's stats on `mavlink/uart` through `bus` (the launcher's router)."""
        if self.relay is None:
            return

        pub = bus.publisher("mavlink/uart", LinkStats)
        self.relay.publish = pub.put

    def close(self) -> None:
        if self.relay is not None:
            self.relay.publish = None
            self.relay.close()
            self.relay = None


def check_bind(profile: Profile, allow_remote: bool) -> None:
    """link.bind: an address of this host; beyond loopback only when asked (rig up --listen)."""
    host = profile.link.bind
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise RigError(f"link.bind: {host!r} is not an IPv4 address") from None
    if not _loopback(host) and not allow_remote:
        raise RigError(f"link.bind: {host} is not loopback; pass rig up --listen to open MAVLink "
                       "beyond this host")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind((host, 0))
    except OSError as exc:
        raise RigError(f"link.bind: cannot bind {host} ({exc.strerror})") from None


def start_link(profile: Profile, run_dir: Path, nodes: tuple[str, ...],
               allow_remote: bool = False) -> LinkRuntime | None:
    """Before the nodes start: choose endpoints, make the pty pair if asked, write mavlink.json.
    Refuses (one line) a bind beyond loopback without `allow_remote`, and a UDP port that this
    host's fc or companion would listen on but another run or program already holds."""
    ln = profile.link
    if ln.mode != "mavlink":
        return None
    check_bind(profile, allow_remote)
    from rig.mavlink.io import check_port_free, check_url  # noqa: PLC0415 - loads pymavlink

    relay = None
    if ln.transport == "uart" and not ln.device:
        if not ("fc" in nodes and "companion" in nodes):
            raise RigError("link.device: an emulated uart needs fc and companion on this host; "
                           "name a serial device for a split run")
        from rig.mavlink.uart import UartRelay  # noqa: PLC0415 - pymavlink only over MAVLink

        relay = UartRelay(ln.baud, ln.buffer_bytes)
        urls = _urls(profile, fc=relay.fc_path, companion=relay.companion_path)
    elif ln.transport == "udp" and not ln.fc_url:
        port = free_udp_port()
        urls = _urls(profile, fc=f"udpout:127.0.0.1:{port}", companion=f"udpin:127.0.0.1:{port}")
    else:
        urls = _urls(profile)
    remote = urls.remote
    comp_what = "link.companion_url" if ln.companion_url else "link.fc_url (the companion's end of it)"
    ours = (("link.fc_url", urls.fc, "fc"), (comp_what, urls.companion, "companion"),
            ("link.gcs_url", urls.gcs, "fc"))
    for what, url, node in ours:
        if url:
            check_url(url, what, remote)
            if node in nodes and url.startswith(("udpin:", "udp:")) and relay is None:
                check_port_free(url, what, urls.bind)
    (Path(run_dir) / LINK_FILE).write_text(json.dumps(asdict(urls), indent=2))
    if relay is not None:
        relay.start()
    return LinkRuntime(urls, relay)
