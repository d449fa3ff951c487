"""One typed struct per topic, JSON on the wire, JSON Schema for the MCAP channels.

Every message carries
- `stamp_ns`: sim time the data refers to (ns since the run started),
- `sent_ns`: the sender's wall clock at publish (Unix epoch ns, for latency),
- `seq`: a per-publisher counter (for loss accounting).
`Publisher.put` fills `sent_ns` and `seq`. Field names follow px4_msgs where a counterpart
exists (VehicleOdometry, TrajectorySetpoint, ActuatorMotors); units SI, frame NED, body FRD,
quaternions w-first. Which topic carries which struct, who publishes it and how often is
rig/registry.py's table.

JSON has no NaN: a setpoint field that is "not controlled" (NaN in px4_msgs) is `null` here.

Decoding validates, in msgspec's C decoder and nowhere else: types, required fields, the
lengths of vectors and quaternions (`Vec3`, `Quat`, `Vec4`) and `seq`, `stamp_ns` >= 0 are
constraints of the struct, and JSON cannot carry a non-finite number (msgspec refuses `NaN`,
`Infinity` and out-of-range literals such as `1e999`). So a decoded message is valid, and
`Message.validate` is for messages built in Python (which may hold NaN).

    >>> raw = encode(ActuatorMotors(stamp_ns=4_000_000, control=[0.3, 0.3, 0.3, 0.3]))
    >>> decoder_for(ActuatorMotors).decode(raw).control
    [0.3, 0.3, 0.3, 0.3]
"""

from __future__ import annotations

import math
from functools import cache
from typing import Annotated, Any

import msgspec
from msgspec import Meta

Vec3 = Annotated[list[float], Meta(min_length=3, max_length=3)]
OptVec3 = Annotated[list[float | None], Meta(min_length=3, max_length=3)]
Quat = Annotated[list[float], Meta(min_length=4, max_length=4)]  # w-first
Vec4 = Annotated[list[float], Meta(min_length=4, max_length=4)]  # one value per rotor
NonNegInt = Annotated[int, Meta(ge=0)]


class Message(msgspec.Struct, kw_only=True):
    """Fields every message has."""

    stamp_ns: NonNegInt = 0  # sim time, ns since the run started
    sent_ns: int = 0  # sender wall clock at publish, ns since the Unix epoch
    seq: NonNegInt = 0  # per-publisher counter, starts at 0

    def validate(self) -> None:
        """Raise ValueError if a field is non-finite or has the wrong length (for a message
        built in Python; a decoded one was checked by its decoder)."""
        for name in self.__struct_fields__:
            value = getattr(self, name)
            if isinstance(value, float):
                if not math.isfinite(value):
                    raise ValueError(f"{name}: not finite")
            elif isinstance(value, list):
                expected = _LENGTHS.get(name)
                if expected is not None and len(value) != expected:
                    raise ValueError(f"{name}: expected {expected} values, got {len(value)}")
                for v in value:
                    if isinstance(v, float) and not math.isfinite(v):
                        raise ValueError(f"{name}: not finite")
        if self.seq < 0 or self.stamp_ns < 0:
            raise ValueError("seq and stamp_ns must be >= 0")


_LENGTHS = {
    "position": 3, "velocity": 3, "acceleration": 3, "q": 4, "angular_velocity": 3,
    "motor_thrust": 4, "control": 4, "velocity_setpoint": 3,
}


# -- sim -------------------------------------------------------------------------------
class SimState(Message, kw_only=True):
    """`sim/state`: ground truth of the vehicle (not what the fc sees)."""

    position: Vec3  # m, NED
    velocity: Vec3  # m/s, NED
    acceleration: Vec3  # m/s^2, NED, kinematic (gravity not included)
    q: Quat  # body FRD -> NED, w-first
    angular_velocity: Vec3  # rad/s, body FRD
    motor_thrust: Vec4  # N, per rotor, PX4 motor order


class PayloadState(Message, kw_only=True):
    """`sim/payload`: ground truth of the payload."""

    swing_n: float  # rad, cable towards North from vertical (swing about the East axis)
    swing_e: float  # rad, cable towards East from vertical
    swing_rate_n: float  # rad/s
    swing_rate_e: float  # rad/s
    position: Vec3  # m, NED, of the (first) payload mass


