"""sim node: the sim core (rig/cores/sim.py) paced on the wall clock: physics at 1 kHz,
truth published at 250 Hz.

The node wakes once per state period, not once per physics step: at the deadline of the
step whose state goes out it runs the steps due since the last state, each with the newest
command that had arrived by that step's own deadline (the bus stamps every `fc/actuators`
sample with its arrival time), and publishes; steps that no new command reaches go in one
call (`SimCore.step(n=...)`, one `mj_step`). Between two states nothing of the plant is
observable, so this is the 1 kHz loop's physics exactly (without its wake-up jitter), at a
quarter of the wake-ups, each of which costs tens of microseconds of CPU on a VM.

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
from rig.bus import Publisher
from rig.clock import Ticker
from rig.cores.sim import SimCore, SimOutputs
from rig.messages import ActuatorMotors, PayloadState, RunControl, SimClock, SimState
from rig.node import NodeContext, log, run_node


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    core = SimCore(prof)
    bus = ctx.bus
    actuators = bus.subscribe("fc/actuators", ActuatorMotors, maxsize=8, stamped=True)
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
    sim = prof.nodes.sim
    step_ns = round(1e9 / sim.physics_hz / sim.time_scale)  # wall time of one physics step
    per_state = round(sim.physics_hz / sim.publish_hz)
    t0 = time.monotonic_ns()
    # the ticker's k-th deadline is that of the step whose state is the k-th to go out
    ticker = Ticker(per_state * step_ns / 1e9, catch_up=True, t0_ns=t0 + (per_state - 1) * step_ns)
    wall0 = time.monotonic()
    pending: list[tuple[int, ActuatorMotors]] = []  # arrived, for steps not yet run
    out = core.start()
    while not ctx.stopping:
        if _publish(ctx, out, pub_state, pub_payload, pub_clock, ticker, wall0):
            ctl.drain()  # count (and drop) anything on ctl during the run
            reporter.maybe(lambda: bad_input_report(ctx.bus, rejects), core.t_ns)
        if out.done:
            break
        late_s = ticker.wait()
        pending += actuators.drain_stamped()
        while True:  # the steps due by now: step k + 1 is due at t0 + k * step_ns
            due_ns = t0 + core.k * step_ns
            n = 0
            while n < len(pending) and pending[n][0] <= due_ns:
                n += 1
            cmds, pending = [m for _, m in pending[:n]], pending[n:]
            steps = core.steps_to_output()  # and the steps after it that no new command reaches
            if pending:
                steps = min(steps, -(-(pending[0][0] - due_ns) // step_ns))
            out = core.step(cmds, late_s, n=steps)
            for ev in out.events:  # the ESCs cut (or re-armed): rig/physics/esc.py
                ctx.publish_event(ev)
            if out.state is not None or out.done:
                break
            _publish(ctx, out, pub_state, pub_payload, pub_clock, ticker, wall0)  # a clock between states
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


def _publish(ctx: NodeContext, out: SimOutputs, pub_state: Publisher[SimState],
             pub_payload: Publisher[PayloadState], pub_clock: Publisher[SimClock], ticker: Ticker,
             wall0: float) -> bool:
    """Publish what a step produced; True if it was a clock tick (the node's 10 Hz chores)."""
    if out.state is not None:  # the payload first: the state is what the fc steps on
        pub_payload.put(out.payload)  # type: ignore[arg-type]  # the sim core makes a payload sample with every state
        pub_state.put(out.state)
    if out.clock is None:
        return False
    out.clock.realtime_factor = out.clock.stamp_ns / 1e9 / max(1e-9, time.monotonic() - wall0)
    out.clock.overruns = ticker.overruns
    out.clock.done = False  # `done` is said below, once the last step is published
    pub_clock.put(out.clock)
    ctx.beat()
    return True


def main() -> None:
    run_node("sim", run)


if __name__ == "__main__":
    main()
