"""Offboard: flight modes, the setpoint stream and the failsafe state machine (PX4 commander +
FlightTaskOffboard's rules as a companion sees them).

    ob = Offboard(params, auto_offboard=True)
    ob.submit(t_ns, Setpoint.accel(1.0))   # validate and store; False if rejected
    ob.check(t_ns)                          # every fc step: engage offboard / detect loss
    ob.mode, ob.active_setpoint()           # what the position loop flies
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from rig.control.px4.params import NAN, FcParams

Vec3 = tuple[float, float, float]


class Mode(enum.Enum):
    """Flight modes. OFFBOARD_* is one PX4 offboard mode; which one is reported follows the
    active setpoint (any acceleration field -> OFFBOARD_ACCEL, else OFFBOARD_VELOCITY).
    FAILSAFE_HOLD is position hold entered by the failsafe (``status().failsafe`` True)."""

    HOLD = "hold"
    OFFBOARD_VELOCITY = "offboard_velocity"
    OFFBOARD_ACCEL = "offboard_accel"
    FAILSAFE_HOLD = "failsafe_hold"


_OFFBOARD = (Mode.OFFBOARD_VELOCITY, Mode.OFFBOARD_ACCEL)


def _vec3(x: object) -> tuple[float, float, float]:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise ValueError("need 3 values")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass
class Setpoint:
    """A TrajectorySetpoint-like offboard setpoint (NED). NaN = field unused.

    Semantics here: an axis with a finite acceleration is flown on that acceleration (the
    velocity PID is bypassed); if the same axis also has a finite velocity, the velocity PID
    runs and the acceleration is its feedforward (PX4's behaviour). An axis with only a
    velocity runs the velocity PID. An axis with neither is held by the fc's own loops at the
    position latched when it became uncontrolled (e.g. the thesis companion sends only North
    acceleration: East and Down stay in position hold). yaw NaN keeps the current yaw setpoint.
    """

    velocity: tuple[float, float, float] | np.ndarray = (NAN, NAN, NAN)
    acceleration: tuple[float, float, float] | np.ndarray = (NAN, NAN, NAN)
    yaw: float = NAN

    @classmethod
    def accel(cls, north: float, east: float = NAN, down: float = NAN, yaw: float = NAN) -> "Setpoint":
        """Acceleration-only setpoint (MAVLink type_mask 3135 when yaw is NaN)."""
        return cls(acceleration=(north, east, down), yaw=yaw)

    @classmethod
    def vel(cls, north: float, east: float = NAN, down: float = NAN, yaw: float = NAN) -> "Setpoint":
        """Velocity-only setpoint (MAVLink type_mask 3527 when yaw is NaN)."""
        return cls(velocity=(north, east, down), yaw=yaw)



@dataclass
class FcEvent:
    """Something a ground station would be told (the core's; rig.messages.Event is the wire
    message the fc node makes of it). kind: offboard_engaged, offboard_lost,
    setpoint_rejected, failsafe_hold, mode_refused, mode_changed."""

    t_ns: int
    kind: str
    detail: str


class Offboard:
    """Modes, offboard rules and failsafe.

    * Starts in HOLD.
    * ``submit``: validates and stores an offboard setpoint; invalid ones are counted in
      ``rejected`` by reason and never reach the loops.
    * Offboard needs a stream: >= ``stream_min_count`` valid setpoints within
      ``stream_window_s``. With ``auto_offboard`` the fc switches to offboard as soon as such a
      stream exists (also after a failsafe, once a new stream arrives); ``request_mode(HOLD)``
      suspends that until offboard is requested again.
    * Offboard loss: no valid setpoint for COM_OF_LOSS_T -> FAILSAFE_HOLD at the current
      position. An invalid setpoint: the last valid one keeps being used; if no valid one
      arrives within ``invalid_sp_hold_s`` (0.2 s) of the first invalid one -> FAILSAFE_HOLD.
    """

    def __init__(self, params: FcParams, auto_offboard: bool = True) -> None:
        self.params = params
        self.auto_offboard = auto_offboard
        self.mode = Mode.HOLD
        self.failsafe = False
        self.failsafe_reason = ""
        self.rejected: dict[str, int] = {}
        self._events: list[FcEvent] = []
        self._active_sp: tuple[Vec3, Vec3, float] | None = None
        self._sp_has_acc = False
        self._valid_ns: list[int] = []  # times of the most recent valid setpoints
        self._last_valid_ns: int | None = None
        self._invalid_since_ns: int | None = None
        self._failsafe_ns: int | None = None
        self._auto_suspended = False
        self._latch_hold_all = False
        self._rej_last_event_ns: int | None = None
        self._rej_suppressed = 0

    # ---------------------------------------------------------------- events

    def _emit(self, t_ns: int, kind: str, detail: str) -> None:
        self._events.append(FcEvent(int(t_ns), kind, detail))

    def pop_events(self) -> list[FcEvent]:
        """Events since the last call (oldest first)."""
        ev, self._events = self._events, []
        return ev

    # ---------------------------------------------------------------- what the loops fly

    def active_setpoint(self) -> tuple[Vec3, Vec3, float] | None:
        """(velocity, acceleration, yaw) to fly in offboard, None when holding position."""
        return self._active_sp if self.mode in _OFFBOARD else None

    def take_hold_latch(self) -> bool:
        """True once after a change that must re-latch the hold position on every axis."""
        latch, self._latch_hold_all = self._latch_hold_all, False
        return latch

    def _reject(self, t_ns: int, reason: str) -> bool:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        if self._invalid_since_ns is None:
            self._invalid_since_ns = t_ns
        last = self._rej_last_event_ns
        if last is None or t_ns - last >= int(self.params.reject_report_s * 1e9):
            extra = f" ({self._rej_suppressed} more rejected since the last report)" if self._rej_suppressed else ""
            self._emit(t_ns, "setpoint_rejected", reason + extra)
            self._rej_last_event_ns = t_ns
            self._rej_suppressed = 0
        else:
            self._rej_suppressed += 1
        return False

    def submit(self, t_ns: int, sp: Setpoint) -> bool:
        """Validate and store an offboard setpoint. False (and counted in ``rejected``) for:
        "malformed" (not 3 numbers), "inf", "empty" (no finite velocity or acceleration),
        "vel_range" (|v_xy| > MPC_XY_VEL_MAX or |v_z| > MPC_XY_VEL_MAX), "acc_range"
        (a component beyond 2 MPC_ACC_HOR_MAX). In-range velocities are further limited
        to the PX4 velocity limits by the loop."""
        t_ns = int(t_ns)
        p = self.params
        try:
            vel = _vec3(sp.velocity)
            acc = _vec3(sp.acceleration)
            yaw = float(sp.yaw)
        except (ValueError, TypeError, AttributeError):
            return self._reject(t_ns, "malformed")
        vals = vel + acc + (yaw,)
        if any(math.isinf(v) for v in vals):
            return self._reject(t_ns, "inf")
        if all(v != v for v in vel + acc):
            return self._reject(t_ns, "empty")
        vx, vy, vz = (v if v == v else 0.0 for v in vel)
        if math.hypot(vx, vy) > p.xy_vel_max or abs(vz) > p.xy_vel_max:
            return self._reject(t_ns, "vel_range")
        if any(a == a and abs(a) > p.acc_reject_max for a in acc):
            return self._reject(t_ns, "acc_range")
        self._active_sp = (vel, acc, yaw)
        self._sp_has_acc = any(a == a for a in acc)
        self._last_valid_ns = t_ns
        self._valid_ns.append(t_ns)
        if len(self._valid_ns) > max(2, p.stream_min_count):
            del self._valid_ns[0]
        self._invalid_since_ns = None
        if self.mode in _OFFBOARD:
            self.mode = Mode.OFFBOARD_ACCEL if self._sp_has_acc else Mode.OFFBOARD_VELOCITY
        return True

    def stream_ok(self, t_ns: int) -> bool:
        """A fresh valid stream at t_ns: enough recent setpoints, new since any failsafe."""
        p = self.params
        n = p.stream_min_count
        if len(self._valid_ns) < n:
            return False
        oldest = self._valid_ns[-n]
        if t_ns - oldest > int(p.stream_window_s * 1e9):
            return False
        if self._failsafe_ns is not None and oldest <= self._failsafe_ns:
            return False  # the stream must be new since the failsafe
        return self._invalid_since_ns is None

    def _engage_offboard(self, t_ns: int) -> None:
        self.mode = Mode.OFFBOARD_ACCEL if self._sp_has_acc else Mode.OFFBOARD_VELOCITY
        self.failsafe = False
        self.failsafe_reason = ""
        self._failsafe_ns = None
        self._emit(t_ns, "offboard_engaged", self.mode.value)

    def request_mode(self, t_ns: int, mode: Mode) -> tuple[bool, str]:
        """Ask for a mode. HOLD is always granted (position hold where the vehicle is; it also
        suspends ``auto_offboard``). OFFBOARD_* is refused ("mode_refused" event) unless a
        fresh valid setpoint stream exists. FAILSAFE_HOLD cannot be requested."""
        t_ns = int(t_ns)
        if mode == Mode.HOLD:
            self._auto_suspended = True
            if self.mode != Mode.HOLD:
                self.mode = Mode.HOLD
                self.failsafe = False
                self.failsafe_reason = ""
                self._failsafe_ns = None
                self._latch_hold_all = True
                self._emit(t_ns, "mode_changed", "hold")
            return True, "ok"
        if mode in _OFFBOARD:
            self._auto_suspended = False
            if self.mode in _OFFBOARD:
                return True, "already offboard"
            if not self.stream_ok(t_ns):
                reason = "no fresh setpoint stream"
                self._emit(t_ns, "mode_refused", f"{mode.value}: {reason}")
                return False, reason
            self._engage_offboard(t_ns)
            return True, "ok"
        reason = f"{mode.value} cannot be requested"
        self._emit(t_ns, "mode_refused", reason)
        return False, reason

    def _enter_failsafe(self, t_ns: int, kind: str, reason: str) -> None:
        self.mode = Mode.FAILSAFE_HOLD
        self.failsafe = True
        self.failsafe_reason = reason
        self._failsafe_ns = t_ns
        self._latch_hold_all = True
        self._emit(t_ns, kind, reason)
        self._emit(t_ns, "failsafe_hold", reason)

    def check(self, t_ns: int) -> None:
        """Once per fc step: detect offboard loss (-> failsafe) or engage offboard."""
        p = self.params
        if self.mode in _OFFBOARD:
            if self._last_valid_ns is None or t_ns - self._last_valid_ns > int(p.of_loss_t_s * 1e9):
                self._enter_failsafe(t_ns, "offboard_lost", f"no valid setpoint for {p.of_loss_t_s:g} s")
            elif (self._invalid_since_ns is not None
                  and t_ns - self._invalid_since_ns > int(p.invalid_sp_hold_s * 1e9)):
                self._enter_failsafe(t_ns, "offboard_lost",
                                     f"invalid setpoints for {p.invalid_sp_hold_s:g} s")
        elif self.auto_offboard and not self._auto_suspended and self.stream_ok(t_ns):
            self._engage_offboard(t_ns)


__all__ = ["FcEvent", "Mode", "Offboard", "Setpoint"]
