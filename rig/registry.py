"""The one table of the rig's topics and nodes; everything else reads it.

    from rig import registry
    registry.type_for_topic("fc/actuators")     # ActuatorMotors
    registry.topic("fc/actuators").control       # True: on the control path
    registry.RIG_NODES                           # the processes of `rig up`, in start order
    registry.publishes("fc")                     # the keys the fc may put (the router's ACL)

A topic's key (relative to `rig/<ns>/`; `*` matches one key segment), message type, publisher,
nominal rate and whether it is on the control path are written here once, as PX4 keeps its
uORB topics in one set of `.msg` files. Access control (rig/access.py), the launcher, the
monitor, the fuzzer, the bench floor, the recorder, the live view and the Foxglove layout
derive their own lists from it. `tests/test_registry.py` checks that each node publishes
only what the table gives it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from rig.messages import (
    AccSetpoint,
    ActuatorMotors,
    CompanionStats,
    Event,
    FcStatus,
    Heartbeat,
    HostStats,
    LinkStats,
    MavlinkSetpoint,
    Message,
    PayloadState,
    ProcessStats,
    RunControl,
    SimClock,
    SimState,
    TrajectorySetpoint,
    VehicleOdometry,
)

EVERY_NODE = "*"
"""The publisher of `<node>/event` and `<node>/heartbeat`: each node, under its own name."""


@dataclass(frozen=True)
class Topic:
    key: str  # relative to rig/<ns>/; `*` matches one key segment
    type: type[Message]
    publisher: str  # the role that puts it (EVERY_NODE: each node its own)
    rate: str  # nominal rate, for a reader: "250 Hz", "1/Ts", "on change"
    control: bool = False  # on the control path: express, never dropped, node priority


TOPICS: tuple[Topic, ...] = (
    Topic("sim/state", SimState, "sim", "250 Hz (sim.publish_hz)", control=True),
    Topic("sim/payload", PayloadState, "sim", "with each state", control=True),
    Topic("sim/clock", SimClock, "sim", "10 Hz"),
    Topic("fc/actuators", ActuatorMotors, "fc", "one per state", control=True),
    Topic("fc/odometry", VehicleOdometry, "fc", "one per state", control=True),
    Topic("fc/setpoint", TrajectorySetpoint, "companion", "1/Ts", control=True),
    Topic("fc/status", FcStatus, "fc", "10 Hz"),
    Topic("fc/acc_setpoint", AccSetpoint, "fc", "velocity-loop rate"),
    Topic("companion/stats", CompanionStats, "companion", "1/Ts"),
    Topic("companion/odometry", VehicleOdometry, "companion", "as received over MAVLink"),
    Topic("mavlink/setpoint", MavlinkSetpoint, "fc", "each SET_POSITION_TARGET received"),
    Topic("mavlink/fc", LinkStats, "fc", "1 Hz"),
    Topic("mavlink/gcs", LinkStats, "fc", "1 Hz"),
    Topic("mavlink/companion", LinkStats, "companion", "1 Hz"),
    Topic("mavlink/uart", LinkStats, "rig", "1 Hz"),
    Topic("monitor/host", HostStats, "monitor", "monitor.rate_hz"),
    Topic("*/event", Event, EVERY_NODE, "on change"),
    Topic("*/heartbeat", Heartbeat, EVERY_NODE, "node.heartbeat_hz"),
    Topic("*/host", HostStats, "monitor", "monitor.rate_hz"),  # a second host's monitor_<tag>/host
    Topic("monitor/*", ProcessStats, "monitor", "monitor.rate_hz"),  # after */event, */heartbeat
    Topic("ctl", RunControl, "rig", "start and stop"),
)
"""Every topic. Exact keys are looked up first; patterns in this order."""


@dataclass(frozen=True)
class Node:
    role: str
    what: str
    subscribes: tuple[str, ...] = ()  # what its node process listens to (nodes/*.py)
    wake: str = "poll"  # what wakes it: the bench floor's model of it (rig/bench_floor.py)
    launched: bool = False  # one of the processes `rig up` starts by default
    off_control_path: bool = False  # the router drops toward it rather than wait for it
    heartbeats: bool = True  # sends <role>/heartbeat (supervised by the watchdog)
    may_also_put: tuple[str, ...] = ()  # keys beyond its topics (the router's ACL)


NODES: tuple[Node, ...] = (
    # rig up's processes, in the order it starts them: the recorder first, so it sees every start
    Node("recorder", "writes run.mcap", ("**",), launched=True, off_control_path=True),
    Node("monitor", "%CPU, RSS of every node and the host", ("*/heartbeat",), launched=True,
         may_also_put=("monitor_$*/**",)),  # a second host's tagged monitor: monitor_<tag>/...
    Node("sim", "the MuJoCo plant", ("fc/actuators",), wake="tick", launched=True),
    Node("fc", "the PX4-like flight controller", ("sim/state", "sim/payload", "fc/setpoint"),
         wake="state", launched=True),
    Node("companion", "the MPC or PID companion", ("fc/odometry",), wake="tick", launched=True),
    Node("foxglove", "the live view (rig up --foxglove)", ("**",), off_control_path=True),
    # not node processes: the launcher, the user's own tools, a read-only observer
    Node("rig", "the launcher: start command, its events", heartbeats=False,
         may_also_put=("rig/**",)),
    Node("fuzz", "rig fuzz: bad messages on purpose", heartbeats=False, may_also_put=("**",)),
    Node("replay", "rig replay --connect", heartbeats=False, may_also_put=("**",)),
    Node("viewer", "a live view or a test's observer: reads only", heartbeats=False),
)

RIG_NODES: tuple[str, ...] = tuple(n.role for n in NODES if n.launched)
VIEWER = "foxglove"
PROCESS_NODES: tuple[str, ...] = tuple(n.role for n in NODES if n.heartbeats)
"""The node processes (the ones that send heartbeats): rig up's and the live view."""
ROLES: tuple[str, ...] = tuple(n.role for n in NODES)
OFF_CONTROL_PATH: tuple[str, ...] = tuple(n.role for n in NODES if n.off_control_path)
CONTROL_TOPICS: frozenset[str] = frozenset(t.key for t in TOPICS if t.control)

