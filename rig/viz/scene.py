"""The 3D scene of a flight in Foxglove's well-known schemas (pure: no bus, no I/O).

    scene = SceneBuilder(SceneParams(arm_length_m=0.11), rate_hz=30)
    for topic, schema_name, data in scene.on_message("sim/state", state, log_time_ns):
        ...   # write / publish: JSON with the schema rig.viz.schemas.foxglove_schema(schema_name)

Inputs are the rig's decoded messages: `sim/state` (pose, velocity), `sim/payload`,
`fc/setpoint` (velocity setpoint), `fc/acc_setpoint` (applied acceleration setpoint),
`companion/stats` (the velocity reference and the MPC's planned acceleration sequence) and
`*/event`. Every 1/rate_hz of sim time, on a `sim/state`, it emits

- `viz/tf` (foxglove.FrameTransforms): map -> world -> body -> payload, where
  `map` is the viewer's z-up frame (ENU: x East, y North, z Up), `world` the rig's NED world
  (a fixed rotation of map), `body` the vehicle (FRD, at the frame CoM = cable pivot) and
  `payload` the (first) payload mass;
- `viz/scene` (foxglove.SceneUpdate): the cable and payload sphere, arrows for the velocity
  (blue), the velocity setpoint (green) and the acceleration setpoint (red), the MPC's plan
  (the planned North acceleration sequence integrated from the current position and
  velocity: magenta line) and a text label;
- `viz/vehicle` (SceneUpdate, 1 Hz): the airframe in `body` (hub, X arms, 4 rotors, the
  front ones orange), frame-locked, so it moves with the transforms;
- `viz/trail` (SceneUpdate, `trail_hz`): the last `trail_s` of vehicle and payload path;

and on each event a `viz/log` (foxglove.Log) line. Header timestamps are the log time the
caller passes (the MCAP log time: wall clock in real time, sim time in lockstep), so the
transforms and the timeline agree. Set the 3D panel's display frame to `map`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, NamedTuple

import msgspec

from rig.physics.vehicles import VEHICLES

TF_TOPIC = "viz/tf"
SCENE_TOPIC = "viz/scene"
VEHICLE_TOPIC = "viz/vehicle"
TRAIL_TOPIC = "viz/trail"
LOG_TOPIC = "viz/log"
#: topic -> Foxglove schema name of what the builder emits
VIZ_TOPICS = {TF_TOPIC: "foxglove.FrameTransforms", SCENE_TOPIC: "foxglove.SceneUpdate",
              VEHICLE_TOPIC: "foxglove.SceneUpdate", TRAIL_TOPIC: "foxglove.SceneUpdate",
              LOG_TOPIC: "foxglove.Log"}
VEHICLE_PERIOD_NS = 1_000_000_000  # the airframe does not change: once a second is enough
INPUT_TOPICS = frozenset({"sim/state", "sim/payload", "fc/setpoint", "fc/acc_setpoint",
                          "companion/stats"})
FRAMES = ("map", "world", "body", "payload")
_H = math.sqrt(0.5)
#: map (ENU) -> world (NED): x_ned = North = y_enu, z_ned = -z_enu (180 deg about (1,1,0)/sqrt 2)
MAP_TO_WORLD = {"x": _H, "y": _H, "z": 0.0, "w": 0.0}
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"x": 0.0, "y": 0.0, "z": 0.0}
_ENCODER = msgspec.json.Encoder()

ORANGE = (1.0, 0.5, 0.1, 0.8)
GREY = (0.35, 0.35, 0.4, 0.8)
DARK = (0.15, 0.15, 0.18, 1.0)
CABLE = (0.55, 0.55, 0.6, 1.0)
PAYLOAD = (0.95, 0.8, 0.1, 1.0)
VEL = (0.2, 0.5, 1.0, 1.0)
VEL_SP = (0.1, 0.85, 0.3, 1.0)
ACC_SP = (1.0, 0.25, 0.2, 1.0)
PLAN = (0.9, 0.2, 0.9, 1.0)
TRAIL = (0.2, 0.5, 1.0, 0.5)
PAYLOAD_TRAIL = (0.95, 0.8, 0.1, 0.5)

_LEVEL = {"node_failed": 4, "failsafe": 3, "bad_input": 3, "offboard_lost": 3,
          "setpoint_rejected": 3}  # foxglove.Log levels: 2 INFO, 3 WARNING, 4 ERROR


class VizMessage(NamedTuple):
    topic: str
    schema_name: str
    data: bytes  # JSON


@dataclass(frozen=True)
class SceneParams:
    arm_length_m: float = 0.11  # CoM to rotor axis (the vehicle's)
    payload_radius_m: float = 0.04
    arrow_s: float = 0.5  # arrow length per unit: 1 m/s (or 1 m/s^2) draws 0.5 m
    trail_s: float = 4.0  # path shown behind the vehicle and payload
    trail_hz: float = 10.0


def scene_params(vehicle: str) -> SceneParams:
    """The scene's geometry for an airframe (profile `vehicle.name`): its arm length."""
    v = VEHICLES.get(vehicle)
    return SceneParams() if v is None else SceneParams(arm_length_m=v.arm_length_m)


