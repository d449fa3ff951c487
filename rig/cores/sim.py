"""The sim's whole tick as one core: motor commands in, one physics step, truth messages out.

    core = SimCore(profile)
    out = core.start()                  # the state at t = 0
    out = core.step(actuator_messages)  # one physics step (1/physics_hz)
    out = core.step(msgs, n=core.steps_to_output())   # up to the next publish: one C call
    out.state, out.payload              # when a publish is due (publish_hz), else None
    out.clock                           # 10 Hz `sim/clock` (its wall fields are the driver's)
    out.done                            # duration_s reached

Motor commands are checked before they reach the plant (`ActuatorGate`): a bad one is
dropped and counted by reason in `core.gate.rejected`, and the last good command stays
applied -- for the ESCs' signal-loss timeout, after which they cut the motors (AM32's rule,
rig/physics/esc.py; `out.events` says so). The core has no bus, no clock and no process: `nodes/sim.py`
paces it on the wall clock, `rig/lockstep.py` in sim-time order.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from rig.messages import ActuatorMotors, Event, PayloadState, SimClock, SimState
from rig.physics import VEHICLES, Payload, Plant, PlantState, Wind
from rig.physics.esc import Esc
from rig.physics.mjcf import LEG_HEIGHT_M
from rig.profile import Profile, to_dict

CLOCK_HZ = 10


def build_plant(p: Profile) -> Plant:
    """The plant a profile describes (also used by tests and benchmarks)."""
    payload = Payload(**to_dict(p.payload))  # PayloadCfg's fields are Payload's
    wind = Wind(tuple(p.wind.mean_ned_mps), p.wind.gust_std_mps, p.wind.gust_tau_s, seed=p.seed)
    return Plant(VEHICLES[p.vehicle.name], payload, physics_dt_s=1.0 / p.nodes.sim.physics_hz,
                 wind=wind, initial_pos_ned=start_pos_ned(p), seed=p.seed,
                 ground=p.scenario.start == "ground")


def start_pos_ned(p: Profile) -> tuple[float, float, float]:
    """Where the vehicle starts: hovering at hover_alt_m above home, or landed on the floor."""
    if p.scenario.start == "ground":
        return (0.0, 0.0, -LEG_HEIGHT_M)
    return (0.0, 0.0, -p.scenario.hover_alt_m)


def state_msgs(s: PlantState) -> tuple[SimState, PayloadState]:
    state = SimState(stamp_ns=s.t_ns, position=s.pos_ned.tolist(), velocity=s.vel_ned.tolist(),
                     acceleration=s.acc_ned.tolist(), q=s.quat.tolist(),
                     angular_velocity=s.omega_frd.tolist(), motor_thrust=s.motor_thrust_n.tolist())
    payload = PayloadState(stamp_ns=s.t_ns, swing_n=s.swing_n, swing_e=s.swing_e,
                           swing_rate_n=s.swing_rate_n, swing_rate_e=s.swing_rate_e,
                           position=s.payload_pos_ned.tolist())
    return state, payload


class ActuatorGate:
    """Accepts only in-range, fresh actuator commands; counts the rest by reason.

    - "range": a value outside [0, 1] (a valid-looking absurd motor command; NaN fails too);
    - "no_state_seq": no `state_seq` (every fc command names the state it was computed from);
    - "stale": `state_seq` not newer than the last applied command's (old or replayed);
    - "future": `state_seq` newer than the last state the sim published (forged).
    """

    def __init__(self) -> None:
        self.last_state_seq = -1
        self.rejected: dict[str, int] = {}

    def check(self, msg: ActuatorMotors, newest_state_seq: int) -> bool:
        reason = ""
        if not all(0.0 <= u <= 1.0 for u in msg.control):  # NaN fails too
            reason = "range"
        elif msg.state_seq < 0:
            reason = "no_state_seq"
        elif msg.state_seq <= self.last_state_seq:
            reason = "stale"
        elif msg.state_seq > newest_state_seq:
            reason = "future"
        if reason:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            return False
        self.last_state_seq = msg.state_seq
        return True


@dataclass
class SimOutputs:
    """What one sim tick publishes (None: not due on this tick)."""

    state: SimState | None = None
    payload: PayloadState | None = None
    clock: SimClock | None = None
    done: bool = False
    events: list[Event] = field(default_factory=list)  # `sim/event`: the ESCs' cut / re-arm


class SimCore:
    """The sim node's tick; see the module docstring.

    States are numbered from 0 in the order the core emits them; a driver publishes every
    one, so the n-th state goes out with seq n and `ActuatorGate` can tell a fresh command
    (it names the state it was computed from) from a stale or forged one.
    """

    def __init__(self, profile: Profile) -> None:
        sim = profile.nodes.sim
        self.plant = build_plant(profile)
        self.gate = ActuatorGate()
        self._events: list[Event] = []
        self.esc = Esc(sim.esc_timeout_s, 1.0 / sim.physics_hz, on_event=self._esc_event)
        self.n_steps = round(profile.duration_s * sim.physics_hz)
        self._publish_every = round(sim.physics_hz / sim.publish_hz)
        self._clock_every = round(sim.physics_hz / CLOCK_HZ)
        self._cmd = np.full(4, self.plant.hover_cmd)
        self._k = 0
        self._states = 0  # states emitted so far

    @property
    def k(self) -> int:
        """Physics steps taken."""
        return self._k

    @property
    def t_ns(self) -> int:
        return self.plant.t_ns

    def start(self) -> SimOutputs:
        """The state (and clock) at t = 0, before the first physics step."""
        return self._observe(clock=True)

    def steps_to_output(self) -> int:
        """Physics steps until the next one that publishes a state or a clock, or the last."""
        k = self._k
        return min(self._publish_every - k % self._publish_every,
                   self._clock_every - k % self._clock_every, max(1, self.n_steps - k))

    def step(self, actuators: Iterable[ActuatorMotors] = (), late_s: float = 0.0, n: int = 1
             ) -> SimOutputs:
        """Apply the newest acceptable command (oldest first: the last one wins), one physics
        step; `late_s`: how late the driver ran this step (its own catch-up; rig/physics/esc.py).

        `n` > 1: n steps holding the commands, the same bits as one call and n - 1 calls with
        no actuators; at most `steps_to_output()`, since only the last step's outputs return."""
        if not 1 <= n <= self.steps_to_output():
            raise ValueError(f"sim core: n = {n} steps passes an output (at most {self.steps_to_output()})")
        for msg in actuators:
            if self.gate.check(msg, self._states - 1):
                self._cmd[:] = msg.control
        token = self.gate.last_state_seq
        u = self.esc.update(self._cmd, token, late_s)
        held = self.esc.hold(n - 1, late_s)  # the ESC's steps with nothing to change: one C call
        self.plant.step(u, 1 + held)
        for _ in range(n - 1 - held):
            self.plant.step(self.esc.update(self._cmd, token, late_s))
        self._k += n
        k = self._k
        if k % self._publish_every == 0:
            out = self._observe(clock=k % self._clock_every == 0)
        else:
            out = SimOutputs(clock=self._clock() if k % self._clock_every == 0 else None)
        out.done = k >= self.n_steps
        if self._events:
            out.events, self._events = self._events, []
        if out.clock is not None:
            out.clock.done = out.done
        return out

    def _observe(self, clock: bool) -> SimOutputs:
        state, payload = state_msgs(self.plant.state())
        self._states += 1
        return SimOutputs(state=state, payload=payload, clock=self._clock() if clock else None)

    def _esc_event(self, kind: str, detail: str) -> None:
        self._events.append(Event(stamp_ns=self.plant.t_ns, node="sim", kind=kind, detail=detail))

    def _clock(self) -> SimClock:
        return SimClock(stamp_ns=self.plant.t_ns, realtime_factor=0.0, overruns=0)
