"""The fc core: offboard -> position control -> attitude control -> rate control -> mixer.

    fc = FlightController(params, initial_pos_ned=(0, 0, -2))
    fc.submit_setpoint(t_ns, Setpoint.accel(1.0, 0.0, z=-2.0))   # North acc, East 0, altitude
    motors = fc.update(t_ns, Estimate(pos, vel, quat, omega))   # at every state sample
    fc.velocity_loop_ran                                          # True if this update ran it
    fc.E[:] = est13; motors = fc.update_e(t_ns)   # the same on the (13,) float64 view: the hot path

A composer only: each stage is its own module, as PX4's are (params, offboard,
position_control, attitude_control, rate_control, mixer).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import rig.control.px4.kernels as k
from rig.control.px4.attitude_control import AttitudeP
from rig.control.px4.offboard import _OFFBOARD, FcEvent, Mode, Offboard, Setpoint, _vec3
from rig.control.px4.params import NAN, FcParams
from rig.control.px4.position_control import PositionControl
from rig.control.px4.rate_control import RatePid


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
    setpoint_invalid: bool = False  # offboard, the latest setpoint invalid
    setpoint_flown: str = "ok"  # "ok", "fallback" (the last valid one, <= 200 ms), "failsafe" (stop)


class FlightController:
    """The whole fc core: modes, offboard rules, failsafe, cascade, mixer.

    * Starts armed, in HOLD at ``initial_pos_ned`` (yaw held at the first estimate's yaw).
    * ``submit_setpoint`` / ``request_mode``: offboard.py's rules (``Offboard``): PX4's
      setpoint validity; an invalid setpoint makes the position loop fly the last valid one
      for up to 200 ms, then PX4's failsafe setpoint (stop).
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
        init = _vec3(initial_pos_ned)
        # the kernels' arrays (kernels.py): every stage below works in these, in place
        self._P = k.pack_params(p)
        self._S = k.new_state(p, init)
        self._T = k.new_timing(p)
        self._SP = k.setpoint_rows(self._S)
        self.E = self._S[k.EST:k.EST + 13]  # the estimate the next update_e flies on (a view)
        self._motors = self._S[k.MOTORS:k.MOTORS + 4]
        self.offboard = Offboard(p, auto_offboard=auto_offboard, SP=self._SP, T=self._T)
        self.pos_ctl = PositionControl(p, init, self._P, self._S)
        self.att_p = AttitudeP(p, self._P, self._S)
        self.rate_pid = RatePid(p, self._P, self._S)
        self.velocity_loop_ran = False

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
        t = int(self._T[k.LF]) if self._T[k.LF_OK] else None
        ob, pc = self.offboard, self.pos_ctl
        return FcSnapshot(mode=ob.mode, armed=self.armed, failsafe=ob.failsafe,
                          failsafe_reason=ob.failsafe_reason, rejected=dict(ob.rejected),
                          acc_sp=np.array(pc.acc_sp), thrust=pc.thrust, tilt_rad=pc.tilt,
                          vel_sp=np.array(pc.vel_sp),
                          yaw_sp=NAN if pc.yaw_sp is None else pc.yaw_sp,
                          q_sp=np.array(pc.q_sp), rate_sp=self._S[k.RATE_SP:k.RATE_SP + 3].copy(),
                          torque=self._S[k.TORQUE:k.TORQUE + 3].copy(), motors=self._motors.copy(),
                          offboard_stream_ok=t is not None and ob.stream_ok(t),
                          setpoint_invalid=ob.mode in _OFFBOARD and not ob.active_valid,
                          setpoint_flown=pc.outcome)

    # ---------------------------------------------------------------- the loops

    def update(self, t_ns: int, est: Estimate) -> np.ndarray:
        """One fc step at time t_ns (ns) with the current estimate; returns motors (4,) [0, 1]."""
        E = self.E
        E[0:3] = est.pos_ned
        E[3:6] = est.vel_ned
        E[6:10] = est.quat
        E[10:13] = est.omega_frd
        return np.array(self.update_e(t_ns))

    def update_f(self, t_ns: int, pos: Sequence[float], vel: Sequence[float], quat: Sequence[float],
                 omega: Sequence[float]) -> list[float]:
        """``update`` on floats (NED position, velocity, w-first quat, FRD body rates); the
        motors as a list."""
        self.E[:] = (*pos, *vel, *quat, *omega)
        return self.update_e(t_ns)

    def update_e(self, t_ns: int) -> list[float]:
        """The fc core's hot path, 250 times a second, on the estimate the caller wrote into
        ``E`` (a (13,) float64 view: position, velocity, quat, rates); the motors as a list.
        Python does the mode logic (``Offboard.check``); one kernel call (``kernels.fc_tick``)
        does the cascade."""
        ob = self.offboard
        ob.check(t_ns)
        latch = ob._latch_hold_all
        flags = ((k.F_OFFBOARD if ob.mode in _OFFBOARD and ob._active_sp is not None else 0)
                 | (k.F_VALID if ob.active_valid else 0) | (k.F_HOLD_ALL if latch else 0))
        ran = k.fc_tick(self._P, self._S, self._T, t_ns, flags)
        if ran and latch:
            ob._latch_hold_all = False  # consumed by the velocity loop (take_hold_latch)
        self.velocity_loop_ran = ran
        return self._motors.tolist()


__all__ = ["Estimate", "FcSnapshot", "FlightController"]
