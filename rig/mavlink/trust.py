"""Who may talk to a MAVLink end of the rig: a gate on raw frames, before pymavlink parses them.

    gate = TrustGate(peers={(1, 191)}, key=run_key(), side="fc")   # key None: unsigned link
    for frame in gate.admit(datagram): parser.parse_buffer(frame)  # only trusted frames
    gate.refused   # {"unsigned:77": 198, "foreign system:77": 3, ...}  reason:sysid -> frames
    sign_outgoing(conn.mav, key, link_id=1)                       # our frames signed too

Each frame of a datagram (or of a serial read) is checked in this order, cheapest first, and
a refused frame is counted under `reason:sysid` and dropped before pymavlink sees it (a
pymavlink parse costs ~70 us a frame here; this gate ~3 us, so a flood is cheap to refuse):
1. framing: a MAVLink 1 or 2 start byte and a whole frame; else `malformed` (bytes skipped
   up to the next start byte, so nothing unchecked is ever handed on);
2. a message id this dialect knows (else `unknown`), and its CRC (else `bad crc`);
3. on a signed link: MAVLink 2 with the signature block (else `unsigned`; MAVLink 1 cannot
   be signed), the HMAC (SHA-256 of key + frame, first 6 bytes; else `bad signature`), and a
   timestamp newer than the last one of its (link id, sysid, compid) stream and not older than
   one minute before the newest seen (else `replayed`). The signature is checked *before* the
   timestamp is recorded: pymavlink records it first, so one forged frame with a far-future
   timestamp would lock the genuine stream out;
4. the sender (sysid, compid) is one of the link's configured peers (compid 0: any component
   of that system); else `foreign system`.
Anything not checked for want of budget is the I/O layer's to count (`over budget`).

The per-run key (32 random bytes) is made by the launcher beside the Zenoh credentials
(`<run>/secrets/mavlink.key`, mode 0600, removed with them) and found by a node from its own
credentials path, so it never appears on a command line or in the environment.
"""

from __future__ import annotations

import hashlib
import os
import secrets as _secrets
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from rig.access import CREDENTIALS_ENV, MAVLINK_KEY_FILE
from rig.errors import RigError
from rig.mavlink.px4 import mavlink

try:  # pymavlink's optional C CRC; the pure-Python one is ~7x slower
    from fastcrc.crc16 import mcrf4xx as _crc16
except ImportError:  # pragma: no cover - fastcrc ships with the project's environment
    def _crc16(data: bytes) -> int:
        return int(mavlink.x25crc(data).crc)

KEY_FILE = MAVLINK_KEY_FILE
_BAD = None
SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_MAP = mavlink.mavlink_map
_REPLAY_WINDOW = 6_000_000  # 60 s in the signing timestamp's 10 us units (the MAVLink spec's)
_EPOCH_2015 = 1420070400


def signing_timestamp(wall_s: float | None = None) -> int:
    """MAVLink signing time: 10 us units since 2015-01-01 (the spec's; pymavlink's default)."""
    return int(((time.time() if wall_s is None else wall_s) - _EPOCH_2015) * 100_000)


def make_key(folder: Path) -> Path:
    """Write a fresh per-run key (hex, mode 0600) into a secrets folder; return its path."""
    path = Path(folder) / KEY_FILE
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(_secrets.token_hex(32))
    return path


def read_key(path: Path) -> bytes:
    try:
        key = bytes.fromhex(Path(path).read_text().strip())
    except (OSError, ValueError) as exc:
        raise RigError(f"mavlink signing key {path}: cannot read it ({exc})") from None
    if len(key) != 32:
        raise RigError(f"mavlink signing key {path}: {len(key)} bytes, expected 32")
    return key


def run_key() -> bytes:
    """This node's run key: `mavlink.key` beside its Zenoh credentials file."""
    cred = os.environ.get(CREDENTIALS_ENV, "")
    if not cred:
        raise RigError("link.signing: this node has no run secrets (start it with rig up, or "
                       "set link.signing=false)")
    path = Path(cred).parent / KEY_FILE
    if not path.is_file():
        raise RigError(f"link.signing: no {KEY_FILE} in {path.parent} (a secrets folder made "
                       "before signing existed: remake it with python -m rig.access DIR)")
    return read_key(path)