_EXACT = {t.key: t for t in TOPICS if "*" not in t.key}
_PATTERNS = [(t.key.split("/"), t) for t in TOPICS if "*" in t.key]


def node(role: str) -> Node:
    return next(n for n in NODES if n.role == role)


@lru_cache(maxsize=4096)
def topic(key: str) -> Topic | None:
    """The registry's entry for a concrete key, or None if the rig does not know it.

    Cached: the recorder asks for every message it receives (~1300 a second), and wildcard
    topics (`monitor/<node>`, `<node>/heartbeat`) would otherwise scan every pattern. Bounded,
    since fuzzed keys are unbounded."""
    if key in _EXACT:
        return _EXACT[key]
    parts = key.split("/")
    for pp, t in _PATTERNS:
        if len(pp) == len(parts) and all(a == "*" or a == b for a, b in zip(pp, parts)):
            return t
    return None


def type_for_topic(key: str) -> type[Message] | None:
    """The message type of a topic, or None if the rig does not know it."""
    t = topic(key)
    return None if t is None else t.type


def publisher_of(key: str) -> str:
    """The role that puts `key` (for `<node>/event` and the like, that node)."""
    t = topic(key)
    if t is None or t.publisher == EVERY_NODE:
        return key.split("/", 1)[0]
    return t.publisher


def publishes(role: str) -> tuple[str, ...]:
    """The keys `role` may put: its topics, its own event and heartbeat, and its extras."""
    n = node(role)
    own = [t.key for t in TOPICS if t.publisher == role and not t.key.startswith("*/")]
    if n.heartbeats:
        own += [f"{role}/event", f"{role}/heartbeat"]
    return tuple(dict.fromkeys(own + list(n.may_also_put)))


def acl_table() -> dict[str, tuple[str, ...]]:
    """role -> the keys it may put: what rig/access.py turns into the router's ACL."""
    return {r: publishes(r) for r in ROLES}
