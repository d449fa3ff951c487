"""The fc's MAVLink endpoint as a pure core: no sockets, no sleeping, no wall clock.

    ep = FcEndpoint(fc, name="companion")                  # fc: rig.control.px4.FlightController
    for msg in received:    ep.handle(t_ns, msg)           # setpoints, modes, commands
    ep.on_events(fc.pop_events())                          # -> STATUSTEXT
    for msg in ep.tick(t_ns, sample): connection.send(msg) # streams due now + replies

Outgoing (PX4 identity, shared/reference/px4.md): HEARTBEAT (type 2, autopilot 12, base_mode
1|16|128, custom_mode hold 0x03040000 / position 0x00030000 / offboard 0x00060000), SYS_STATUS,
EXTENDED_SYS_STATE, ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY (velocity in
the body FRD child frame, as PX4 sends it), HOME_POSITION, and the payload swing angles in
DEBUG_VECT "SWING" (x = swing_n, y = swing_e, rad; time_usec = the odometry's). Each stream
has its own interval (defaults: PX4's onboard-link rates) that SET_MESSAGE_INTERVAL changes.
Times on the link are sim time: time_boot_ms / time_usec since the sim started.

Incoming: SET_POSITION_TARGET_LOCAL_NED with PX4's type_mask semantics (`decode_setpoint`),
COMMAND_LONG / COMMAND_INT (400, 176, 511, 510, 512, 520, 22, 21; anything else is ACKed
UNSUPPORTED), SET_MODE, TIMESYNC (answered like PX4 does). Messages not addressed to this
system, and message types the fc does not handle, are counted in `ignored` and dropped.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from rig.control.px4 import FcEvent, FlightController, Mode, Setpoint
from rig.control.px4.commander import Commander
from rig.geometry import euler_from_quat, rotate_world_to_body
from rig.mavlink import px4
from rig.mavlink.commands import custom_mode, vehicle_command
from rig.mavlink.params_protocol import ParamServer
from rig.mavlink.px4 import mavlink
from rig.mavlink.telemetry import Home, Telemetry, sys_status_bits
from rig.mavlink.trust import stale_setpoint

NAN = math.nan
_OFFBOARD = (Mode.OFFBOARD_VELOCITY, Mode.OFFBOARD_ACCEL)
_ODOMETRY_ID = px4.ID["ODOMETRY"]


@dataclass
class VehicleSample:
    """What the fc knows at one state sample (the estimate the cascade ran on)."""

    t_ns: int
    pos_ned: Sequence[float]
    vel_ned: Sequence[float]
    quat: Sequence[float]  # w-first, body FRD -> NED
    omega_frd: Sequence[float]
    swing_n: float = 0.0
    swing_e: float = 0.0


@dataclass
class DecodedSetpoint:
    """A SET_POSITION_TARGET_LOCAL_NED after PX4's type_mask rules."""

    setpoint: Setpoint | None  # None: refused
    reason: str  # why it was refused ("" if accepted)
    type_mask: int
    frame: int


def _f(x: float) -> float:
    return float(x)


