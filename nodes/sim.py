"""sim node: MuJoCo physics at 1 kHz paced on the wall clock; truth published at 250 Hz.

Subscribes `fc/actuators` (latest value wins) and `ctl` (start); publishes `sim/state`,
`sim/payload` and `sim/clock` (10 Hz, `done` at the end of `duration_s`). Physics starts on
the launcher's `start`, so sim time 0 is the same for every node. A MuJoCo warning or NaN
ends the run with a clear error (exit 3).

Actuator commands are checked before they reach the plant (a bad one is dropped, counted by
reason and reported as a `sim/event` "bad_input", and the last good command stays applied):
- malformed / wrong schema / non-finite / wrong length: dropped by the bus (`Subscription.bad`);
- "range": a value outside [0, 1] (a real attack: a valid-looking absurd motor command);
- "no_state_seq": no `state_seq` (every fc command names the state it was computed from);
- "stale": `state_seq` not newer than the last applied command's (old or replayed commands);
- "future": `state_seq` newer than the last state the sim published (forged).
"""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np

from rig.clock import Ticker
from rig.badinput import BadInputReporter, bad_input_report
from rig.messages import ActuatorMotors, PayloadState, RunControl, SimClock, SimState
from rig.node import NodeContext, log, run_node
from rig.physics import VEHICLES, Payload, Plant, PlantState, Wind
from rig.profile import Profile


def build_plant(p: Profile) -> Plant:
    """The plant a profile describes (also used by tests and benchmarks)."""
    payload = Payload(**dataclasses.asdict(p.payload))  # PayloadCfg's fields are Payload's
    wind = Wind(tuple(p.wind.mean_ned_mps), p.wind.gust_std_mps, p.wind.gust_tau_s, seed=p.seed)
    return Plant(VEHICLES[p.vehicle.name], payload, physics_dt_s=1.0 / p.nodes.sim.physics_hz,
                 wind=wind, initial_pos_ned=(0.0, 0.0, -p.scenario.hover_alt_m), seed=p.seed)


def state_msgs(s: PlantState) -> tuple[SimState, PayloadState]:
    state = SimState(stamp_ns=s.t_ns, position=s.pos_ned.tolist(), velocity=s.vel_ned.tolist(),
                     acceleration=s.acc_ned.tolist(), q=s.quat.tolist(),
                     angular_velocity=s.omega_frd.tolist(), motor_thrust=s.motor_thrust_n.tolist())
    payload = PayloadState(stamp_ns=s.t_ns, swing_n=s.swing_n, swing_e=s.swing_e,
                           swing_rate_n=s.swing_rate_n, swing_rate_e=s.swing_rate_e,
                           position=s.payload_pos_ned.tolist())
    return state, payload


class ActuatorGate:
    """Accepts only in-range, fresh actuator commands; counts the rest by reason."""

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


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    plant = build_plant(prof)
    bus = ctx.bus
    actuators = bus.subscribe("fc/actuators", ActuatorMotors, maxsize=8)
    ctl = bus.subscribe("ctl", RunControl, maxsize=8)
    pub_state = bus.publisher("sim/state", SimState, control=True)
    pub_payload = bus.publisher("sim/payload", PayloadState)
    pub_clock = bus.publisher("sim/clock", SimClock)
    publish_every = round(prof.nodes.sim.physics_hz / prof.nodes.sim.publish_hz)
    clock_every = round(prof.nodes.sim.physics_hz / 10)
    n_steps = round(prof.duration_s * prof.nodes.sim.physics_hz)
    bus.announce()

    while not ctx.stopping:  # wait for the launcher's go
        msg = ctl.wait(timeout=0.2)
        ctx.beat()
        if msg is not None and msg.command == "start":
            break
    if ctx.stopping:
        return
    log(f"start: {n_steps} physics steps at {prof.nodes.sim.physics_hz:g} Hz")

    cmd = np.full(4, plant.hover_cmd)
    gate = ActuatorGate()
    reporter = BadInputReporter(ctx)
    ticker = Ticker(1.0 / prof.nodes.sim.physics_hz / prof.nodes.sim.time_scale, catch_up=True)
    wall0 = time.monotonic()
    state, payload = state_msgs(plant.state())
    pub_state.put(state)
    pub_payload.put(payload)
    for k in range(1, n_steps + 1):
        if ctx.stopping:
            break
        ticker.wait()
        for msg in actuators.drain():  # oldest first: the newest acceptable one wins
            if gate.check(msg, pub_state.seq - 1):
                cmd[:] = msg.control
        plant.step(cmd)
        if k % publish_every == 0:
            state, payload = state_msgs(plant.state())
            pub_state.put(state)
            pub_payload.put(payload)
        if k % clock_every == 0:
            rtf = plant.t_s / max(1e-9, time.monotonic() - wall0)
            pub_clock.put(SimClock(stamp_ns=plant.t_ns, realtime_factor=rtf, overruns=ticker.overruns))
            ctx.beat()
            ctl.drain()  # count (and drop) anything on ctl during the run
            reporter.maybe(lambda: bad_input_report(ctx.bus, {"fc/actuators": gate.rejected}), plant.t_ns)
    rtf = plant.t_s / max(1e-9, time.monotonic() - wall0)
    log(f"done at t={plant.t_s:.3f} s, real-time factor {rtf:.4f}, late ticks {ticker.overruns}")
    while not ctx.stopping:  # say we are done until the launcher stops us
        pub_clock.put(SimClock(stamp_ns=plant.t_ns, realtime_factor=rtf, overruns=ticker.overruns,
                               done=True))
        ctx.beat()
        actuators.drain()
        time.sleep(0.1)
    counts = bad_input_report(ctx.bus, {"fc/actuators": gate.rejected})
    reporter.maybe(lambda: counts, plant.t_ns, force=True)
    if counts:
        log(f"bad input dropped: {json.dumps(counts, sort_keys=True)}")


def main() -> None:
    run_node("sim", run)


if __name__ == "__main__":
    main()
