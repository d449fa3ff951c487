"""The fc's whole tick as one core: setpoints and a truth sample in, every fc message out.

    core = FcCore(profile)
    out = core.step(FcInputs(state, payload, setpoints))   # one `sim/state` sample
    out.actuators, out.odometry, out.acc_setpoint, out.status, out.events

One tick: check that sim time moved forward (a replayed or forged state is counted in
`rejected` and goes no further), hand the offboard setpoints to the flight controller, make
the estimate with the sensor model (seeded noise), run the PX4-like cascade, and build the
messages that are due: actuators always, odometry every k-th sample, the applied
acceleration setpoint when the velocity loop ran, status at its rate, events as they happen.

The core has no bus, no clock and no process. `nodes/fc.py` drives it from `sim/state`
samples on the bus; `rig/lockstep.py` drives it in sim-time order. Both publish exactly what
`step` returns, so the two schedulers cannot drift apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from rig.control.px4 import FcEvent, FcParams, FlightController, Mode, Setpoint, kernels
from rig.control.px4.commander import COMMANDER_PARAMS, Commander
from rig.control.px4.params_file import ParamsFile, apply_params_file, read_params_file
from rig.cores.sim import start_pos_ned
from rig.errors import ProfileError
from rig.messages import (
    AccSetpoint,
    ActuatorMotors,
    Event,
    FcStatus,
    PayloadState,
    SimState,
    TrajectorySetpoint,
    VehicleOdometry,
)
from rig.physics import VEHICLES, Payload, PlantState, SensorNoise, hover_thrust
from rig.profile import Profile, to_dict

NAN = math.nan
MAX_STAMP_STEP_NS = 1_000_000_000
"""Sim time moves forward by less than this between two samples; more is forged or replayed."""


def fc_params(p: Profile) -> FcParams:
    """PX4 defaults fitted to the profile's vehicle and payload (hover thrust, torque scale)."""
    v = VEHICLES[p.vehicle.name]
    payload = Payload(**to_dict(p.payload))  # PayloadCfg's fields are Payload's
    hover = hover_thrust(v, payload)
    if not 0.0 < hover < 1.0:  # bad input, refused before anything starts (rig/fly.py)
        raise ProfileError(f"payload.mass_kg: the {p.vehicle.name} cannot hover with a "
                           f"{payload.total_mass_kg:g} kg payload (it needs {hover * 100:.0f} % of "
                           "its full thrust)")
    params = FcParams.for_vehicle(hover, v.inertia_kgm2, v.arm_length_m,
                                  v.thrust_max_n, v.k_yaw_m, velocity_dt_s=1.0 / p.nodes.fc.velocity_hz,
                                  of_loss_t_s=p.nodes.fc.offboard_timeout_s,
                                  rate_loop_hz=p.nodes.sim.publish_hz)
    pf = params_file(p)
    if pf is not None:
        apply_params_file(params, pf)
    return params


def params_file(p: Profile) -> ParamsFile | None:
    """The profile's PX4 parameter file, read and range-checked (ParamsFileError: bad input)."""
    if not p.nodes.fc.params_file:
        return None
    extra = {n: (lo, hi) for n, (_, lo, hi) in COMMANDER_PARAMS.items()}
    return read_params_file(p.nodes.fc.params_file, extra_names=extra)


def to_setpoint(msg: TrajectorySetpoint) -> Setpoint:
    """Wire setpoint (null = unused) to the fc core's (NaN = unused)."""
    def vec(v: list[float | None]) -> tuple[float, float, float]:
        return tuple(NAN if x is None else float(x) for x in v)  # type: ignore[return-value]  # a 3-vector in, a 3-tuple out
    return Setpoint(velocity=vec(msg.velocity), acceleration=vec(msg.acceleration),
                    yaw=NAN if msg.yaw is None else float(msg.yaw), position=vec(msg.position))


def flat_state(s: SimState, pl: PayloadState | None) -> np.ndarray:
    """A truth sample as the sensor model's flat vector (rig/physics/kernels.py's layout)."""
    if pl is None:
        return np.array(s.position + s.velocity + s.q + s.angular_velocity + s.acceleration
                        + [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] + s.motor_thrust)
    return np.array(s.position + s.velocity + s.q + s.angular_velocity + s.acceleration
                    + [pl.swing_n, pl.swing_e, pl.swing_rate_n, pl.swing_rate_e] + pl.position + s.motor_thrust)


def odometry_msg(t_ns: int, est: PlantState) -> VehicleOdometry:
    """What the fc sends the companion: its estimate and the cable-angle sensor."""
    return VehicleOdometry(stamp_ns=t_ns, position=est.pos_ned.tolist(), q=est.quat.tolist(),
                           velocity=est.vel_ned.tolist(), angular_velocity=est.omega_frd.tolist(),
                           swing_n=est.swing_n, swing_e=est.swing_e)


def acc_setpoint_msg(t_ns: int, fc: FlightController) -> AccSetpoint:
    """The acceleration setpoint the velocity loop applied (the identification input), read
    from the position controller (the fields `fc.status()` would copy into a snapshot)."""
    pc = fc.pos_ctl
    vel_sp = [v if v == v else 0.0 for v in pc.vel_sp]  # NaN-free, as nan_to_num
    return AccSetpoint(stamp_ns=t_ns, acceleration=list(pc.acc_sp), velocity_setpoint=vel_sp,
                       thrust=pc.thrust, source=fc.offboard.mode.value)