def decode_setpoint(msg: Any) -> DecodedSetpoint:
    """PX4's reading of a SET_POSITION_TARGET_LOCAL_NED (type_mask bit = ignore the field).

    Accepted: frame LOCAL_NED; position, velocity and acceleration groups each used or
    ignored as a whole (acceleration only 3135, velocity only 3527, both 3079; with the
    position bits clear as well when a position, e.g. the altitude, is sent), with the yaw /
    yaw-rate bits in any combination (yaw used when its bit is clear; a yaw rate is accepted
    only as 0 = hold yaw, since this fc has no yaw-rate setpoint). A NaN inside a used group
    leaves that field unset, as in PX4's trajectory_setpoint; the fc then applies PX4's
    validity rules (x/y pairs, every axis set). Refused, with the reason: another frame, the
    FORCE bit (512), a group ignored only in part, nothing to fly, a non-zero yaw rate.
    """
    tm = int(msg.type_mask)
    frame = int(msg.coordinate_frame)

    def refuse(reason: str) -> DecodedSetpoint:
        return DecodedSetpoint(None, reason, tm, frame)

    if frame != mavlink.MAV_FRAME_LOCAL_NED:
        return refuse(f"frame {frame} not supported (LOCAL_NED only)")
    if tm & px4.TM_FORCE:
        return refuse(f"type_mask {tm}: force setpoints (bit 512) not supported")
    for bits, what in ((px4.TM_POS, "position"), (px4.TM_VEL, "velocity"), (px4.TM_ACC, "acceleration")):
        if tm & bits not in (0, bits):
            return refuse(f"type_mask {tm}: {what} ignored on some axes only")
    use_pos = tm & px4.TM_POS == 0
    use_vel = tm & px4.TM_VEL == 0
    use_acc = tm & px4.TM_ACC == 0
    if not (use_pos or use_vel or use_acc):
        return refuse(f"type_mask {tm}: position, velocity and acceleration all ignored")
    yaw = _f(msg.yaw) if tm & px4.TM_YAW == 0 else NAN
    if tm & px4.TM_YAW_RATE == 0:
        rate = _f(msg.yaw_rate)
        if math.isfinite(rate) and abs(rate) > 1e-6:
            return refuse(f"type_mask {tm}: yaw-rate setpoints not supported (yaw_rate must be 0)")
        if yaw != yaw:
            yaw = NAN  # yaw rate 0 and no yaw: keep the current yaw setpoint
    vel = (_f(msg.vx), _f(msg.vy), _f(msg.vz)) if use_vel else (NAN, NAN, NAN)
    acc = (_f(msg.afx), _f(msg.afy), _f(msg.afz)) if use_acc else (NAN, NAN, NAN)
    pos = (_f(msg.x), _f(msg.y), _f(msg.z)) if use_pos else (NAN, NAN, NAN)
    return DecodedSetpoint(Setpoint(velocity=vel, acceleration=acc, yaw=yaw, position=pos), "", tm, frame)


@dataclass
class _Stream:
    interval_ns: int  # 0 = off
    default_ns: int
    next_ns: int = 0


def _interval_ns(hz: float) -> int:
    return 0 if hz <= 0 else round(1e9 / hz)


@dataclass
class SetpointRecord:
    """A received setpoint as the node republishes it (`mavlink/setpoint`)."""

    t_ns: int
    decoded: DecodedSetpoint
    accepted: bool
    reason: str


