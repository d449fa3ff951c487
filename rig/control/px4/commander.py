"""Arming, takeoff, land and the land detector (PX4's commander, navigator takeoff/land and
land_detector, as a MAVSDK script sees them), on top of a FlightController.

    cmd = Commander(fc, on_ground=True, takeoff_alt_m=2.5)
    cmd.arm(t_ns) / cmd.disarm(t_ns, force=False)   # -> (ok, reason)
    cmd.takeoff(t_ns) / cmd.land(t_ns) / cmd.hold(t_ns)
    if cmd.before_update(t_ns, pos, vel):           # every fc step, before fc.update_f
        motors = fc.update_f(...)                   # the cascade flies
    else:
        motors = (0.0, 0.0, 0.0, 0.0)               # disarmed, or armed and idle on the ground

- Starts on the ground disarmed (`on_ground=True`), or in the air armed in hold (the rig's
  default: the vehicle starts hovering at `scenario.hover_alt_m`).
- Arming: on the ground only (in the air it is already armed); motors stay off until a
  takeoff or offboard is engaged (PX4 spins them at idle: no lift either way).
- Takeoff (AUTO_TAKEOFF): climb at MPC_TKO_SPEED to MIS_TAKEOFF_ALT above the ground the
  vehicle armed on, then hold (AUTO_LOITER) there; landed state TAKEOFF, then IN_AIR.
- Land (AUTO_LAND): descend at MPC_LAND_SPEED at the horizontal position where it began;
  landed state LANDING, then ON_GROUND once the land detector holds for LAND_DETECT_S
  (thrust at MPC_THR_MIN and |vz| < 0.2 m/s, PX4's ground-contact and maybe-landed
  conditions), then disarmed after COM_DISARM_LAND.
- The vertical profile is flown through the position loop's hold point: a hold point
  v/MPC_Z_P below (land) or above (takeoff) the vehicle gives exactly the velocity setpoint v
  from the position P, which is how PX4's FlightTaskAuto feeds its velocity-limited
  position setpoint to the same loop.
- Offboard works from the ground (MAVSDK's offboard examples arm and start offboard on the
  ground): the cascade then runs, and the land detector says when the vehicle is airborne
  (0.3 m above the arming point) or has landed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rig.control.px4.flight_controller import FlightController
from rig.control.px4.offboard import _OFFBOARD, FcEvent, Mode

ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4  # MAV_LANDED_STATE
LAND_DETECT_S = 1.0  # PX4's land detector: ground contact, maybe landed, landed (~1 s in all)
AIRBORNE_M = 0.3
PREFLIGHT_DISARM_S = 10.0  # COM_DISARM_PRFLT: armed on the ground and never took off

#: PX4 name -> (attribute, min, max): the commander's own parameters
COMMANDER_PARAMS: dict[str, tuple[str, float, float]] = {
    "MIS_TAKEOFF_ALT": ("takeoff_alt_m", 0.0, 100.0),
    "MPC_TKO_SPEED": ("tko_speed_mps", 1.0, 5.0),
    "MPC_LAND_SPEED": ("land_speed_mps", 0.6, 3.0),
    "COM_DISARM_LAND": ("disarm_land_s", -1.0, 20.0),
}


@dataclass
class Commander:
    fc: FlightController
    on_ground: bool = False
    takeoff_alt_m: float = 2.5  # MIS_TAKEOFF_ALT
    tko_speed_mps: float = 1.5  # MPC_TKO_SPEED
    land_speed_mps: float = 0.7  # MPC_LAND_SPEED
    disarm_land_s: float = 2.0  # COM_DISARM_LAND (<= 0: no auto-disarm)
    nav: str = field(init=False, default="hold")  # hold | takeoff | land (offboard: fc.mode)
    landed: int = field(init=False, default=IN_AIR)

    def __post_init__(self) -> None:
        self.fc.armed = not self.on_ground
        self.landed = ON_GROUND if self.on_ground else IN_AIR
        # NED z of the ground: where it armed; in the air from the start, the local origin
        # (home, on the ground below the hover point)
        self._ground_z: float | None = None if self.on_ground else 0.0
        self._pos = (0.0, 0.0, 0.0)
        self._z = 0.0
        self._vz = 0.0
        self._target_z = 0.0
        self._xy = (0.0, 0.0)
        self._detect_ns: int | None = None
        self._landed_ns: int | None = None
        self._flying = not self.on_ground  # the cascade ran on the last step
        self._has_flown = not self.on_ground  # since arming (else COM_DISARM_PRFLT applies)
        self._events: list[FcEvent] = []

    # ------------------------------------------------------------ parameters
    def param(self, name: str) -> float:
        return float(getattr(self, COMMANDER_PARAMS[name][0]))

    def set_param(self, name: str, value: float) -> str:
        """"" if set, else why not."""
        attr, lo, hi = COMMANDER_PARAMS[name]
        if not lo <= value <= hi:
            return f"{name} = {value:g} is out of range [{lo:g}, {hi:g}]"
        setattr(self, attr, float(value))
        return ""

    # ------------------------------------------------------------ requests
    def _emit(self, t_ns: int, kind: str, detail: str) -> None:
        self._events.append(FcEvent(int(t_ns), kind, detail))

    def pop_events(self) -> list[FcEvent]:
        ev, self._events = self._events, []
        return ev

    def arm(self, t_ns: int) -> tuple[bool, str]:
        if self.fc.armed:
            return True, "already armed"
        if self.landed != ON_GROUND:
            return False, "not landed"
        self.fc.armed = True
        self._ground_z = self._z
        self.nav = "hold"
        self._landed_ns = t_ns
        self._has_flown = False
        self._emit(t_ns, "armed", "armed on the ground")
        return True, "ok"

    def disarm(self, t_ns: int, force: bool = False) -> tuple[bool, str]:
        if not self.fc.armed:
            return True, "already disarmed"
        if self.landed != ON_GROUND and not force:
            return False, "not landed"
        self.fc.armed = False
        self.nav = "hold"
        self._emit(t_ns, "disarmed", "forced" if force and self.landed != ON_GROUND else "landed")
        return True, "ok"

    def takeoff(self, t_ns: int, alt_m: float | None = None) -> tuple[bool, str]:
        """Climb to `alt_m` (default MIS_TAKEOFF_ALT) above the ground it armed on."""
        if not self.fc.armed:
            return False, "disarmed"
        if self.landed in (IN_AIR, LANDING) and self.nav != "land":
            self.hold(t_ns)
            return True, "already in the air: holding"
        alt = self.takeoff_alt_m if alt_m is None or math.isnan(alt_m) else float(alt_m)
        ground = self._z if self._ground_z is None else self._ground_z
        self._target_z = ground - alt
        self._xy = (self._pos[0], self._pos[1])
        self.fc.request_mode(t_ns, Mode.HOLD)
        self.nav = "takeoff"
        if self.landed == ON_GROUND:
            self.landed = TAKEOFF
        self._emit(t_ns, "takeoff", f"to {alt:g} m")
        return True, "ok"

    def land(self, t_ns: int) -> tuple[bool, str]:
        if not self.fc.armed:
            return False, "disarmed"
        if self.landed == ON_GROUND:
            return True, "already landed"
        self.fc.request_mode(t_ns, Mode.HOLD)
        self.nav = "land"
        self._xy = (self._pos[0], self._pos[1])
        self.landed = LANDING
        self._detect_ns = None
        self._emit(t_ns, "land", "landing")
        return True, "ok"

    def hold(self, t_ns: int) -> None:
        """Hold where the vehicle is (AUTO_LOITER; also what stopping offboard asks for)."""
        self.fc.request_mode(t_ns, Mode.HOLD)
        if self.nav != "hold":
            self.nav = "hold"
            if self.landed in (TAKEOFF, LANDING):
                self.landed = IN_AIR

    # ------------------------------------------------------------ every step
    def before_update(self, t_ns: int, pos: tuple[float, float, float], vel: tuple[float, float, float]
                      ) -> bool:
        """Advance the state machine on the estimate; True if the cascade flies this step."""
        fc = self.fc
        self._pos, self._z, self._vz = pos, pos[2], vel[2]
        if fc.mode in _OFFBOARD and self.nav != "hold":
            self.nav = "hold"  # offboard replaced takeoff/land
        offboard = fc.mode in _OFFBOARD
        fly = fc.armed and (self.landed != ON_GROUND or offboard or self.nav == "takeoff")
        if not fly:
            fc.offboard.check(t_ns)  # mode rules keep running (offboard loss, auto offboard)
            self._flying = False
            self._auto_disarm(t_ns)
            return False
        if not self._flying:  # spool up: the loops start from rest at the current point
            fc.pos_ctl.vel_pid.reset()
            fc.rate_pid.reset()
            fc.pos_ctl.hold_pos = list(pos)
            fc.pos_ctl.yaw_sp = None
            self._flying = True
        self._vertical_profile(pos)
        self._detect(t_ns, pos)
        return True

    def _vertical_profile(self, pos: tuple[float, float, float]) -> None:
        pc = self.fc.pos_ctl
        kz = max(self.fc.params.z_p, 1e-3)
        if self.nav == "takeoff":
            z_sp = max(self._target_z, pos[2] - self.tko_speed_mps / kz)
            pc.hold_pos = [self._xy[0], self._xy[1], z_sp]
            if abs(pos[2] - self._target_z) < 0.1:
                self.nav = "hold"
                pc.hold_pos = [self._xy[0], self._xy[1], self._target_z]
                self.landed = IN_AIR
        elif self.nav == "land":
            pc.hold_pos = [self._xy[0], self._xy[1], pos[2] + self.land_speed_mps / kz]

    def _detect(self, t_ns: int, pos: tuple[float, float, float]) -> None:
        ground = self._ground_z
        if self.landed in (ON_GROUND, TAKEOFF) and ground is not None and pos[2] < ground - AIRBORNE_M:
            if not self._has_flown:
                self._emit(t_ns, "in_air", "airborne")
            self._has_flown = True
            if self.landed == ON_GROUND:
                self.landed = IN_AIR
            return
        near = ground is not None and pos[2] > ground - 0.5  # PX4: ground contact needs low altitude
        if near and self.landed in (IN_AIR, LANDING) and (self.nav == "land" or self.fc.mode in _OFFBOARD):
            sat = self.fc.pos_ctl.sat
            if sat.thrust_at_min and abs(self._vz) < 0.2:
                if self._detect_ns is None:
                    self._detect_ns = t_ns
                elif t_ns - self._detect_ns >= int(LAND_DETECT_S * 1e9):
                    self._touchdown(t_ns)
            else:
                self._detect_ns = None

    def _touchdown(self, t_ns: int) -> None:
        self.landed = ON_GROUND
        self.nav = "hold"
        self._ground_z = self._z
        self._landed_ns = t_ns
        self._detect_ns = None
        if self.fc.mode not in _OFFBOARD:  # in offboard the companion still flies (PX4 too)
            self.fc.request_mode(t_ns, Mode.HOLD)
        self._emit(t_ns, "landed", "landed")

    def _auto_disarm(self, t_ns: int) -> None:
        """COM_DISARM_LAND after a landing, COM_DISARM_PRFLT (10 s) after arming without flying."""
        wait = self.disarm_land_s if self._has_flown else PREFLIGHT_DISARM_S
        if (self.fc.armed and self.landed == ON_GROUND and wait > 0 and self._landed_ns is not None
                and t_ns - self._landed_ns >= int(wait * 1e9)):
            self.fc.armed = False
            self._emit(t_ns, "disarmed", "auto-disarmed after landing")


__all__ = ["COMMANDER_PARAMS", "IN_AIR", "LANDING", "ON_GROUND", "TAKEOFF", "Commander"]