def _time(ns: int) -> dict[str, int]:
    ns = max(0, int(ns))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec(v: Any) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _color(c: tuple[float, float, float, float]) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def _pose(pos: Any = None, quat: dict[str, float] | None = None) -> dict[str, Any]:
    return {"position": _ORIGIN if pos is None else _vec(pos), "orientation": quat or _IDENTITY}


def _quat_xyzw(q_wxyz: Any) -> dict[str, float]:
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}


def rotate_inverse(q_wxyz: Any, v: Any) -> tuple[float, float, float]:
    """R(q)^T v: a world (NED) vector in the body frame (FRD), q w-first body -> world."""
    w, x, y, z = (float(c) for c in q_wxyz)
    x, y, z = -x, -y, -z  # conjugate
    vx, vy, vz = (float(c) for c in v)
    # t = 2 q_vec x v; v' = v + w t + q_vec x t
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def _x_to(d: tuple[float, float, float]) -> dict[str, float]:
    """The quaternion that turns +x onto the unit vector d (an arrow's orientation)."""
    w, x, y, z = 1.0 + d[0], 0.0, -d[2], d[1]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-9:  # d = -x
        return {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    return {"x": x / n, "y": y / n, "z": z / n, "w": w / n}


def _arrow(origin: Any, vec: Any, scale: float, color: tuple[float, float, float, float],
           ) -> list[dict[str, Any]]:
    """An arrow from `origin` along `vec` (world NED), `scale` m per unit; none if ~0."""
    n = math.sqrt(sum(float(c) ** 2 for c in vec))
    if n < 1e-3 or not math.isfinite(n):
        return []
    length = n * scale
    head = min(0.08, 0.4 * length)
    return [{"pose": _pose(origin, _x_to(tuple(float(c) / n for c in vec))),  # type: ignore[arg-type]  # a 3-tuple of floats by construction
             "shaft_length": length - head, "shaft_diameter": 0.015, "head_length": head,
             "head_diameter": 0.04, "color": _color(color)}]


def _point(p: Any) -> dict[str, float]:
    """A foxglove.Point3 to 0.1 mm (shorter JSON than 17 digits)."""
    return {"x": round(p[0], 4), "y": round(p[1], 4), "z": round(p[2], 4)}


def _line(points: list[dict[str, float]], color: tuple[float, float, float, float],
          thickness: float) -> dict[str, Any]:
    return {"type": 0, "pose": _pose(), "thickness": thickness, "scale_invariant": False,
            "points": list(points), "color": _color(color), "colors": [], "indices": []}


def entity(ns: int, frame_id: str, eid: str, *, frame_locked: bool = False, **prims: Any
           ) -> dict[str, Any]:
    """A foxglove.SceneEntity with every field Foxglove needs (empty lists where unused)."""
    e: dict[str, Any] = {"timestamp": _time(ns), "frame_id": frame_id, "id": eid,
                         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": frame_locked,
                         "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[kind] = prims.get(kind, [])
    return e


def vehicle_primitives(arm_m: float) -> dict[str, list[dict[str, Any]]]:
    """The airframe in the body frame (FRD): hub, two X arms, 4 rotors (PX4 order)."""
    a = arm_m / math.sqrt(2.0)
    rotor_r = 0.45 * arm_m
    rotors = [(+a, +a, ORANGE), (-a, -a, GREY), (+a, -a, ORANGE), (-a, +a, GREY)]  # 1..4
    cyl = [{"pose": _pose((x, y, -0.15 * arm_m)), "size": _vec((2 * rotor_r, 2 * rotor_r, 0.01)),
            "bottom_scale": 1.0, "top_scale": 1.0, "color": _color(c)} for x, y, c in rotors]
    arm_len = 2 * arm_m
    q45 = {"x": 0.0, "y": 0.0, "z": math.sin(math.pi / 8), "w": math.cos(math.pi / 8)}
    q135 = {"x": 0.0, "y": 0.0, "z": math.sin(3 * math.pi / 8), "w": math.cos(3 * math.pi / 8)}
    cubes = [
        {"pose": _pose(None, None), "size": _vec((0.5 * arm_m, 0.35 * arm_m, 0.2 * arm_m)),
         "color": _color(DARK)},
        {"pose": _pose(None, q45), "size": _vec((arm_len, 0.08 * arm_m, 0.06 * arm_m)), "color": _color(DARK)},
        {"pose": _pose(None, q135), "size": _vec((arm_len, 0.08 * arm_m, 0.06 * arm_m)), "color": _color(DARK)},
    ]
    return {"cubes": cubes, "cylinders": cyl}


class SceneBuilder:
    """Turns the rig's messages into Foxglove scene messages at `rate_hz` of sim time."""

    def __init__(self, params: SceneParams | None = None, rate_hz: float = 30.0) -> None:
        self.p = params or SceneParams()
        self.period_ns = round(1e9 / rate_hz) if rate_hz > 0 else 0
        self._next_ns: int | None = None
        self._payload: Any = None
        self._vel_sp: list[float | None] = [None, None, None]
        self._acc_sp: Any = None
        self._stats: Any = None
        trail_n = max(2, int(self.p.trail_s * self.p.trail_hz))
        self._trail: deque[dict[str, float]] = deque(maxlen=trail_n)  # foxglove.Point3
        self._ptrail: deque[dict[str, float]] = deque(maxlen=trail_n)
        self._trail_period_ns = round(1e9 / self.p.trail_hz)
        self._next_trail_ns = 0
        self._next_vehicle_ns = 0
        self._vehicle = vehicle_primitives(self.p.arm_length_m)

    def _restart(self) -> None:
        self._next_ns = None
        self._next_trail_ns = self._next_vehicle_ns = 0
        self._trail.clear()
        self._ptrail.clear()

    @staticmethod
    def wants(topic: str) -> bool:
        return topic in INPUT_TOPICS or topic.endswith("/event")

    def on_message(self, topic: str, msg: Any, log_time_ns: int) -> list[VizMessage]:
        """Take one decoded message; return what to write or publish now (often nothing)."""
        if self.period_ns == 0 or msg is None:
            return []
        if topic == "sim/state":
            return self._on_state(msg, log_time_ns)
        if topic == "sim/payload":
            self._payload = msg
        elif topic == "fc/setpoint":
            self._vel_sp = list(msg.velocity)
        elif topic == "fc/acc_setpoint":
            self._acc_sp = msg
        elif topic == "companion/stats":
            self._stats = msg
        elif topic.endswith("/event"):
            text = f"{msg.kind}: {msg.detail}" if msg.detail else msg.kind
            log = {"timestamp": _time(log_time_ns), "level": _LEVEL.get(msg.kind, 2), "message": text,
                   "name": msg.node, "file": "", "line": 0}
            return [VizMessage(LOG_TOPIC, VIZ_TOPICS[LOG_TOPIC], _ENCODER.encode(log))]
        return []

    # ------------------------------------------------------------------ the scene tick
    def _on_state(self, s: Any, log_ns: int) -> list[VizMessage]:
        t = s.stamp_ns
        if self._next_ns is not None and t < self._next_ns - self.period_ns:
            self._restart()  # sim time went back: a replay's next pass, or a new run
        if self._next_ns is not None and t < self._next_ns:
            return []
        self._next_ns = (t if self._next_ns is None else self._next_ns) + self.period_ns
        if self._next_ns <= t:  # a gap in the stream: do not try to catch up
            self._next_ns = t + self.period_ns
        pos = tuple(float(c) for c in s.position)
        pl = self._payload
        if pl is not None:
            d_frd = rotate_inverse(s.q, [pl.position[i] - pos[i] for i in range(3)])
        else:
            d_frd = (0.0, 0.0, 0.0)
        out: list[VizMessage] = []
        if t >= self._next_vehicle_ns:
            self._next_vehicle_ns = t + VEHICLE_PERIOD_NS
            veh = {"deletions": [], "entities": [
                entity(log_ns, "body", "vehicle", frame_locked=True, **self._vehicle)]}
            out.append(VizMessage(VEHICLE_TOPIC, VIZ_TOPICS[VEHICLE_TOPIC], _ENCODER.encode(veh)))
        if t >= self._next_trail_ns:
            self._next_trail_ns = t + self._trail_period_ns
            self._trail.append(_point(pos))
            if pl is not None:
                self._ptrail.append(_point(pl.position))
            lines = [_line(self._trail, TRAIL, 0.01)]
            if self._ptrail:
                lines.append(_line(self._ptrail, PAYLOAD_TRAIL, 0.01))
            trail = {"deletions": [], "entities": [entity(log_ns, "world", "trail", lines=lines)]}
            out.append(VizMessage(TRAIL_TOPIC, VIZ_TOPICS[TRAIL_TOPIC], _ENCODER.encode(trail)))
        tf = {"transforms": [
            {"timestamp": _time(log_ns), "parent_frame_id": "map", "child_frame_id": "world",
             "translation": _ORIGIN, "rotation": MAP_TO_WORLD},
            {"timestamp": _time(log_ns), "parent_frame_id": "world", "child_frame_id": "body",
             "translation": _vec(pos), "rotation": _quat_xyzw(s.q)},
            {"timestamp": _time(log_ns), "parent_frame_id": "body", "child_frame_id": "payload",
             "translation": _vec(d_frd), "rotation": _IDENTITY},
        ]}
        ents = []
        if pl is not None:
            ents.append(entity(log_ns, "body", "cable", frame_locked=True,
                               lines=[_line([_ORIGIN, _vec(d_frd)], CABLE, 0.006)]))
            ents.append(entity(log_ns, "payload", "payload", frame_locked=True, spheres=[{
                "pose": _pose(), "size": _vec([2 * self.p.payload_radius_m] * 3),
                "color": _color(PAYLOAD)}]))
        ents.append(self._arrows(s, pos, log_ns))
        ents.append(self._plan(s, pos, log_ns))
        ents.append(self._label(s, pos, log_ns))
        scene = {"deletions": [], "entities": ents}
        return [VizMessage(TF_TOPIC, VIZ_TOPICS[TF_TOPIC], _ENCODER.encode(tf)),
                VizMessage(SCENE_TOPIC, VIZ_TOPICS[SCENE_TOPIC], _ENCODER.encode(scene)), *out]

    def velocity_setpoint(self) -> list[float] | None:
        """The velocity setpoint (NED): fc/setpoint where set, else the companion's North
        reference (the MPC sends accelerations; its target is the reference)."""
        sp = self._vel_sp
        st = self._stats
        north = sp[0] if sp[0] is not None else (st.reference_velocity if st is not None else None)
        if north is None and sp[1] is None and sp[2] is None:
            return None
        return [north or 0.0, sp[1] or 0.0, sp[2] or 0.0]

    def _arrows(self, s: Any, pos: tuple[float, ...], ns: int) -> dict[str, Any]:
        k = self.p.arrow_s
        arrows = _arrow(pos, s.velocity, k, VEL)
        vsp = self.velocity_setpoint()
        if vsp is not None:
            arrows += _arrow(pos, vsp, k, VEL_SP)
        if self._acc_sp is not None:
            arrows += _arrow(pos, self._acc_sp.acceleration, k, ACC_SP)
        return entity(ns, "world", "arrows", arrows=arrows)

    def _plan(self, s: Any, pos: tuple[float, ...], ns: int) -> dict[str, Any]:
        st = self._stats
        plan = getattr(st, "plan", None) if st is not None else None
        if not plan or not st.plan_dt_s > 0:
            return entity(ns, "world", "plan")
        dt = st.plan_dt_s
        n, v = pos[0], float(s.velocity[0])
        e, d = round(pos[1], 4), round(pos[2], 4)
        pts = [_point(pos)]
        for a in plan:
            n += v * dt + 0.5 * a * dt * dt
            v += a * dt
            pts.append({"x": round(n, 4), "y": e, "z": d})
        return entity(ns, "world", "plan", lines=[_line(pts, PLAN, 0.012)])

    def _label(self, s: Any, pos: tuple[float, ...], ns: int) -> dict[str, Any]:
        pl = self._payload
        swing = f"  swing {math.degrees(pl.swing_n):+.1f} deg" if pl is not None else ""
        vsp = self.velocity_setpoint()
        sp = f" (sp {vsp[0]:.2f})" if vsp is not None else ""
        text = f"t {s.stamp_ns / 1e9:.2f} s  vN {s.velocity[0]:+.2f} m/s{sp}{swing}"
        return entity(ns, "world", "label", texts=[{
            "pose": _pose((pos[0], pos[1], pos[2] - 0.35)), "billboard": True, "font_size": 14.0,
            "scale_invariant": True, "color": _color((1.0, 1.0, 1.0, 1.0)), "text": text}])