class SimClock(Message, kw_only=True):
    """`sim/clock` at 10 Hz: progress of the simulation."""

    realtime_factor: float  # sim time / wall time since start
    overruns: int  # state periods that started over a period after their absolute deadline
    done: bool = False  # true once duration_s of sim time has run


# -- fc --------------------------------------------------------------------------------
class ActuatorMotors(Message, kw_only=True):
    """`fc/actuators`: normalized motor commands [0, 1], PX4 motor order."""

    control: Vec4
    state_seq: int = -1  # seq of the sim/state these were computed from (for latency)


class VehicleOdometry(Message, kw_only=True):
    """`fc/odometry`: the fc's estimate as sent to the companion (with sensor noise)."""

    position: Vec3  # m, NED
    q: Quat  # w-first
    velocity: Vec3  # m/s, NED
    angular_velocity: Vec3  # rad/s, FRD
    swing_n: float  # rad, cable-angle sensor
    swing_e: float  # rad


class TrajectorySetpoint(Message, kw_only=True):
    """`fc/setpoint`: offboard setpoint from the companion; null = not controlled."""

    position: OptVec3 = msgspec.field(default_factory=lambda: [None, None, None])
    velocity: OptVec3 = msgspec.field(default_factory=lambda: [None, None, None])
    acceleration: OptVec3 = msgspec.field(default_factory=lambda: [None, None, None])
    yaw: float | None = None  # rad


class FcStatus(Message, kw_only=True):
    """`fc/status` at 10 Hz: mode and health (vehicle_status-like)."""

    nav_state: str  # "hold", "offboard_velocity", "offboard_acceleration"
    armed: bool
    failsafe: bool
    offboard_active: bool
    rejected_setpoints: int
    bad_messages: int  # malformed payloads dropped by the fc's subscriptions
    # MAVLink frames refused by the fc's trust gate (rig/mavlink/trust.py), since the start:
    # "<endpoint>/<reason>:<sysid>" -> frames, e.g. "companion/unsigned:77"
    mavlink_refused: dict[str, int] = {}


class AccSetpoint(Message, kw_only=True):
    """`fc/acc_setpoint`: the acceleration setpoint the fc applies (training data)."""

    acceleration: Vec3  # m/s^2, NED, after limiting
    velocity_setpoint: Vec3  # m/s, NED (NaN-free: 0 where not used)
    thrust: float  # normalized collective
    source: str  # nav_state that produced it


class Event(Message, kw_only=True):
    """`<node>/event`: something a person should know happened (failsafe, rejection...)."""

    node: str
    kind: str
    detail: str = ""


# -- companion -------------------------------------------------------------------------
class CompanionStats(Message, kw_only=True):
    """`companion/stats` once per controller tick."""

    controller: str  # "pid" or "mpc"
    status: str  # solver status or "pass-through"
    iterations: int
    solve_wall_s: float
    solve_cpu_s: float
    cycle_s: float  # wall time from tick start to setpoint sent
    period_s: float  # wall time since the previous tick
    deadline_met: bool
    overruns: int  # ticks started after their absolute deadline
    fallbacks: int  # ticks that applied the shifted previous plan
    objective: float
    u: list[float]  # command sent (acc m/s^2 for mpc, velocity m/s for pid)
    reference_velocity: float  # m/s North
    odom_age_s: float  # age of the measurement used
    plan: list[float] = msgspec.field(default_factory=list)  # mpc: planned North acc, m/s^2
    plan_dt_s: float = 0.0  # time between plan entries (0: no plan)


# -- monitor ---------------------------------------------------------------------------
class ProcessStats(Message, kw_only=True):
    """`monitor/<node>`: one process's resource use (psutil)."""

    node: str
    pid: int
    cpu_percent: float  # 100 % = one core, as `top`
    ram_percent: float  # RSS / total memory * 100, as the thesis
    rss_bytes: int
    threads: int
    ctx_voluntary: int
    ctx_involuntary: int


