"""fc node: the PX4-like flight controller (rig/control/px4.py) wired to the bus.

On every `sim/state` sample (250 Hz): the sensor model (seeded noise, rig/physics/sensors.py)
makes the estimate, `FlightController.update` runs attitude + rate + mixer (and the 50 Hz
velocity loop when due), and `fc/actuators` goes back to the sim at once. Offboard setpoints
arrive on `fc/setpoint`; `fc/odometry` (with the cable-angle sensor) goes to the companion,
`fc/acc_setpoint` carries the acceleration setpoint actually applied, `fc/status` the mode,
and `fc/event` failsafes and rejections.

With `link.mode: mavlink` (issue 6) the fc also speaks PX4's MAVLink on `link` endpoints
(rig/mavlink/fc_endpoint.py): the companion's endpoint and, if `link.gcs_url` is set, a
ground station's. Each state sample: non-blocking receive -> setpoints / modes / commands,
then the streams that are due. Offboard must then be requested (DO_SET_MODE), as on PX4.
Recorded on Zenoh: every received setpoint on `mavlink/setpoint`, link statistics once a
second on `mavlink/fc` and `mavlink/gcs`.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from rig.control.px4 import Estimate, FcParams, FlightController, Mode, Setpoint
from rig.messages import (AccSetpoint, ActuatorMotors, FcStatus, PayloadState, SimState,
                          TrajectorySetpoint, VehicleOdometry)
from rig.badinput import BadInputReporter, bad_input_report
from rig.node import NodeContext, log, run_node
from rig.physics import VEHICLES, Payload, PlantState, SensorNoise, hover_thrust
from rig.profile import Profile

NAN = math.nan


def fc_params(p: Profile) -> FcParams:
    """PX4 defaults fitted to the profile's vehicle and payload (hover thrust, torque scale)."""
    v = VEHICLES[p.vehicle.name]
    payload = Payload(**dataclasses.asdict(p.payload))  # PayloadCfg's fields are Payload's
    return FcParams.for_vehicle(hover_thrust(v, payload), v.inertia_kgm2, v.arm_length_m,
                                v.thrust_max_n, v.k_yaw_m, velocity_dt_s=1.0 / p.nodes.fc.velocity_hz,
                                of_loss_t_s=p.nodes.fc.offboard_timeout_s)


def to_setpoint(msg: TrajectorySetpoint) -> Setpoint:
    """Wire setpoint (null = unused) to the fc core's (NaN = unused)."""
    def vec(v: list[float | None]) -> tuple[float, float, float]:
        return tuple(NAN if x is None else float(x) for x in v)  # type: ignore[return-value]
    return Setpoint(velocity=vec(msg.velocity), acceleration=vec(msg.acceleration),
                    yaw=NAN if msg.yaw is None else float(msg.yaw))


def to_plant_state(s: SimState, pl: PayloadState | None) -> PlantState:
    z = np.zeros(3)
    return PlantState(t_ns=s.stamp_ns, pos_ned=np.array(s.position), vel_ned=np.array(s.velocity),
                      quat=np.array(s.q), omega_frd=np.array(s.angular_velocity),
                      acc_ned=np.array(s.acceleration),
                      swing_n=pl.swing_n if pl else 0.0, swing_e=pl.swing_e if pl else 0.0,
                      swing_rate_n=pl.swing_rate_n if pl else 0.0,
                      swing_rate_e=pl.swing_rate_e if pl else 0.0,
                      payload_pos_ned=np.array(pl.position) if pl else z,
                      motor_thrust_n=np.array(s.motor_thrust))