@dataclass
class FcEndpoint:
    """One MAVLink endpoint of the fc (the companion link, or a ground station's)."""

    fc: FlightController
    name: str = "companion"
    rates_hz: dict[str, float] = field(default_factory=lambda: dict(px4.ONBOARD_RATES_HZ))
    sysid: int = px4.SYSID
    compid: int = px4.COMPID
    statustext_every_s: float = 1.0  # at most one refusal STATUSTEXT per reason per this
    odometry_stale_ns: int = 0  # > 0: refuse setpoints on stale odometry (trust.stale_setpoint)
    stamped_setpoints: bool = False  # time_boot_ms = the odometry stamp used (the rig's companion)
    # counters
    rx: dict[str, int] = field(default_factory=dict)
    ignored: dict[str, int] = field(default_factory=dict)
    acks: dict[str, int] = field(default_factory=dict)  # "command:result" -> count
    setpoints_accepted: int = 0
    setpoints_refused: dict[str, int] = field(default_factory=dict)
    drop_rate_permille: int = 0  # the node sets it from the link's seq gaps (SYS_STATUS)
    errors_comm: int = 0  # the node sets it from the link's bad frames (SYS_STATUS)
    commander: Commander | None = None  # arming, takeoff, land (FcCore.commander); None: air only
    home: Home = field(default_factory=lambda: Home(47.397742, 8.545594, 488.0))
    pings_answered: int = 0

    def __post_init__(self) -> None:
        self._streams: dict[int, _Stream] = {}
        for nm, hz in self.rates_hz.items():
            iv = _interval_ns(hz)
            self._streams[px4.ID[nm]] = _Stream(iv, iv)
        self._out: list[Any] = []
        self._sample: VehicleSample | None = None
        self._last_text_ns: dict[str, int] = {}
        self._asked_position = False
        self.setpoint_log: list[SetpointRecord] = []
        self.peer_seen = False
        self.telemetry = Telemetry(self.home)
        self.params = ParamServer(self.fc, self.commander)
        self._ping_seq = 0
        self._odom_sent_ns: int | None = None

    # ------------------------------------------------------------------ helpers
    def custom_mode(self) -> int:
        return custom_mode(self.fc, self.commander, self._asked_position)

    def interval_us(self, msg_id: int) -> int:
        """Current interval of a stream, µs (-1 off, 0 unknown id), like MESSAGE_INTERVAL."""
        s = self._streams.get(msg_id)
        if s is None:
            return 0
        return -1 if s.interval_ns == 0 else s.interval_ns // 1000

    def _ack(self, cmd: int, result: int, sender: tuple[int, int]) -> None:
        key = f"{cmd}:{result}"
        self.acks[key] = self.acks.get(key, 0) + 1
        self._out.append(mavlink.MAVLink_command_ack_message(cmd, result, 0, 0, sender[0], sender[1]))

    def _text(self, t_ns: int, severity: int, text: str, key: str | None = None) -> None:
        if key is not None:
            last = self._last_text_ns.get(key)
            if last is not None and t_ns - last < int(self.statustext_every_s * 1e9):
                return
            self._last_text_ns[key] = t_ns
        self._out.append(mavlink.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0))

    def _ignore(self, why: str) -> None:
        self.ignored[why] = self.ignored.get(why, 0) + 1

    # ------------------------------------------------------------------ incoming
    def handle(self, t_ns: int, msg: Any) -> None:
        """One received, decoded MAVLink message (BAD_DATA is counted by the I/O layer)."""
        t_ns = int(t_ns)
        mtype = msg.get_type()
        self.rx[mtype] = self.rx.get(mtype, 0) + 1
        target = getattr(msg, "target_system", None)
        if target is not None and int(target) not in (0, self.sysid):
            self._ignore(f"{mtype}: for system {int(target)}")
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == "HEARTBEAT":
            self.peer_seen = True
        elif mtype == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(t_ns, msg)
        elif mtype in ("COMMAND_LONG", "COMMAND_INT"):
            tc = int(getattr(msg, "target_component", 0))
            if tc not in (0, self.compid):
                self._ignore(f"{mtype}: for component {tc}")
                return
            if mtype == "COMMAND_LONG":
                params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            else:
                params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            self._command(t_ns, int(msg.command), tuple(float(p) for p in params), sender)
        elif mtype == "SET_MODE":
            self._set_mode(t_ns, int(msg.base_mode), int(msg.custom_mode) >> 16 & 0xFF,
                           int(msg.custom_mode) >> 24 & 0xFF, None, sender)
        elif self.params.handle(t_ns, msg):
            for text in self.params.texts:
                self._text(t_ns, mavlink.MAV_SEVERITY_WARNING, text)
            self.params.texts.clear()
        elif mtype == "PING":
            if int(msg.target_system) == 0:  # a request: answer it to the sender (PX4 does)
                self.pings_answered += 1
                self._out.append(mavlink.MAVLink_ping_message(int(msg.time_usec), int(msg.seq), *sender))
        elif mtype == "TIMESYNC":
            if int(msg.tc1) == 0:  # a request: answer with our time (PX4 does; ns)
                self._out.append(mavlink.MAVLink_timesync_message(max(1, t_ns), int(msg.ts1)))
        else:
            self._ignore(mtype)

    def _setpoint(self, t_ns: int, msg: Any) -> None:
        dec = decode_setpoint(msg)
        if dec.setpoint is not None and self.odometry_stale_ns > 0:
            why = stale_setpoint(t_ns, int(msg.time_boot_ms), self._odom_sent_ns,
                                 self.odometry_stale_ns, self.stamped_setpoints)
            if why:
                dec = DecodedSetpoint(None, why, dec.type_mask, dec.frame)
        if dec.setpoint is None:
            self.setpoints_refused[dec.reason] = self.setpoints_refused.get(dec.reason, 0) + 1
            self._text(t_ns, mavlink.MAV_SEVERITY_WARNING, f"Offboard setpoint refused: {dec.reason}",
                       key=dec.reason)
            self.setpoint_log.append(SetpointRecord(t_ns, dec, False, dec.reason))
            return
        before = dict(self.fc.rejected)
        ok = self.fc.submit_setpoint(t_ns, dec.setpoint)
        if ok:
            self.setpoints_accepted += 1
            self.setpoint_log.append(SetpointRecord(t_ns, dec, True, ""))
            return
        reason = next((k for k, v in self.fc.rejected.items() if v != before.get(k, 0)), "rejected")
        key = f"fc:{reason}"
        self.setpoints_refused[key] = self.setpoints_refused.get(key, 0) + 1
        self._text(t_ns, mavlink.MAV_SEVERITY_WARNING, f"Offboard setpoint refused: {reason}", key=key)
        self.setpoint_log.append(SetpointRecord(t_ns, dec, False, reason))

    def _set_mode(self, t_ns: int, base: int, main: int, sub: int, cmd: int | None,
                  sender: tuple[int, int]) -> None:
        def done(result: int) -> None:
            if cmd is not None:
                self._ack(cmd, result, sender)

        if not base & px4.BASE_CUSTOM:
            self._text(t_ns, mavlink.MAV_SEVERITY_WARNING, "Mode change refused: custom mode flag not set")
            return done(mavlink.MAV_RESULT_UNSUPPORTED)
        if main == px4.MAIN_OFFBOARD:
            ok, reason = self.fc.request_mode(t_ns, Mode.OFFBOARD_VELOCITY)
            if ok:
                self._asked_position = False
                return done(mavlink.MAV_RESULT_ACCEPTED)
            self._text(t_ns, mavlink.MAV_SEVERITY_CRITICAL, f"Offboard not available: {reason}")
            return done(mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
        if main == px4.MAIN_POSCTL or (main == px4.MAIN_AUTO and sub == px4.SUB_AUTO_LOITER):
            if self.commander is not None:
                self.commander.hold(t_ns)
            self.fc.request_mode(t_ns, Mode.HOLD)
            self._asked_position = main == px4.MAIN_POSCTL
            return done(mavlink.MAV_RESULT_ACCEPTED)
        self._text(t_ns, mavlink.MAV_SEVERITY_WARNING, f"Mode {main}/{sub} not supported by this fc")
        return done(mavlink.MAV_RESULT_UNSUPPORTED)

    def _command(self, t_ns: int, cmd: int, p: tuple[float, ...], sender: tuple[int, int]) -> None:
        A = mavlink
        if self.commander is not None:
            res = vehicle_command(self.commander, t_ns, cmd, p, self.home.alt_m)
            if res is not None:
                if res.text:
                    self._text(t_ns, res.severity, res.text)
                return self._ack(cmd, res.result, sender)
        if cmd == px4.CMD_ARM_DISARM:
            if p[0] >= 0.5:
                self.fc.armed = True  # already armed and flying: PX4 ACKs that as accepted
                return self._ack(cmd, A.MAV_RESULT_ACCEPTED, sender)
            self._text(t_ns, A.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return self._ack(cmd, A.MAV_RESULT_DENIED, sender)
        if cmd == px4.CMD_DO_SET_MODE:
            return self._set_mode(t_ns, int(p[0]), int(p[1]), int(p[2]), cmd, sender)
        if cmd == px4.CMD_SET_MESSAGE_INTERVAL:
            s = self._streams.get(int(p[0]))
            if s is None:
                self._text(t_ns, A.MAV_SEVERITY_WARNING, f"Message {int(p[0])} cannot be streamed")
                return self._ack(cmd, A.MAV_RESULT_DENIED, sender)
            us = p[1]
            s.interval_ns = s.default_ns if us == 0 else (0 if us < 0 else int(us * 1000))
            s.next_ns = t_ns
            return self._ack(cmd, A.MAV_RESULT_ACCEPTED, sender)
        if cmd == px4.CMD_GET_MESSAGE_INTERVAL:
            self._out.append(A.MAVLink_message_interval_message(int(p[0]), self.interval_us(int(p[0]))))
            return self._ack(cmd, A.MAV_RESULT_ACCEPTED, sender)
        if cmd in (px4.CMD_REQUEST_MESSAGE, px4.CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            mid = px4.ID["AUTOPILOT_VERSION"] if cmd == px4.CMD_REQUEST_AUTOPILOT_CAPABILITIES else int(p[0])
            one = self._build(mid, t_ns)
            if one is None:
                return self._ack(cmd, A.MAV_RESULT_UNSUPPORTED, sender)
            self._ack(cmd, A.MAV_RESULT_ACCEPTED, sender)
            self._out.append(one)
            return None
        if cmd == px4.CMD_TAKEOFF:
            # The rig's vehicle starts in the air at the hold altitude: taking off = holding.
            self.fc.request_mode(t_ns, Mode.HOLD)
            self._text(t_ns, A.MAV_SEVERITY_INFO, "Takeoff: already airborne, holding")
            return self._ack(cmd, A.MAV_RESULT_ACCEPTED, sender)
        if cmd == px4.CMD_LAND:
            self._text(t_ns, A.MAV_SEVERITY_WARNING, "Land refused: this fc has no land mode")
            return self._ack(cmd, A.MAV_RESULT_DENIED, sender)
        self._ignore(f"COMMAND {cmd}")
        return self._ack(cmd, A.MAV_RESULT_UNSUPPORTED, sender)

    def on_events(self, events: Iterable[FcEvent]) -> None:
        """fc events -> STATUSTEXT (refusals, failsafes), as PX4 tells a ground station."""
        A = mavlink
        for ev in events:
            if ev.kind == "offboard_lost":
                self._text(ev.t_ns, A.MAV_SEVERITY_CRITICAL, f"Failsafe: offboard lost, hold ({ev.detail})")
            elif ev.kind == "setpoint_rejected":
                self._text(ev.t_ns, A.MAV_SEVERITY_WARNING, f"Setpoint rejected: {ev.detail}")
            elif ev.kind == "offboard_engaged":
                self._text(ev.t_ns, A.MAV_SEVERITY_INFO, "Offboard engaged")
            elif ev.kind == "mode_changed":
                self._text(ev.t_ns, A.MAV_SEVERITY_INFO, f"Mode: {ev.detail}")
            elif ev.kind in ("takeoff", "land", "landed", "disarmed", "in_air"):
                self._text(ev.t_ns, A.MAV_SEVERITY_INFO, {  # PX4's words where it has them
                    "takeoff": f"Takeoff {ev.detail}",
                    "land": "Landing at current position", "landed": "Landing detected",
                    "disarmed": f"Disarmed: {ev.detail}", "in_air": "Takeoff detected"}[ev.kind])
            # mode_refused: the refusal was answered where it was asked (ACK + STATUSTEXT);
            # failsafe_hold duplicates offboard_lost.

    # ------------------------------------------------------------------ outgoing
    def tick(self, t_ns: int, sample: VehicleSample) -> list[Any]:
        """Replies queued since the last call, then every stream that is due at t_ns."""
        t_ns = int(t_ns)
        self._sample = sample
        out, self._out = self._out, []
        out += self.params.pending()
        for mid, s in self._streams.items():
            if s.interval_ns == 0 or t_ns < s.next_ns:
                continue
            s.next_ns += s.interval_ns
            if s.next_ns <= t_ns:  # fell behind (or first call): no burst, restart the phase
                s.next_ns = t_ns + s.interval_ns
            m = self._build(mid, t_ns)
            if m is not None:
                out.append(m)
                if mid == _ODOMETRY_ID:
                    self._odom_sent_ns = t_ns
        return out

    def _build(self, mid: int, t_ns: int) -> Any | None:
        A = mavlink
        s = self._sample
        name = px4.NAME.get(mid)
        ms = (t_ns // 1_000_000) & 0xFFFFFFFF
        us = t_ns // 1000
        if name == "HEARTBEAT":
            base = px4.BASE_CUSTOM | px4.BASE_STABILIZE | (px4.BASE_ARMED if self.fc.armed else 0)
            state = (A.MAV_STATE_CRITICAL if self.fc.failsafe
                     else A.MAV_STATE_ACTIVE if self.fc.armed else A.MAV_STATE_STANDBY)
            return A.MAVLink_heartbeat_message(px4.MAV_TYPE_QUADROTOR, px4.MAV_AUTOPILOT_PX4, base,
                                               self.custom_mode(), state, 3)
        if name == "SYS_STATUS":
            present, enabled, health = sys_status_bits(armable=not self.fc.failsafe)
            return A.MAVLink_sys_status_message(present, enabled, health, 0, 16200, -1, -1,
                                                min(10000, int(self.drop_rate_permille) * 10),
                                                min(65535, int(self.errors_comm)), 0, 0, 0, 0)
        if name == "EXTENDED_SYS_STATE":
            landed = A.MAV_LANDED_STATE_IN_AIR if self.commander is None else self.commander.landed
            return A.MAVLink_extended_sys_state_message(A.MAV_VTOL_STATE_UNDEFINED, landed)
        if name == "AUTOPILOT_VERSION":
            caps = (A.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | A.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | A.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
            return A.MAVLink_autopilot_version_message(caps, (1 << 24) | (16 << 16) | 255, 0, 0, 0,
                                                       [0] * 8, [0] * 8, [0] * 8, 0, 0, 1)
        if name in Telemetry.NAMES:
            if name == "PING":
                self._ping_seq += 1
            return self.telemetry.build(name, t_ns, s, self._ping_seq)
        if s is None:
            return None  # no estimate yet
        q = [float(v) for v in s.quat]
        p = [float(v) for v in s.pos_ned]
        v = [float(x) for x in s.vel_ned]
        w = [float(x) for x in s.omega_frd]
        if name == "ATTITUDE":
            r, pi, y = euler_from_quat(q)
            return A.MAVLink_attitude_message(ms, r, pi, y, w[0], w[1], w[2])
        if name == "ATTITUDE_QUATERNION":
            return A.MAVLink_attitude_quaternion_message(ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2],
                                                         [0.0, 0.0, 0.0, 0.0])
        if name == "LOCAL_POSITION_NED":
            return A.MAVLink_local_position_ned_message(ms, p[0], p[1], p[2], v[0], v[1], v[2])
        if name == "ODOMETRY":
            vb = rotate_world_to_body(q, v)
            cov = [NAN] + [0.0] * 20
            return A.MAVLink_odometry_message(us, A.MAV_FRAME_LOCAL_NED, A.MAV_FRAME_BODY_FRD,
                                              p[0], p[1], p[2], q, vb[0], vb[1], vb[2], w[0], w[1], w[2],
                                              cov, cov, 0, A.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)
        if name == "DEBUG_VECT":
            return A.MAVLink_debug_vect_message(px4.SWING_NAME.encode(), us, float(s.swing_n),
                                                float(s.swing_e), 0.0)
        return None