class HostStats(Message, kw_only=True):
    """`monitor/host`: the machine."""

    cpu_percent: float  # all cores, 100 % = every core busy
    per_cpu: list[float]
    load1: float
    mem_percent: float
    cores: int


class Heartbeat(Message, kw_only=True):
    """`<node>/heartbeat` at 5 Hz: a hung node keeps its token but stops beating, and a
    node whose loop stops has `ticks` standing still (what `rig up`'s watchdog reads)."""

    node: str
    counter: int
    ticks: int = 0  # times the node's loop has called ctx.beat(): its progress
    pid: int = 0  # OS process id (the monitor samples it)
    host: str = ""  # hostname the node runs on


class RunControl(Message, kw_only=True):
    """`ctl`: commands from `rig up` to the nodes."""

    command: str  # "start" or "stop"


# -- mavlink link: see rig/mavlink/ -------------------------------------------------------
class LinkStats(Message, kw_only=True):
    """`mavlink/<side>` once a second: one end of a MAVLink link (fc, gcs, companion) or the
    emulated UART between them (uart). Rates are over the last `window_s` of wall time."""

    side: str  # "fc", "gcs", "companion" or "uart"
    url: str  # pymavlink-style endpoint, or "fc->companion" for the uart relay
    window_s: float
    tx_bytes: int  # totals since the link opened
    rx_bytes: int
    tx_msgs: int
    rx_msgs: int
    tx_bytes_per_s: float
    rx_bytes_per_s: float
    tx_msgs_per_s: float
    rx_msgs_per_s: float
    bad_frames: int  # CRC / framing errors (malformed frames), counted and skipped
    unknown_msgs: int  # frames with a message id this end cannot decode
    ignored_msgs: int  # decoded but not handled here (or not addressed to us)
    seq_gaps: int  # frames lost: gaps in the peer's MAVLink seq (uart: frames the relay dropped)
    dropped_bytes: int = 0  # uart relay: bytes dropped because its buffer was full
    capacity_bytes_per_s: float = 0.0  # baud / 10 on a UART; 0 = not limited (UDP)
    utilization: float = 0.0  # offered bytes/s / capacity (busiest direction); 0 if unlimited
    saturated: bool = False  # offered load above 95 % of capacity, or bytes dropped
    latency_ms: float = 0.0  # companion: TIMESYNC round trip / 2 (median over the window)
    latency_n: int = 0  # samples behind latency_ms (0 = not measured)
    detail: str = ""  # what the numbers mean for this side (e.g. why it is saturated)
    refused: dict[str, int] = {}  # trust gate: "<reason>:<sysid>" -> frames refused (rig/mavlink/trust.py)


class MavlinkSetpoint(Message, kw_only=True):
    """`mavlink/setpoint`: every SET_POSITION_TARGET_LOCAL_NED the fc received, decoded."""

    type_mask: int
    coordinate_frame: int
    velocity: OptVec3  # null where the type_mask ignores it (or the value was NaN)
    acceleration: OptVec3
    yaw: float | None = None
    accepted: bool = True
    reason: str = ""  # why it was refused (type_mask / frame / range)
    sender: str = ""  # "companion" or "gcs": the endpoint it came in on


def _enc_hook(obj: Any) -> Any:
    """numpy scalars and arrays encode as plain numbers and lists."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise NotImplementedError(f"cannot encode {type(obj).__name__}")


_ENCODER = msgspec.json.Encoder(enc_hook=_enc_hook)


def encode(msg: Message) -> bytes:
    return _ENCODER.encode(msg)


@cache
def decoder_for(msg_type: type[Any]) -> msgspec.json.Decoder[Any]:
    return msgspec.json.Decoder(msg_type)


def json_schema(msg_type: type[Message]) -> dict[str, Any]:
    """JSON Schema of a message type (for MCAP channels; Foxglove reads it)."""
    schema = msgspec.json.schema(msg_type)
    # msgspec puts the struct under $defs; inline the root for viewers that want it flat.
    ref = schema.get("$ref", "")
    defs = schema.get("$defs", {})
    if ref.startswith("#/$defs/"):
        root = dict(defs[ref.split("/")[-1]])
        if len(defs) > 1:
            root["$defs"] = defs
        return root
    return schema
