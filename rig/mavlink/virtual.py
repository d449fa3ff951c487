"""PX4's MAVLink between the fc and the companion on virtual time (lockstep's link).

    link = VirtualLink.for_profile(profile)
    link.to_companion.send(t_ns, fc_endpoint.tick(t_ns, sample))   # fc -> wire
    for msg in link.to_companion.receive(t_ns): companion_link.handle(msg, t_ns)

The same bytes go on the wire as over UDP or a UART: every message is packed by pymavlink
(the sender's system and component ids, its own sequence numbers) and parsed again by
pymavlink on the other side, so the codec, the type masks, the NaN fields and the message
sizes are all in the loop. What the wire does is modelled, deterministically:
- a fixed one-way latency (`link.lockstep_latency_s`: a loopback UDP hop, or a UART
  adapter's latency);
- on a UART, the byte budget: baud / 10 bytes per second in each direction, frames queued
  behind each other, and a frame that does not fit the `buffer_bytes` transmit buffer is
  dropped whole (as rig/mavlink/uart.py's relay and PX4 do);
- the trust rules of the processes (rig/mavlink/trust.py): frames signed with a key of the
  run (`link.signing`), each end's gate admitting only its peer, the fc refusing setpoints on
  stale odometry. `wire.inject(t_ns, frame)` puts a stranger's bytes on a wire (a test's
  attacker); the gate counts and drops them as the processes do.
"""

from __future__ import annotations

import secrets
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from rig.mavlink import px4
from rig.mavlink.companion_link import CompanionLink
from rig.mavlink.fc_endpoint import FcEndpoint, VehicleSample
from rig.mavlink.px4 import mavlink
from rig.mavlink.telemetry import Home
from rig.mavlink.trust import TrustGate, keep_time, sign_outgoing
from rig.messages import TrajectorySetpoint, VehicleOdometry
from rig.profile import Profile


@dataclass
class VirtualWire:
    """One direction of the link."""

    src_system: int
    src_component: int
    bytes_per_s: float = 0.0  # 0: no byte budget (UDP on loopback)
    latency_ns: int = 0
    buffer_bytes: int = 4096
    key: bytes | None = None  # the sender signs with it
    gate: TrustGate | None = None  # the receiver's trust gate (None: every frame)
    offered_bytes: int = 0
    delivered_bytes: int = 0
    dropped_frames: int = 0
    _queue: deque[tuple[int, int, bytes]] = field(default_factory=deque)  # (on the wire from, arrive, frame)
    _free_ns: int = 0  # when the line has sent everything queued so far

    def __post_init__(self) -> None:
        self._packer = mavlink.MAVLink(None, srcSystem=self.src_system, srcComponent=self.src_component)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        if self.key is not None:
            sign_outgoing(self._packer, self.key, 1 if self.src_component == px4.COMPID else 3)

    def inject(self, t_ns: int, frame: bytes) -> None:
        """A stranger's bytes on this wire, arriving after the latency (no byte budget)."""
        self._queue.append((t_ns, t_ns + self.latency_ns, bytes(frame)))

    def send(self, t_ns: int, msgs: list[Any]) -> None:
        if self.key is not None:
            keep_time(self._packer)
        for m in msgs:
            frame = m.pack(self._packer)
            self._packer.seq = (self._packer.seq + 1) % 256  # as MAVLink.send does after packing
            self.offered_bytes += len(frame)
            if self.bytes_per_s > 0:
                queued = sum(len(f) for start, _, f in self._queue if start > t_ns)
                if queued + len(frame) > self.buffer_bytes:
                    self.dropped_frames += 1  # the transmit buffer is full: the whole frame is lost
                    continue
                start = max(t_ns, self._free_ns)
                self._free_ns = start + round(len(frame) / self.bytes_per_s * 1e9)
                arrive = self._free_ns + self.latency_ns
            else:
                start, arrive = t_ns, t_ns + self.latency_ns
            self._queue.append((start, arrive, frame))

    def receive(self, t_ns: int) -> list[Any]:
        """Every message that has arrived by `t_ns`, decoded (bad frames are skipped)."""
        data = bytearray()
        while self._queue and self._queue[0][1] <= t_ns:
            data += self._queue.popleft()[2]
        if not data:
            return []
        self.delivered_bytes += len(data)
        if self.gate is not None:
            msgs = [m for fr in self.gate.admit(bytes(data)) for m in (self._parser.parse_buffer(fr) or [])]
        else:
            msgs = self._parser.parse_buffer(bytes(data)) or []
        return [m for m in msgs if m.get_type() != "BAD_DATA"]


