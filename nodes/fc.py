"""fc node: the PX4-like flight controller (rig/control/px4.py) wired to the bus.

On every `sim/state` sample (250 Hz): the sensor model (seeded noise, rig/physics/sensors.py)
makes the estimate, `FlightController.update` runs attitude + rate + mixer (and the 50 Hz
velocity loop when due), and `fc/actuators` goes back to the sim at once. Offboard setpoints
arrive on `fc/setpoint`; `fc/odometry` (with the cable-angle sensor) goes to the companion,
`fc/acc_setpoint` carries the acceleration setpoint actually applied, `fc/status` the mode,
and `fc/event` failsafes and rejections.
"""

from __future__ import annotations

import math

import numpy as np

from rig.control.px4 import Estimate, FcParams, FlightController, Mode, Setpoint
from rig.messages import (AccSetpoint, ActuatorMotors, FcStatus, PayloadState, SimState,
                          TrajectorySetpoint, VehicleOdometry)
from rig.node import NodeContext, run_node
from rig.physics import VEHICLES, Payload, PlantState, SensorNoise, hover_thrust
from rig.profile import Profile

NAN = math.nan


def fc_params(p: Profile) -> FcParams:
    """PX4 defaults fitted to the profile's vehicle and payload (hover thrust, torque scale)."""
    v = VEHICLES[p.vehicle.name]
    pl = p.payload
    payload = Payload(pl.kind, pl.mass_kg, pl.length_m, pl.damping_nms, pl.mass2_kg, pl.length2_m)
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


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    bus = ctx.bus
    fc = FlightController(fc_params(prof), initial_pos_ned=(0.0, 0.0, -prof.scenario.hover_alt_m))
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
    bus.announce()
    while not ctx.stopping:
        ctx.beat()
        state = states.wait(timeout=0.2)
        if state is None:
            continue
        t_ns = state.stamp_ns
        payload = payloads.latest() or payload
        for sp in setpoints.drain():
            fc.submit_setpoint(t_ns, to_setpoint(sp))
        est = noise.apply(to_plant_state(state, payload))
        last_vel = fc._last_vel_ns
        motors = fc.update(t_ns, Estimate(est.pos_ned, est.vel_ned, est.quat, est.omega_frd))
        pub_act.put(ActuatorMotors(stamp_ns=t_ns, control=motors.tolist(), state_seq=state.seq))
        if k % odom_every == 0:
            pub_odom.put(VehicleOdometry(stamp_ns=t_ns, position=est.pos_ned.tolist(), q=est.quat.tolist(),
                                         velocity=est.vel_ned.tolist(),
                                         angular_velocity=est.omega_frd.tolist(),
                                         swing_n=est.swing_n, swing_e=est.swing_e))
        k += 1
        if fc._last_vel_ns != last_vel:  # the velocity loop ran on this sample
            st = fc.status()
            pub_acc.put(AccSetpoint(stamp_ns=t_ns, acceleration=st.acc_sp.tolist(),
                                    velocity_setpoint=np.nan_to_num(st.vel_sp).tolist(),
                                    thrust=st.thrust, source=st.mode.value))
        for ev in fc.pop_events():
            ctx.event(ev.kind, ev.detail, stamp_ns=ev.t_ns)
        if t_ns - last_status_ns >= status_every_ns:
            last_status_ns = t_ns
            st = fc.status()
            pub_status.put(FcStatus(stamp_ns=t_ns, nav_state=st.mode.value, armed=st.armed,
                                    failsafe=st.failsafe,
                                    offboard_active=st.mode in (Mode.OFFBOARD_VELOCITY, Mode.OFFBOARD_ACCEL),
                                    rejected_setpoints=sum(st.rejected.values()),
                                    bad_messages=sum(bus.bad_counts().values())))


def main() -> None:
    run_node("fc", run)


if __name__ == "__main__":
    main()
