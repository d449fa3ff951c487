"""Offboard: flight modes, the setpoint stream and the failsafe state machine (PX4 commander +
FlightTaskOffboard's rules as a companion sees them).

    ob = Offboard(params, auto_offboard=True)
    ob.submit(t_ns, Setpoint.accel(1.0, 0.0, z=-2.0))   # store; False if invalid (PX4's rules)
    ob.check(t_ns)                          # every fc step: engage offboard / detect loss
    ob.mode, ob.active_setpoint()           # what the position loop flies (None: hold)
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
    """A TrajectorySetpoint-like offboard setpoint (NED). NaN = field unused, as in PX4.

    Per axis (PX4 PositionControl): a finite position gives a velocity setpoint through the
    position P, a finite velocity is added to it as feed-forward (or used alone) and runs the
    velocity PID, a finite acceleration is added to the PID's output as feed-forward (or flown
    alone, the PID bypassed). yaw NaN keeps the current yaw setpoint.

    Valid (``validity``) only as PX4 has it: x and y of each of position, velocity and
    acceleration come as a pair (both finite or both NaN), every axis has at least one finite
    field, and nothing is infinite. So a "North acceleration only" setpoint is invalid; the
    thesis's companion sends North acceleration, East acceleration 0 and the altitude by
    position (``Setpoint.accel(a, 0.0, z=-2.0)``).
    """

    velocity: tuple[float, float, float] | np.ndarray = (NAN, NAN, NAN)
    acceleration: tuple[float, float, float] | np.ndarray = (NAN, NAN, NAN)
    yaw: float = NAN
    position: tuple[float, float, float] | np.ndarray = (NAN, NAN, NAN)

    @classmethod
    def accel(cls, north: float, east: float = NAN, down: float = NAN, yaw: float = NAN,
              z: float = NAN) -> Setpoint:
        """Acceleration setpoint, optionally with an altitude (position z, NED)."""
        return cls(acceleration=(north, east, down), yaw=yaw, position=(NAN, NAN, z))

    @classmethod
    def vel(cls, north: float, east: float = NAN, down: float = NAN, yaw: float = NAN,
            z: float = NAN) -> Setpoint:
        """Velocity setpoint, optionally with an altitude (position z, NED)."""
        return cls(velocity=(north, east, down), yaw=yaw, position=(NAN, NAN, z))


ActiveSetpoint = tuple[Vec3, Vec3, Vec3, float]  # position, velocity, acceleration, yaw
# PX4's failsafe setpoint with a valid velocity estimate (MulticopterPositionControl::
# generateFailsafeSetpoint): stop in place, vx = vy = vz = 0, nothing else controlled.
FAILSAFE_SETPOINT: ActiveSetpoint = ((NAN, NAN, NAN), (0.0, 0.0, 0.0), (NAN, NAN, NAN), NAN)


def validity(pos: Vec3, vel: Vec3, acc: Vec3, yaw: float = NAN) -> str:
    """"" if PX4 would fly the setpoint, else why not: "non_finite" (an infinite value),
    "xy_unpaired" (x and y of position, velocity or acceleration not both finite or both NaN;
    PositionControl::update), "axis_uncontrolled" (an axis with no finite position, velocity
    or acceleration: PX4 finds no finite acceleration for it). Finite values of any size are
    valid: the loops apply PX4's velocity, tilt and thrust limits."""
    if any(math.isinf(v) for v in pos + vel + acc + (yaw,)):
        return "non_finite"
    for g in (pos, vel, acc):
        if (g[0] == g[0]) != (g[1] == g[1]):
            return "xy_unpaired"
    for i in range(3):
        if pos[i] != pos[i] and vel[i] != vel[i] and acc[i] != acc[i]:
            return "axis_uncontrolled"
    return ""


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
    * ``submit``: stores an offboard setpoint; invalid ones are counted in ``rejected`` by
      reason and their values never reach the loops.
    * Offboard needs a stream: >= ``stream_min_count`` setpoints (valid or not, as PX4's
      offboard_control_mode) within
      ``stream_window_s``. With ``auto_offboard`` the fc switches to offboard as soon as such a
      stream exists (also after a failsafe, once a new stream arrives); ``request_mode(HOLD)``
      suspends that until offboard is requested again.
    * Offboard loss: no setpoint for COM_OF_LOSS_T -> FAILSAFE_HOLD at the current
      position. An invalid setpoint (``validity``) keeps offboard alive but is flown as PX4's
      failsafe setpoint: stop in place (velocity 0 on every axis) until a valid one arrives.
    """

    def __init__(self, params: FcParams, auto_offboard: bool = True) -> None:
        self.params = params
        self.auto_offboard = auto_offboard
        self.mode = Mode.HOLD
        self.failsafe = False
        self.failsafe_reason = ""
        self.rejected: dict[str, int] = {}
        self._events: list[FcEvent] = []
        self._active_sp: ActiveSetpoint | None = None
        self.active_valid = False  # the active setpoint passes PX4's validity rules
        self._sp_has_acc = False
        self._sp_ns: list[int] = []  # times of the most recent setpoints
        self._last_sp_ns: int | None = None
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

    def active_setpoint(self) -> ActiveSetpoint | None:
        """(position, velocity, acceleration, yaw) to fly in offboard (the latest setpoint;
        PX4's failsafe setpoint if that one is invalid), None when holding position."""
        if self.mode not in _OFFBOARD or self._active_sp is None:
            return None
        return self._active_sp if self.active_valid else FAILSAFE_SETPOINT

    def take_hold_latch(self) -> bool:
        """True once after a change that must re-latch the hold position on every axis."""
        latch, self._latch_hold_all = self._latch_hold_all, False
        return latch

    def _reject(self, t_ns: int, reason: str) -> bool:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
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
        """Store an offboard setpoint; True if it is valid (``validity``).

        As on PX4 every decodable setpoint becomes the latest one and keeps the offboard
        stream alive (PX4's offboard_control_mode comes with it); an invalid one is flown as
        PX4's failsafe setpoint (stop in place) until a valid one arrives, and is counted in
        ``rejected`` by reason. "malformed" (not 3 numbers per field) is dropped outright.
        """
        t_ns = int(t_ns)
        p = self.params
        try:
            pos = _vec3(getattr(sp, "position", (NAN, NAN, NAN)))
            vel = _vec3(sp.velocity)
            acc = _vec3(sp.acceleration)
            yaw = float(sp.yaw)
        except (ValueError, TypeError, AttributeError):
            return self._reject(t_ns, "malformed")
        why = validity(pos, vel, acc, yaw)
        self._active_sp = (pos, vel, acc, yaw)
        self.active_valid = not why
        self._sp_has_acc = any(a == a for a in acc)
        self._last_sp_ns = t_ns
        self._sp_ns.append(t_ns)
        if len(self._sp_ns) > max(2, p.stream_min_count):
            del self._sp_ns[0]
        if self.mode in _OFFBOARD:
            self.mode = Mode.OFFBOARD_ACCEL if self._sp_has_acc else Mode.OFFBOARD_VELOCITY
        if why:
            return self._reject(t_ns, why)
        return True

    def stream_ok(self, t_ns: int) -> bool:
        """A fresh valid stream at t_ns: enough recent setpoints, new since any failsafe."""
        p = self.params
        n = p.stream_min_count
        if len(self._sp_ns) < n:
            return False
        oldest = self._sp_ns[-n]
        if t_ns - oldest > int(p.stream_window_s * 1e9):
            return False
        if self._failsafe_ns is not None and oldest <= self._failsafe_ns:
            return False  # the stream must be new since the failsafe
        return True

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
            if self._last_sp_ns is None or t_ns - self._last_sp_ns > int(p.of_loss_t_s * 1e9):
                self._enter_failsafe(t_ns, "offboard_lost", f"no setpoint for {p.of_loss_t_s:g} s")
        elif self.auto_offboard and not self._auto_suspended and self.stream_ok(t_ns):
            self._engage_offboard(t_ns)


__all__ = ["FAILSAFE_SETPOINT", "ActiveSetpoint", "FcEvent", "Mode", "Offboard", "Setpoint", "validity"]
