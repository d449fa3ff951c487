"""fc node: the fc core (rig/cores/fc.py) driven by the bus.

On every `sim/state` sample (250 Hz) the core's `step` runs the whole tick (sensor model,
PX4-like cascade) and this driver publishes what it returns: `fc/actuators` back to the sim
at once. Offboard setpoints
arrive on `fc/setpoint`; `fc/odometry` (with the cable-angle sensor) goes to the companion,
`fc/acc_setpoint` carries the acceleration setpoint actually applied, `fc/status` the mode,
and `fc/event` failsafes and rejections.

With `link.mode: mavlink` the fc also speaks PX4's MAVLink on `link` endpoints
(rig/mavlink/fc_endpoint.py): the companion's endpoint and, if `link.gcs_url` is set, a
ground station's. Each state sample: non-blocking receive -> setpoints / modes / commands,
then the streams that are due. Offboard must then be requested (DO_SET_MODE), as on PX4.
Recorded on Zenoh: every received setpoint on `mavlink/setpoint`, link statistics once a
second on `mavlink/fc` and `mavlink/gcs`.
"""

from __future__ import annotations

import time
from collections import deque

from rig.badinput import BadInputReporter, bad_input_report
from rig.bus import Subscription
from rig.cores.fc import FcCore, FcInputs, event_msg
from rig.messages import (
    AccSetpoint,
    ActuatorMotors,
    FcStatus,
    LinkStats,
    MavlinkSetpoint,
    PayloadState,
    SimState,
    TrajectorySetpoint,
    VehicleOdometry,
)
from rig.node import NodeContext, log, run_node
from rig.physics import PlantState


class _MavlinkSide:
    """The fc's MAVLink endpoints wired to pymavlink connections (link.mode mavlink)."""

    def __init__(self, ctx: NodeContext, core: FcCore) -> None:
        from rig.mavlink import px4  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.fc_endpoint import FcEndpoint, VehicleSample  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.io import MavIO  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.link import resolve  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.telemetry import Home  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.trust import fc_gates  # noqa: PLC0415 - pymavlink only when asked

        fc, fcfg = core.fc, ctx.profile.nodes.fc
        ends = {"commander": core.commander, "home": Home(fcfg.home_lat_deg, fcfg.home_lon_deg, fcfg.home_alt_m)}

        urls = resolve(ctx.profile, ctx.run_dir)
        ln = ctx.profile.link
        self.ends = []
        cap = urls.capacity_bytes_per_s
        gate, ggate = fc_gates(ln)
        io = MavIO.open(urls.fc, source_system=px4.SYSID, source_component=px4.COMPID, side="fc",
                        baud=urls.baud, capacity_bytes_per_s=cap, gate=gate, bind=urls.bind,
                        allow_remote=urls.remote)
        self.ends.append((FcEndpoint(fc, name="companion", odometry_stale_ns=int(ln.odometry_stale_s * 1e9),
                                     stamped_setpoints=ln.signing, **ends), io))
        if urls.gcs:
            gio = MavIO.open(urls.gcs, source_system=px4.SYSID, source_component=px4.COMPID, side="gcs",
                             gate=ggate, bind=urls.bind, allow_remote=urls.remote)
            self.ends.append((FcEndpoint(fc, name="gcs", rates_hz=dict(px4.GCS_RATES_HZ), **ends), gio))
        log(f"mavlink: fc on {urls.fc} (bound {io.conn.local() if hasattr(io.conn, 'local') else urls.fc}, "
            f"signing {'on' if gate.key else 'off'})"
            + (f", ground station on {urls.gcs}" if urls.gcs else ""))
        self.pub_sp = ctx.bus.publisher("mavlink/setpoint", MavlinkSetpoint)
        self.pub_stats = {io.side: ctx.bus.publisher(f"mavlink/{io.side}", LinkStats) for _, io in self.ends}
        self._sp_type = MavlinkSetpoint
        self._sample_type = VehicleSample
        self._last_stats = time.monotonic()
        self._gaps0 = {io.side: (0, 0) for _, io in self.ends}

    def receive(self, t_ns: int) -> None:
        for ep, io in self.ends:
            for msg in io.poll():
                ep.handle(t_ns, msg)

    def send(self, t_ns: int, est: PlantState, events: list) -> None:  # type: ignore[type-arg]  # events of any kind, forwarded as they are
        sample = self._sample_type(t_ns, est.pos_ned, est.vel_ned, est.quat, est.omega_frd,
                                   est.swing_n, est.swing_e)
        for ep, io in self.ends:
            ep.on_events(events)
            io.send_all(ep.tick(t_ns, sample))
            for rec in ep.setpoint_log:
                sp = rec.decoded.setpoint
                vel = acc = [None, None, None]
                yaw = None
                if sp is not None:
                    vel = [None if v != v else float(v) for v in sp.velocity]
                    acc = [None if a != a else float(a) for a in sp.acceleration]
                    yaw = None if sp.yaw != sp.yaw else float(sp.yaw)
                self.pub_sp.put(self._sp_type(stamp_ns=rec.t_ns, type_mask=rec.decoded.type_mask,
                                              coordinate_frame=rec.decoded.frame, velocity=vel,
                                              acceleration=acc, yaw=yaw, accepted=rec.accepted,
                                              reason=rec.reason, sender=ep.name))
            ep.setpoint_log.clear()
        now = time.monotonic()
        if now - self._last_stats >= 1.0:
            self._last_stats = now
            for ep, io in self.ends:
                io.ignored_msgs = sum(ep.ignored.values())
                refused = sum(ep.setpoints_refused.values())
                st = io.stats(refused=io.refused, detail=(
                    f"setpoints accepted {ep.setpoints_accepted} refused {refused}; "
                    f"peer {'seen' if ep.peer_seen else 'not seen'}"))
                st.stamp_ns = t_ns
                g0, r0 = self._gaps0[io.side]
                got = io.rx_msgs - r0
                lost = io.seq_gaps - g0
                ep.drop_rate_permille = round(1000 * lost / max(1, got + lost))
                ep.errors_comm = io.bad_frames + io.unknown_msgs
                self._gaps0[io.side] = (io.seq_gaps, io.rx_msgs)
                self.pub_stats[io.side].put(st)

    def refused(self) -> dict[str, int]:
        """Every frame the trust gates refused: "<endpoint>/<reason>:<sysid>" -> frames."""
        return {f"{ep.name}/{k}": v for ep, io in self.ends for k, v in io.refused.items()}

    def close(self) -> None:
        for _, io in self.ends:
            io.close()