def sign_outgoing(mav: object, key: bytes, link_id: int) -> None:
    """Sign every frame `mav` (a pymavlink MAVLink object) sends, with this link id."""
    s = mav.signing  # type: ignore[attr-defined]
    s.secret_key = key
    s.sign_outgoing = True
    s.link_id = link_id
    s.timestamp = max(s.timestamp, signing_timestamp())
    # the receive side is ours (TrustGate): pymavlink's parser on this object is never used,
    # and its check_signature would record a timestamp before checking the HMAC


def keep_time(mav: object) -> None:
    """Before a signed send: the timestamp follows the clock (the spec: current time, never
    going back). pymavlink only adds 1 a frame, so a sender's stamps fall behind real time
    and a frame of another key holder, stamped now, would lock its stream out."""
    s = mav.signing  # type: ignore[attr-defined]
    s.timestamp = max(s.timestamp, signing_timestamp())


def signed_frame_ok(frame: bytes, key: bytes) -> bool:
    """The HMAC of a signed MAVLink 2 frame (signature = its last 6 bytes)."""
    return hashlib.sha256(key + frame[:-6]).digest()[:6] == frame[-6:]


@dataclass
class TrustGate:
    """The checks above for one link end. `peers`: the (sysid, compid) allowed to send."""

    peers: set[tuple[int, int]]
    key: bytes | None = None
    side: str = ""
    any_sender: bool = False  # no sender check (a link with no configured peers)
    refused: dict[str, int] = field(default_factory=dict)
    admitted: int = 0
    malformed: int = 0  # bytes runs that were not a frame (counted once per run)
    bad_crc: int = 0
    unknown: int = 0
    _stamps: dict[tuple[int, int, int], int] = field(default_factory=dict)
    _newest: int = 0

    def _refuse(self, reason: str, sysid: int | str) -> None:
        k = f"{reason}:{sysid}"
        self.refused[k] = self.refused.get(k, 0) + 1

    def refuse_unread(self, reason: str, n: int, sysid: int | str = "?") -> None:
        """Frames the I/O layer dropped unread (over budget, the kernel's queue overflow)."""
        if n > 0:
            k = f"{reason}:{sysid}"
            self.refused[k] = self.refused.get(k, 0) + int(n)

    def allowed(self, sysid: int, compid: int) -> bool:
        return self.any_sender or (sysid, compid) in self.peers or (sysid, 0) in self.peers

    def admit(self, data: bytes) -> list[bytes]:
        """The trusted frames of `data` (one datagram, or a whole number of serial frames)."""
        out: list[bytes] = []
        i, n = 0, len(data)
        while i < n:
            b = data[i]
            if b == 0xFD and i + 10 <= n:
                size = 12 + data[i + 1] + (13 if data[i + 2] & SIGNED else 0)
                v2 = True
            elif b == 0xFE and i + 6 <= n:
                size = 8 + data[i + 1]
                v2 = False
            else:
                size = 0
            if size == 0 or i + size > n:
                j = _next_start(data, i + 1)
                self.malformed += 1
                self._refuse("malformed", "?")
                i = j
                continue
            frame = data[i:i + size]
            verdict = self._check(frame, v2)
            if verdict is _BAD:  # not a frame after all: resync on the next start byte
                i = _next_start(data, i + 1)
                continue
            i += size
            if verdict:
                out.append(frame)
        self.admitted += len(out)
        return out

    def _check(self, frame: bytes, v2: bool) -> bool | None:
        """True: trusted; False: a frame, refused; _BAD (None): not a valid frame."""
        if v2:
            sysid, compid = frame[5], frame[6]
            msgid = frame[7] | frame[8] << 8 | frame[9] << 16
            signed = bool(frame[2] & SIGNED)
            crc_at = len(frame) - (15 if signed else 2)
        else:
            sysid, compid, msgid = frame[3], frame[4], frame[5]
            signed, crc_at = False, len(frame) - 2
        cls = _MAP.get(msgid)
        if cls is None:
            self.unknown += 1
            self._refuse("unknown", sysid)
            return False
        crc = _crc16(frame[1:crc_at] + bytes((cls.crc_extra,)))
        if crc != frame[crc_at] | frame[crc_at + 1] << 8:
            self.bad_crc += 1
            self._refuse("bad crc", sysid)
            return _BAD
        if self.key is not None and not self._signature(frame, signed, sysid, compid):
            return False
        if not self.allowed(sysid, compid):
            self._refuse("foreign system", sysid)
            return False
        return True

    def _signature(self, frame: bytes, signed: bool, sysid: int, compid: int) -> bool:
        if not signed:
            self._refuse("unsigned", sysid)
            return False
        assert self.key is not None
        if not signed_frame_ok(frame, self.key):
            self._refuse("bad signature", sysid)
            return False
        link_id = frame[-13]
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, sysid, compid)
        last = self._stamps.get(stream)
        if (last is not None and stamp <= last) or (last is None and stamp + _REPLAY_WINDOW < self._newest):
            self._refuse("replayed", sysid)
            return False
        self._stamps[stream] = stamp
        self._newest = max(self._newest, stamp)
        return True

    def by_reason(self) -> dict[str, int]:
        """Refused frames per reason (summed over senders)."""
        out: dict[str, int] = {}
        for k, v in self.refused.items():
            r = k.rsplit(":", 1)[0]
            out[r] = out.get(r, 0) + v
        return out