@dataclass
class VirtualLink:
    to_companion: VirtualWire
    to_fc: VirtualWire

    @classmethod
    def for_profile(cls, profile: Profile) -> VirtualLink:
        link = profile.link
        rate = link.baud / 10.0 if link.transport == "uart" else 0.0
        lat = round(link.lockstep_latency_s * 1e9)
        key = secrets.token_bytes(32) if link.signing else None  # nothing listens: any key will do
        comp = (link.companion_sysid, link.companion_compid or px4.COMPANION_COMPID)
        return cls(
            to_companion=VirtualWire(px4.SYSID, px4.COMPID, rate, lat, link.buffer_bytes, key,
                                     TrustGate({(px4.SYSID, px4.COMPID)}, key, "companion")),
            to_fc=VirtualWire(comp[0], comp[1], rate, lat, link.buffer_bytes, key,
                              TrustGate({(link.companion_sysid, link.companion_compid)}, key, "fc")))


class LockstepMavlink:
    """Both ends of the MAVLink path for the lockstep scheduler: the fc's endpoint on the fc
    core's controller (offboard by DO_SET_MODE, as on PX4), the companion's `CompanionLink`,
    and the wire between them. The same endpoint cores the processes run (nodes/fc.py,
    nodes/companion.py), on sim time."""

    def __init__(self, profile: Profile, fc_controller: Any, commander: Any = None) -> None:
        fcfg = profile.nodes.fc
        self.wire = VirtualLink.for_profile(profile)
        ln = profile.link
        self.fc_end = FcEndpoint(fc_controller, name="companion",
                                 odometry_stale_ns=round(ln.odometry_stale_s * 1e9),
                                 stamped_setpoints=ln.signing, commander=commander,
                                 home=Home(fcfg.home_lat_deg, fcfg.home_lon_deg, fcfg.home_alt_m))
        self.companion = CompanionLink(odometry_hz=ln.odometry_hz, stale_s=ln.odometry_stale_s)

    def fc_receive(self, t_ns: int) -> None:
        """Before the fc steps: what reached it (setpoints, mode requests, commands)."""
        for m in self.wire.to_fc.receive(t_ns):
            self.fc_end.handle(t_ns, m)

    def fc_send(self, t_ns: int, est: Any, events: list[Any]) -> None:
        """After the fc stepped: replies, STATUSTEXTs and the streams that are due."""
        self.fc_end.on_events(events)
        sample = VehicleSample(t_ns, est.pos_ned, est.vel_ned, est.quat, est.omega_frd,
                               est.swing_n, est.swing_e)
        self.wire.to_companion.send(t_ns, self.fc_end.tick(t_ns, sample))
        self.fc_end.setpoint_log.clear()

    def companion_receive(self, t_ns: int) -> VehicleOdometry | None:
        """At a companion tick: the newest odometry decoded, and what the link sends now."""
        newest = None
        for m in self.wire.to_companion.receive(t_ns):
            newest = self.companion.handle(m, t_ns) or newest
        self.wire.to_fc.send(t_ns, self.companion.tick(t_ns))
        return newest

    def companion_send(self, t_ns: int, sp: TrajectorySetpoint, stamp_ns: int) -> None:
        self.wire.to_fc.send(t_ns, [self.companion.setpoint_message(sp, stamp_ns // 1_000_000)])
