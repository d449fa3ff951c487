"""The companion's side of the MAVLink link as a pure core (no sockets, no sleeping).

    link = CompanionLink(odometry_hz=100)
    for msg in received: odom = link.handle(msg, wall_ns) or odom   # -> VehicleOdometry
    out = link.tick(wall_ns)                       # heartbeat, stream requests, mode switch, TIMESYNC
    out.append(link.setpoint_message(sp, t_ms))    # TrajectorySetpoint -> SET_POSITION_TARGET_LOCAL_NED

What a real offboard script does against PX4:
- HEARTBEAT at 1 Hz as MAV_TYPE_ONBOARD_CONTROLLER;
- SET_MESSAGE_INTERVAL for ODOMETRY and the swing DEBUG_VECT at `odometry_hz` (PX4's default
  ODOMETRY rate of 30 Hz is too slow for Ts = 20-30 ms), repeated until ACKed;
- setpoints streamed first, then DO_SET_MODE offboard, repeated every `mode_retry_s` while
  the fc's HEARTBEAT does not show offboard (so it re-engages after a failsafe, as the Zenoh
  path's auto-offboard does);
- TIMESYNC requests (ts1 = our wall clock); the fc's answers give the round trip, and
  latency = round trip / 2.
ODOMETRY's velocity is in the body frame (child_frame_id BODY_FRD, as PX4 sends it) and is
rotated back to NED here; the swing angles come from the newest DEBUG_VECT "SWING".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rig.mavlink import px4
from rig.mavlink.px4 import mavlink
from rig.messages import TrajectorySetpoint, VehicleOdometry

NAN = math.nan


def rotate_body_to_world(q: list[float], v: list[float]) -> list[float]:
    w, x, y, z = q
    r = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
         (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
         (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    return [sum(r[i][j] * v[j] for j in range(3)) for i in range(3)]


def type_mask_for(sp: TrajectorySetpoint) -> int:
    """PX4 type_mask of a setpoint: a group is used if any of its fields is set (its unset
    fields go as NaN); yaw rate is never sent. Velocity only -> 3527, acceleration only ->
    3135, both -> 3079; with a position (e.g. the altitude) the position bits are clear too."""
    tm = px4.TM_YAW_RATE
    if all(x is None for x in sp.position):
        tm |= px4.TM_POS
    if all(v is None for v in sp.velocity):
        tm |= px4.TM_VEL
    if all(a is None for a in sp.acceleration):
        tm |= px4.TM_ACC
    if sp.yaw is None:
        tm |= px4.TM_YAW
    return tm


def _num(x: float | None) -> float:
    return NAN if x is None else float(x)


@dataclass
class CompanionLink:
    odometry_hz: float = 100.0
    target_system: int = px4.SYSID
    target_component: int = px4.COMPID
    mode_retry_s: float = 0.5
    setpoints_before_offboard: int = 5
    timesync_hz: float = 2.0
    # state seen from the fc
    fc_custom_mode: int | None = None
    fc_armed: bool = False
    fc_heartbeats: int = 0
    statustext: list[str] = field(default_factory=list)
    acks: dict[int, int] = field(default_factory=dict)  # command -> last result
    ignored: int = 0
    latencies_ms: list[float] = field(default_factory=list)  # since the last take_latencies()
    setpoints_sent: int = 0
    mode_requests: int = 0
    stale_s: float = 0.0  # > 0: no ODOMETRY for this long -> ask for the streams again
    stream_rerequests: int = 0

    def __post_init__(self) -> None:
        self._interval_acked: dict[int, bool] = {px4.ID["ODOMETRY"]: False, px4.ID["DEBUG_VECT"]: False}
        self._next_hb = 0
        self._next_req = 0
        self._next_mode = 0
        self._next_ts = 0
        self._pending_ts: set[int] = set()
        self._swing = (0.0, 0.0)
        self._last_q: list[float] | None = None
        self._last_odom_ns: int | None = None

    @property
    def fc_offboard(self) -> bool:
        return self.fc_custom_mode == px4.CUSTOM_OFFBOARD

    @property
    def streams_ready(self) -> bool:
        return all(self._interval_acked.values())

    # ---------------------------------------------------------------- incoming
    def handle(self, msg: Any, wall_ns: int) -> VehicleOdometry | None:
        """One decoded message from the fc; a VehicleOdometry when it completes one."""
        t = msg.get_type()
        if msg.get_srcSystem() != self.target_system:
            self.ignored += 1
            return None
        if t == "ODOMETRY":
            self._last_odom_ns = wall_ns
            q = [float(v) for v in msg.q]
            self._last_q = q
            vel = rotate_body_to_world(q, [float(msg.vx), float(msg.vy), float(msg.vz)])
            return VehicleOdometry(stamp_ns=int(msg.time_usec) * 1000,
                                   position=[float(msg.x), float(msg.y), float(msg.z)], q=q,
                                   velocity=vel,
                                   angular_velocity=[float(msg.rollspeed), float(msg.pitchspeed),
                                                     float(msg.yawspeed)],
                                   swing_n=self._swing[0], swing_e=self._swing[1])
        if t == "DEBUG_VECT":
            if msg.name.rstrip("\x00") == px4.SWING_NAME:
                self._swing = (float(msg.x), float(msg.y))
            return None
        if t == "HEARTBEAT":
            if msg.get_srcComponent() == self.target_component:
                self.fc_custom_mode = int(msg.custom_mode)
                self.fc_armed = bool(msg.base_mode & px4.BASE_ARMED)
                self.fc_heartbeats += 1
            return None
        if t == "COMMAND_ACK":
            self.acks[int(msg.command)] = int(msg.result)
            return None
        if t == "STATUSTEXT":
            self.statustext.append(str(msg.text))
            del self.statustext[:-50]
            return None
        if t == "TIMESYNC":
            ts1 = int(msg.ts1)
            if int(msg.tc1) != 0 and ts1 in self._pending_ts:
                self._pending_ts.discard(ts1)
                self.latencies_ms.append((wall_ns - ts1) / 2e6)
            return None
        if t == "COMMAND_LONG" or t.startswith("PARAM"):
            self.ignored += 1
            return None
        return None  # telemetry the companion does not need (ATTITUDE, SYS_STATUS, ...)

    def note_ack(self, cmd: int, result: int) -> None:
        if cmd == px4.CMD_SET_MESSAGE_INTERVAL and result == mavlink.MAV_RESULT_ACCEPTED:
            pass

    # ---------------------------------------------------------------- outgoing
    def _cmd(self, cmd: int, *params: float) -> Any:
        p = list(params) + [0.0] * (7 - len(params))
        return mavlink.MAVLink_command_long_message(self.target_system, self.target_component, cmd, 0, *p)

    def tick(self, wall_ns: int) -> list[Any]:
        """Messages due now: heartbeat, stream requests until ACKed, offboard request, TIMESYNC."""
        out: list[Any] = []
        if wall_ns >= self._next_hb:
            self._next_hb = wall_ns + 1_000_000_000
            out.append(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                         mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                         mavlink.MAV_STATE_ACTIVE, 3))
        if (self.stale_s > 0 and self.streams_ready and self._last_odom_ns is not None
                and wall_ns - self._last_odom_ns > self.stale_s * 1e9):
            # odometry went stale (a stream turned off, by someone or by a reboot): ask again,
            # every 0.5 s until it flows, as after start-up
            self.stream_rerequests += 1
            self.acks.pop(px4.CMD_SET_MESSAGE_INTERVAL, None)
            for k in self._interval_acked:
                self._interval_acked[k] = False
            self._next_req = wall_ns
            self._last_odom_ns = wall_ns  # one re-request per stale period
        if self.acks.get(px4.CMD_SET_MESSAGE_INTERVAL) == mavlink.MAV_RESULT_ACCEPTED:
            # one ACK for both: they go out together and the fc answers in order
            for k in self._interval_acked:
                self._interval_acked[k] = True
        if not self.streams_ready and wall_ns >= self._next_req:
            self._next_req = wall_ns + 500_000_000
            us = 1e6 / self.odometry_hz
            out.append(self._cmd(px4.CMD_SET_MESSAGE_INTERVAL, float(px4.ID["ODOMETRY"]), us))
            out.append(self._cmd(px4.CMD_SET_MESSAGE_INTERVAL, float(px4.ID["DEBUG_VECT"]), us))
        if (self.setpoints_sent >= self.setpoints_before_offboard and self.fc_heartbeats
                and not self.fc_offboard and wall_ns >= self._next_mode):
            self._next_mode = wall_ns + int(self.mode_retry_s * 1e9)
            self.mode_requests += 1
            base = px4.BASE_CUSTOM | (px4.BASE_ARMED if self.fc_armed else 0)
            out.append(self._cmd(px4.CMD_DO_SET_MODE, float(base), float(px4.MAIN_OFFBOARD), 0.0))
        if self.timesync_hz > 0 and wall_ns >= self._next_ts:
            self._next_ts = wall_ns + int(1e9 / self.timesync_hz)
            self._pending_ts = {t for t in self._pending_ts if wall_ns - t < 5_000_000_000}
            self._pending_ts.add(wall_ns)
            out.append(mavlink.MAVLink_timesync_message(0, wall_ns))
        return out

    def setpoint_message(self, sp: TrajectorySetpoint, time_boot_ms: int) -> Any:
        """SET_POSITION_TARGET_LOCAL_NED for a wire setpoint (null fields -> NaN / ignored)."""
        self.setpoints_sent += 1
        x, v, a = sp.position, sp.velocity, sp.acceleration
        return mavlink.MAVLink_set_position_target_local_ned_message(
            int(time_boot_ms) & 0xFFFFFFFF, self.target_system, self.target_component,
            mavlink.MAV_FRAME_LOCAL_NED, type_mask_for(sp), _num(x[0]), _num(x[1]), _num(x[2]),
            _num(v[0]), _num(v[1]), _num(v[2]), _num(a[0]), _num(a[1]), _num(a[2]),
            _num(sp.yaw), 0.0)

    def take_latencies(self) -> list[float]:
        out, self.latencies_ms = self.latencies_ms, []
        return out