def _paired_payload(payloads: Subscription[PayloadState], stamp_ns: int,
                    last: PayloadState | None, wait_s: float) -> PayloadState | None:
    """The payload sample of this state (as lockstep pairs them). The sim sends it just
    before the state, so it is normally here already; if not, wait for it at most `wait_s`
    (one state period: by then the next state is due), else use the newest one."""
    got = payloads.latest() or last
    if got is None or got.stamp_ns < stamp_ns:
        got = payloads.wait(timeout=wait_s) or got
    return got


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    bus = ctx.bus
    # Over MAVLink offboard is requested explicitly (DO_SET_MODE), as on PX4.
    core = FcCore(prof, auto_offboard=prof.link.mode != "mavlink",
                  bad_messages=lambda: sum(bus.bad_counts().values()))
    mav = _MavlinkSide(ctx, core) if prof.link.mode == "mavlink" else None
    states = bus.subscribe("sim/state", SimState, maxsize=4)
    payloads = bus.subscribe("sim/payload", PayloadState, maxsize=4)
    setpoints = bus.subscribe("fc/setpoint", TrajectorySetpoint, maxsize=32)
    pub_act = bus.publisher("fc/actuators", ActuatorMotors, control=True)
    pub_odom = bus.publisher("fc/odometry", VehicleOdometry, control=True)
    pub_acc = bus.publisher("fc/acc_setpoint", AccSetpoint)
    pub_status = bus.publisher("fc/status", FcStatus)
    payload: PayloadState | None = None
    payload_wait_s = 1.0 / prof.nodes.sim.publish_hz
    reporter = BadInputReporter(ctx)
    own_rejects = {"sim/state": core.rejected}
    last_stamp = 0
    step_us: deque[float] = deque(maxlen=STEP_WINDOW)  # the core's own time per state, in this process
    bus.announce()
    while not ctx.stopping:
        ctx.beat()
        reporter.maybe(lambda: bad_input_report(bus, own_rejects), last_stamp)
        state = states.wait(timeout=0.2)
        if state is None:
            continue
        payload = _paired_payload(payloads, state.stamp_ns, payload, payload_wait_s)
        inputs = FcInputs(state, payload, setpoints.drain())
        t0 = time.perf_counter_ns()
        out = core.step(inputs)
        step_us.append((time.perf_counter_ns() - t0) / 1e3)
        if out is None:  # a forged or replayed state: counted in core.rejected
            continue
        last_stamp = state.stamp_ns
        pub_act.put(out.actuators)
        if out.odometry is not None:
            pub_odom.put(out.odometry)
        if out.acc_setpoint is not None:
            pub_acc.put(out.acc_setpoint)
        for ev in out.events:
            ctx.publish_event(event_msg(ev))
        if mav is not None:
            mav.send(state.stamp_ns, out.estimate, out.events)
            # after this state's outputs, within a bounded budget (rig/mavlink/io.py): a flood
            # delays no actuator output; what arrives applies from the next state on
            mav.receive(state.stamp_ns)
        if out.status is not None:
            if mav is not None:
                out.status.mavlink_refused = mav.refused()
            pub_status.put(out.status)
    reporter.maybe(lambda: bad_input_report(bus, own_rejects), last_stamp, force=True)
    if mav is not None:
        mav.close()
    if step_us:
        log(step_time_line(step_us))


STEP_WINDOW = 15_000
"""The core step times kept for the log's percentiles: the last minute at 250 Hz."""


def step_time_line(step_us: deque[float]) -> str:
    """The log line `rig bench rig` reads: the core's step time in this process, which runs
    cold (after ~4 ms asleep) where a benchmark's loop runs hot."""
    v = sorted(step_us)
    return (f"core step: p50 {v[len(v) // 2]:.1f} us, p99 {v[min(len(v) - 1, len(v) * 99 // 100)]:.1f} us "
            f"over the last {len(v)} states")


def main() -> None:
    run_node("fc", run)


if __name__ == "__main__":
    main()