class _MavlinkSide:
    """The fc's MAVLink endpoints wired to pymavlink connections (link.mode mavlink)."""

    def __init__(self, ctx: NodeContext, fc: FlightController) -> None:
        from rig.mavlink import px4  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.fc_endpoint import FcEndpoint, VehicleSample  # noqa: PLC0415
        from rig.mavlink.io import MavIO  # noqa: PLC0415
        from rig.mavlink.link import resolve  # noqa: PLC0415
        from rig.messages import LinkStats, MavlinkSetpoint  # noqa: PLC0415

        urls = resolve(ctx.profile, ctx.run_dir)
        self.ends = []
        cap = urls.capacity_bytes_per_s
        io = MavIO.open(urls.fc, source_system=px4.SYSID, source_component=px4.COMPID, side="fc",
                        baud=urls.baud, capacity_bytes_per_s=cap)
        self.ends.append((FcEndpoint(fc, name="companion"), io))
        if urls.gcs:
            gio = MavIO.open(urls.gcs, source_system=px4.SYSID, source_component=px4.COMPID, side="gcs")
            self.ends.append((FcEndpoint(fc, name="gcs", rates_hz=dict(px4.GCS_RATES_HZ)), gio))
        log(f"mavlink: fc on {urls.fc}" + (f", ground station on {urls.gcs}" if urls.gcs else ""))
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

    def send(self, t_ns: int, est: PlantState, events: list) -> None:  # type: ignore[type-arg]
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
                st = io.stats(detail=(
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

    def close(self) -> None:
        for _, io in self.ends:
            io.close()


def odometry_msg(t_ns: int, est: PlantState) -> VehicleOdometry:
    """What the fc sends the companion: its estimate and the cable-angle sensor."""
    return VehicleOdometry(stamp_ns=t_ns, position=est.pos_ned.tolist(), q=est.quat.tolist(),
                           velocity=est.vel_ned.tolist(), angular_velocity=est.omega_frd.tolist(),
                           swing_n=est.swing_n, swing_e=est.swing_e)


def acc_setpoint_msg(t_ns: int, fc: FlightController) -> AccSetpoint:
    """The acceleration setpoint the velocity loop applied (the identification input)."""
    st = fc.status()
    return AccSetpoint(stamp_ns=t_ns, acceleration=st.acc_sp.tolist(),
                       velocity_setpoint=np.nan_to_num(st.vel_sp).tolist(), thrust=st.thrust,
                       source=st.mode.value)


def status_msg(t_ns: int, fc: FlightController, bad_messages: int) -> FcStatus:
    st = fc.status()
    return FcStatus(stamp_ns=t_ns, nav_state=st.mode.value, armed=st.armed, failsafe=st.failsafe,
                    offboard_active=st.mode in (Mode.OFFBOARD_VELOCITY, Mode.OFFBOARD_ACCEL),
                    rejected_setpoints=sum(st.rejected.values()), bad_messages=bad_messages)


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    bus = ctx.bus
    mavlink_mode = prof.link.mode == "mavlink"
    # Over MAVLink offboard is requested explicitly (DO_SET_MODE), as on PX4.
    fc = FlightController(fc_params(prof), initial_pos_ned=(0.0, 0.0, -prof.scenario.hover_alt_m),
                          auto_offboard=not mavlink_mode)
    mav = _MavlinkSide(ctx, fc) if mavlink_mode else None
    n = prof.noise
    noise = SensorNoise(pos_m=n.pos_m, vel_mps=n.vel_mps, att_rad=n.att_rad, rate_radps=n.rate_radps,
                        swing_rad=n.swing_rad, seed=prof.seed + 1)
    states = bus.subscribe("sim/state", SimState, maxsize=4)
    payloads = bus.subscribe("sim/payload", PayloadState, maxsize=4)
    setpoints = bus.subscribe("fc/setpoint", TrajectorySetpoint, maxsize=32)
    pub_act = bus.publisher("fc/actuators", ActuatorMotors, control=True)
    pub_odom = bus.publisher("fc/odometry", VehicleOdometry, control=True)
    pub_acc = bus.publisher("fc/acc_setpoint", AccSetpoint)
    pub_status = bus.publisher("fc/status", FcStatus)
    odom_every = round(prof.nodes.sim.publish_hz / prof.nodes.fc.odometry_hz)
    status_every_ns = round(1e9 / prof.nodes.fc.status_hz)
    last_status_ns = -status_every_ns
    payload: PayloadState | None = None
    k = 0
    reporter = BadInputReporter(ctx)
    own_rejects: dict[str, dict[str, int]] = {"sim/state": {}}
    last_stamp: int | None = None
    bus.announce()
    while not ctx.stopping:
        ctx.beat()
        reporter.maybe(lambda: bad_input_report(bus, own_rejects), last_stamp or 0)
        state = states.wait(timeout=0.2)
        if state is None:
            continue
        # Sim time only moves forward, and by less than a second between samples: anything
        # else is a forged or replayed state and must not reach the cascade.
        if last_stamp is not None and not (last_stamp < state.stamp_ns <= last_stamp + 1_000_000_000):
            r = own_rejects["sim/state"]
            r["stamp_out_of_order"] = r.get("stamp_out_of_order", 0) + 1
            continue
        last_stamp = state.stamp_ns
        t_ns = state.stamp_ns
        payload = payloads.latest() or payload
        for sp in setpoints.drain():
            fc.submit_setpoint(t_ns, to_setpoint(sp))
        if mav is not None:
            mav.receive(t_ns)
        est = noise.apply(to_plant_state(state, payload))
        last_vel = fc._last_vel_ns
        motors = fc.update(t_ns, Estimate(est.pos_ned, est.vel_ned, est.quat, est.omega_frd))
        pub_act.put(ActuatorMotors(stamp_ns=t_ns, control=motors.tolist(), state_seq=state.seq))
        if k % odom_every == 0:
            pub_odom.put(odometry_msg(t_ns, est))
        k += 1
        if fc._last_vel_ns != last_vel:  # the velocity loop ran on this sample
            pub_acc.put(acc_setpoint_msg(t_ns, fc))
        events = fc.pop_events()
        for ev in events:
            ctx.event(ev.kind, ev.detail, stamp_ns=ev.t_ns)
        if mav is not None:
            mav.send(t_ns, est, events)
        if t_ns - last_status_ns >= status_every_ns:
            last_status_ns = t_ns
            pub_status.put(status_msg(t_ns, fc, sum(bus.bad_counts().values())))
    reporter.maybe(lambda: bad_input_report(bus, own_rejects), last_stamp or 0, force=True)
    if mav is not None:
        mav.close()


def main() -> None:
    run_node("fc", run)


if __name__ == "__main__":
    main()
