"""sim node: the sim core (rig/cores/sim.py) paced on the wall clock: physics at 1 kHz,
truth published at 250 Hz.

Subscribes `fc/actuators` (latest value wins) and `ctl` (start); publishes `sim/state`,
`sim/payload` and `sim/clock` (10 Hz, `done` at the end of `duration_s`). Physics starts on
the launcher's `start`, so sim time 0 is the same for every node. A MuJoCo warning or NaN
ends the run with a clear error (exit 3).

Actuator commands are checked by the core before they reach the plant (`ActuatorGate`;
malformed or non-finite ones are already dropped by the bus), and the rejections are
reported as a `sim/event` "bad_input".
"""

from __future__ import annotations

import json
import time

from rig.badinput import BadInputReporter, bad_input_report
from rig.clock import Ticker
from rig.cores.sim import SimCore
from rig.messages import ActuatorMotors, PayloadState, RunControl, SimClock, SimState
from rig.node import NodeContext, log, run_node


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    core = SimCore(prof)
    bus = ctx.bus
    actuators = bus.subscribe("fc/actuators", ActuatorMotors, maxsize=8)
    ctl = bus.subscribe("ctl", RunControl, maxsize=8)
    pub_state = bus.publisher("sim/state", SimState, control=True)
    pub_payload = bus.publisher("sim/payload", PayloadState, control=True)  # same path as the state
    pub_clock = bus.publisher("sim/clock", SimClock)
    bus.announce()

    while not ctx.stopping:  # wait for the launcher's go
        msg = ctl.wait(timeout=0.2)
        ctx.beat()
        if msg is not None and msg.command == "start":
            break
    if ctx.stopping:
        return
    log(f"start: {core.n_steps} physics steps at {prof.nodes.sim.physics_hz:g} Hz")

    reporter = BadInputReporter(ctx)
    rejects = {"fc/actuators": core.gate.rejected}
    ticker = Ticker(1.0 / prof.nodes.sim.physics_hz / prof.nodes.sim.time_scale, catch_up=True)
    wall0 = time.monotonic()
    out = core.start()
    while not ctx.stopping:
        if out.state is not None:  # the payload first: the state is what the fc steps on
            pub_payload.put(out.payload)  # type: ignore[arg-type]
            pub_state.put(out.state)
        if out.clock is not None:
            out.clock.realtime_factor = core.plant.t_s / max(1e-9, time.monotonic() - wall0)
            out.clock.overruns = ticker.overruns
            out.clock.done = False  # `done` is said below, once the last step is published
            pub_clock.put(out.clock)
            ctx.beat()
            ctl.drain()  # count (and drop) anything on ctl during the run
            reporter.maybe(lambda: bad_input_report(ctx.bus, rejects), core.t_ns)
        if out.done:
            break
        late_s = ticker.wait()
        out = core.step(actuators.drain(), late_s)
        for ev in out.events:  # the ESCs cut (or re-armed): rig/physics/esc.py
            ctx.publish_event(ev)
    rtf = core.plant.t_s / max(1e-9, time.monotonic() - wall0)
    log(f"done at t={core.plant.t_s:.3f} s, real-time factor {rtf:.4f}, late ticks {ticker.overruns}")
    while not ctx.stopping:  # say we are done until the launcher stops us
        pub_clock.put(SimClock(stamp_ns=core.t_ns, realtime_factor=rtf, overruns=ticker.overruns,
                               done=True))
        ctx.beat()
        actuators.drain()
        time.sleep(0.1)
    counts = bad_input_report(ctx.bus, rejects)
    reporter.maybe(lambda: counts, core.t_ns, force=True)
    if counts:
        log(f"bad input dropped: {json.dumps(counts, sort_keys=True)}")


def main() -> None:
    run_node("sim", run)


if __name__ == "__main__":
    main()