def status_msg(t_ns: int, fc: FlightController, bad_messages: int) -> FcStatus:
    ob = fc.offboard
    return FcStatus(stamp_ns=t_ns, nav_state=ob.mode.value, armed=fc.armed, failsafe=ob.failsafe,
                    offboard_active=ob.mode in (Mode.OFFBOARD_VELOCITY, Mode.OFFBOARD_ACCEL),
                    rejected_setpoints=sum(ob.rejected.values()), bad_messages=bad_messages)


def event_msg(ev: FcEvent) -> Event:
    return Event(stamp_ns=ev.t_ns, node="fc", kind=ev.kind, detail=ev.detail)


@dataclass
class FcInputs:
    """What one fc tick consumes: a truth sample and the setpoints that arrived since the last."""

    state: SimState
    payload: PayloadState | None = None
    setpoints: Sequence[TrajectorySetpoint] = ()


@dataclass
class FcOutputs:
    """Every message one fc tick publishes (None: not due on this tick)."""

    actuators: ActuatorMotors
    odometry: VehicleOdometry | None
    acc_setpoint: AccSetpoint | None
    status: FcStatus | None
    events: list[FcEvent]  # the controller's own events; `event_msg` makes them `fc/event`
    estimate: PlantState  # the sensor model's output (the MAVLink side streams it)
    velocity_ran: bool  # the 50 Hz velocity loop ran on this sample


@dataclass
class FcCore:
    """The fc node's tick; see the module docstring."""

    profile: Profile
    auto_offboard: bool = True  # over MAVLink, offboard is requested explicitly (DO_SET_MODE)
    bad_messages: Callable[[], int] = lambda: 0  # dropped by the transport (in fc/status)
    fc: FlightController = field(init=False)
    commander: Commander = field(init=False)  # arming, takeoff, land, the land detector
    rejected: dict[str, int] = field(init=False, default_factory=dict)  # sim/state, by reason
    _noise: SensorNoise = field(init=False)
    _k: int = field(init=False, default=0)
    _last_stamp: int | None = field(init=False, default=None)
    _last_status_ns: int = field(init=False)

    def __post_init__(self) -> None:
        p = self.profile
        self.fc = FlightController(fc_params(p), initial_pos_ned=start_pos_ned(p),
                                   auto_offboard=self.auto_offboard)
        self.commander = Commander(self.fc, on_ground=p.scenario.start == "ground",
                                   takeoff_alt_m=p.scenario.hover_alt_m)
        pf = params_file(p)
        for name, value in (pf.extra.items() if pf is not None else ()):
            self.commander.set_param(name, value)
        n = p.noise
        self._noise = SensorNoise(pos_m=n.pos_m, vel_mps=n.vel_mps, att_rad=n.att_rad,
                                  rate_radps=n.rate_radps, swing_rad=n.swing_rad, seed=p.seed + 1)
        self._odom_every = round(p.nodes.sim.publish_hz / p.nodes.fc.odometry_hz)
        self._status_every_ns = round(1e9 / p.nodes.fc.status_hz)
        self._last_status_ns = -self._status_every_ns
        kernels.load()  # numba's first call here, before the node announces itself

    def step(self, inputs: FcInputs) -> FcOutputs | None:
        """One `sim/state` sample; None if the sample is rejected (sim time not moving forward)."""
        state = inputs.state
        t_ns = state.stamp_ns
        last = self._last_stamp
        if last is not None and not (last < t_ns <= last + MAX_STAMP_STEP_NS):
            self.rejected["stamp_out_of_order"] = self.rejected.get("stamp_out_of_order", 0) + 1
            return None
        self._last_stamp = t_ns
        fc = self.fc
        for sp in inputs.setpoints:
            fc.submit_setpoint(t_ns, to_setpoint(sp))
        est = self._noise.apply_flat(t_ns, flat_state(state, inputs.payload))
        pos, vel = est.pos_ned.tolist(), est.vel_ned.tolist()
        if self.commander.before_update(t_ns, pos, vel):
            E = fc.E  # the fc kernel's estimate, filled in place
            E[0:3] = est.pos_ned
            E[3:6] = est.vel_ned
            E[6:10] = est.quat
            E[10:13] = est.omega_frd
            motors = fc.update_e(t_ns)
            velocity_ran = fc.velocity_loop_ran
        else:  # disarmed, or armed and idle on the ground: motors off, loops at rest
            motors, velocity_ran = (0.0, 0.0, 0.0, 0.0), False
        odom = odometry_msg(t_ns, est) if self._k % self._odom_every == 0 else None
        self._k += 1
        status = None
        if t_ns - self._last_status_ns >= self._status_every_ns:
            self._last_status_ns = t_ns
            status = status_msg(t_ns, fc, self.bad_messages())
        return FcOutputs(
            actuators=ActuatorMotors(stamp_ns=t_ns, control=list(motors), state_seq=state.seq),
            odometry=odom, acc_setpoint=acc_setpoint_msg(t_ns, fc) if velocity_ran else None,
            status=status,
            events=fc.pop_events() + self.commander.pop_events(),
            estimate=est, velocity_ran=velocity_ran)