def _next_start(data: bytes, i: int) -> int:
    """Index of the next MAVLink start byte at or after i (len(data) if none)."""
    cands = [j for j in (data.find(b"\xfd", i), data.find(b"\xfe", i)) if j >= 0]
    return min(cands) if cands else len(data)


def peers_of(pairs: Iterable[tuple[int, int]]) -> set[tuple[int, int]]:
    return {(int(s), int(c)) for s, c in pairs}


__all__ = ["KEY_FILE", "TrustGate", "make_key", "peers_of", "read_key", "run_key", "sign_outgoing",
           "signed_frame_ok", "signing_timestamp"]


def stale_setpoint(t_ns: int, time_boot_ms: int, odometry_sent_ns: int | None, stale_ns: int,
                   stamped: bool) -> str:
    """Why a setpoint must not fly (""; it may): the fail-safe rule for stale odometry.

    - the fc sent no ODOMETRY on this link in the last `stale_ns` (the stream was turned off
      or starved): whatever the sender computed, it was not on this fc's current state;
    - `stamped` (the rig's own, signed companion): time_boot_ms carries the stamp (sim time,
      ms) of the odometry the setpoint was computed from; older than `stale_ns`, or ahead of
      the fc's clock, is refused.
    A refused setpoint does not feed the fc's offboard timer, so a companion flying on stale
    odometry is lost after COM_OF_LOSS_T and the fc holds, as PX4 does on offboard loss.
    """
    if stale_ns <= 0:
        return ""
    if odometry_sent_ns is None or t_ns - odometry_sent_ns > stale_ns:
        return "no odometry sent on this link"
    if stamped:
        age = t_ns - int(time_boot_ms) * 1_000_000
        if age > stale_ns:
            return "stale odometry"
        if age < -50_000_000:
            return "odometry stamp ahead of the fc"
    return ""


def fc_gates(link: object) -> tuple[TrustGate, TrustGate]:
    """The fc's two gates from a profile's `link` section: the companion link's (its
    configured ids; signed unless link.signing is off) and the ground station's."""
    ln = link
    key = run_key() if (ln.signing or ln.gcs_signing) else None  # type: ignore[attr-defined]
    comp = TrustGate({(ln.companion_sysid, ln.companion_compid)},  # type: ignore[attr-defined]
                     key if ln.signing else None, "fc")  # type: ignore[attr-defined]
    gcs = TrustGate({(ln.gcs_sysid, ln.gcs_compid)},  # type: ignore[attr-defined]
                    key if ln.gcs_signing else None, "gcs")  # type: ignore[attr-defined]
    return comp, gcs


def companion_gate(link: object, fc_sysid: int, fc_compid: int) -> TrustGate:
    """The companion's gate: only the fc (its sysid/compid), signed unless link.signing is off."""
    return TrustGate({(fc_sysid, fc_compid)}, run_key() if link.signing else None,  # type: ignore[attr-defined]
                     "companion")
