"""The fc core: offboard -> position control -> attitude control -> rate control -> mixer.

    fc = FlightController(params, initial_pos_ned=(0, 0, -2))
    fc.submit_setpoint(t_ns, Setpoint.accel(1.0, 0.0, z=-2.0))   # North acc, East 0, altitude
    motors = fc.update(t_ns, Estimate(pos, vel, quat, omega))   # at every state sample
    fc.velocity_loop_ran                                          # True if this update ran it
    motors = fc.update_f(t_ns, pos, vel, quat, omega)   # the same on floats (the fc core's tick)

A composer only: each stage is its own module, as PX4's are (params, offboard,
position_control, attitude_control, rate_control, mixer).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rig.control.px4.attitude_control import AttitudeP
from rig.control.px4.mixer import mix_quad_x_f
from rig.control.px4.offboard import _OFFBOARD, FcEvent, Mode, Offboard, Setpoint, _vec3
from rig.control.px4.params import NAN, FcParams
from rig.control.px4.position_control import PositionControl
from rig.control.px4.rate_control import RatePid
from rig.geometry import yaw_from_quat


@dataclass
class Estimate:
    """The fc's state estimate: position and velocity NED, attitude quat (w-first,
    body->world), body rates FRD (rad/s)."""

    pos_ned: Sequence[float] | np.ndarray
    vel_ned: Sequence[float] | np.ndarray
    quat: Sequence[float] | np.ndarray
    omega_frd: Sequence[float] | np.ndarray


@dataclass
class FcSnapshot:
    """The fc core's state for telemetry and records (the node makes rig.messages.FcStatus,
    the wire message, of it)."""

    mode: Mode
    armed: bool
    failsafe: bool
    failsafe_reason: str
    rejected: dict[str, int]
    acc_sp: np.ndarray  # (3,) NED m/s^2 applied (horizontal after limiting)
    thrust: float  # collective, normalized
    tilt_rad: float
    vel_sp: np.ndarray  # (3,) NED m/s; NaN on axes flown on acceleration
    yaw_sp: float
    q_sp: np.ndarray  # (4,)
    rate_sp: np.ndarray  # (3,) FRD rad/s
    torque: np.ndarray  # (3,) normalized, PX4 units (before torque_scale)
    motors: np.ndarray  # (4,)
    offboard_stream_ok: bool
    setpoint_invalid: bool = False  # offboard, flying PX4's failsafe setpoint (stop in place)


class FlightController:
    """The whole fc core: modes, offboard rules, failsafe, cascade, mixer.

    * Starts armed, in HOLD at ``initial_pos_ned`` (yaw held at the first estimate's yaw).
    * ``submit_setpoint`` / ``request_mode``: offboard.py's rules (``Offboard``): PX4's
      setpoint validity, an invalid setpoint flown as PX4's failsafe setpoint (stop).
    * ``update``: attitude, rate and mixer on every call; position/velocity loop when
      ``velocity_dt_s`` has elapsed since its last run (the attitude setpoint is held between);
      ``velocity_loop_ran`` says whether it ran in the last call.
    """

    def __init__(self, params: FcParams | None = None,
                 initial_pos_ned: Sequence[float] = (0.0, 0.0, -2.0),
                 auto_offboard: bool = True) -> None:
        self.params = params if params is not None else FcParams()
        p = self.params
        self.armed = True
        self.offboard = Offboard(p, auto_offboard=auto_offboard)
        self.pos_ctl = PositionControl(p, _vec3(initial_pos_ned))
        self.att_p = AttitudeP(p)
        self.rate_pid = RatePid(p)
        self.velocity_loop_ran = False
        self._vel_dt_ns = int(round(p.velocity_dt_s * 1e9))
        self._last_vel_ns: int | None = None
        self._last_fast_ns: int | None = None
        self._rate_sp = (0.0, 0.0, 0.0)
        self._torque = (0.0, 0.0, 0.0)
        self._motors = (p.hover_thrust,) * 4
        self._ts = tuple(float(s) for s in p.torque_scale)
        self._yaw_w = min(max(p.yaw_weight, 0.0), 1.0)

    # ---------------------------------------------------------------- modes (offboard.py)

    @property
    def mode(self) -> Mode:
        return self.offboard.mode

    @property
    def failsafe(self) -> bool:
        return self.offboard.failsafe

    @property
    def failsafe_reason(self) -> str:
        return self.offboard.failsafe_reason

    @property
    def rejected(self) -> dict[str, int]:
        """Rejected setpoints by reason."""
        return self.offboard.rejected

    @property
    def auto_offboard(self) -> bool:
        return self.offboard.auto_offboard

    def submit_setpoint(self, t_ns: int, sp: Setpoint) -> bool:
        """Validate and store an offboard setpoint (``Offboard.submit``)."""
        return self.offboard.submit(t_ns, sp)

    def request_mode(self, t_ns: int, mode: Mode) -> tuple[bool, str]:
        """Ask for a mode (``Offboard.request_mode``)."""
        return self.offboard.request_mode(t_ns, mode)

    def pop_events(self) -> list[FcEvent]:
        """Events since the last call (oldest first)."""
        return self.offboard.pop_events()

    # ---------------------------------------------------------------- telemetry

    @property
    def applied_acc_sp(self) -> np.ndarray:
        """(3,) NED acceleration setpoint applied at the last velocity-loop run. Horizontal:
        after tilt/thrust limiting (the request if it was producible, else what the limited
        thrust produces). Offboard acceleration: the companion's setpoint; velocity/hold: the
        velocity-PID output. The sysid input u is the North component."""
        return np.array(self.pos_ctl.acc_sp)

    def status(self) -> FcSnapshot:
        """A snapshot of mode, limits and setpoints (copies)."""
        t = self._last_fast_ns
        ob, pc = self.offboard, self.pos_ctl
        return FcSnapshot(mode=ob.mode, armed=self.armed, failsafe=ob.failsafe,
                          failsafe_reason=ob.failsafe_reason, rejected=dict(ob.rejected),
                          acc_sp=np.array(pc.acc_sp), thrust=pc.thrust, tilt_rad=pc.tilt,
                          vel_sp=np.array(pc.vel_sp),
                          yaw_sp=NAN if pc.yaw_sp is None else pc.yaw_sp,
                          q_sp=np.array(pc.q_sp), rate_sp=np.array(self._rate_sp),
                          torque=np.array(self._torque), motors=np.array(self._motors),
                          offboard_stream_ok=t is not None and ob.stream_ok(t),
                          setpoint_invalid=ob.mode in _OFFBOARD and not ob.active_valid)

    # ---------------------------------------------------------------- the loops

    def update(self, t_ns: int, est: Estimate) -> np.ndarray:
        """One fc step at time t_ns (ns) with the current estimate; returns motors (4,) [0, 1]."""
        p, v, q, w = est.pos_ned, est.vel_ned, est.quat, est.omega_frd
        return np.array(self.update_f(
            t_ns, (float(p[0]), float(p[1]), float(p[2])), (float(v[0]), float(v[1]), float(v[2])),
            (float(q[0]), float(q[1]), float(q[2]), float(q[3])), (float(w[0]), float(w[1]), float(w[2]))))

    def update_f(self, t_ns: int, pos: Sequence[float], vel: Sequence[float], quat: Sequence[float],
                 omega: Sequence[float]) -> tuple[float, float, float, float]:
        """Float version of ``update`` (the fc core's hot path, 250 times a second): the
        estimate as Python floats (NED position, velocity, w-first quat, FRD body rates),
        the motors as a tuple. Nothing here allocates an array: numpy costs about a
        microsecond per operation on 3 or 4 values."""
        t_ns = int(t_ns)
        ob = self.offboard
        ob.check(t_ns)
        pc = self.pos_ctl
        lv = self._last_vel_ns
        vel_dt_ns = self._vel_dt_ns
        self.velocity_loop_ran = ran = lv is None or t_ns - lv >= vel_dt_ns - vel_dt_ns // 20
        if ran:
            dt = self.params.velocity_dt_s if lv is None else min(max((t_ns - lv) * 1e-9, 1e-4), 0.1)
            pc.update(dt, (pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2]), yaw_from_quat(quat),
                      ob.active_setpoint(), hold_all=ob.take_hold_latch())
            self._last_vel_ns = t_ns
        lf = self._last_fast_ns
        dtf = 0.004 if lf is None else min(max((t_ns - lf) * 1e-9, 1e-5), 0.05)
        self._last_fast_ns = t_ns
        rate_sp = self.att_p.update_f((quat[0], quat[1], quat[2], quat[3]), pc.q_sp, self._yaw_w)
        torque = self.rate_pid.update_f(dtf, rate_sp, (omega[0], omega[1], omega[2]))
        ts = self._ts
        motors, sat_pos, sat_neg = mix_quad_x_f(pc.thrust, torque[0] * ts[0], torque[1] * ts[1],
                                                torque[2] * ts[2])
        self.rate_pid.set_saturation(sat_pos, sat_neg)
        self._rate_sp = rate_sp
        self._torque = torque
        self._motors = motors
        return motors


__all__ = ["Estimate", "FcSnapshot", "FlightController"]
