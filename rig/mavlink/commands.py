"""Arm, disarm, takeoff, land and hold over MAVLink, answered as PX4 answers them.

    res = vehicle_command(commander, t_ns, cmd, params)   # None: not one of these commands
    res.result, res.text                                  # MAV_RESULT, STATUSTEXT ("" = none)
    custom_mode(fc, commander, asked_position)            # HEARTBEAT custom_mode

- MAV_CMD_COMPONENT_ARM_DISARM (400): arm on the ground (in the air it is already armed:
  ACCEPTED); disarm only landed, unless param2 is 21196 (PX4's force). DENIED with
  PX4's words otherwise.
- MAV_CMD_NAV_TAKEOFF (22): param7 is the altitude AMSL (PX4; NaN: MIS_TAKEOFF_ALT above the
  ground); DENIED when disarmed.
- MAV_CMD_NAV_LAND (21): AUTO_LAND at the current horizontal position.
- DO_SET_MODE to AUTO_LOITER / POSCTL is the endpoint's; it tells the commander (hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rig.control.px4.commander import Commander
from rig.control.px4.offboard import _OFFBOARD, Mode
from rig.mavlink import px4
from rig.mavlink.px4 import mavlink


@dataclass
class CommandResult:
    result: int
    text: str = ""
    severity: int = mavlink.MAV_SEVERITY_INFO


def vehicle_command(cmd: Commander, t_ns: int, command: int, p: tuple[float, ...],
                    home_alt_m: float = 0.0) -> CommandResult | None:
    A = mavlink
    if command == px4.CMD_ARM_DISARM:
        if p[0] >= 0.5:
            ok, why = cmd.arm(t_ns)
            if ok:
                return CommandResult(A.MAV_RESULT_ACCEPTED, "Armed by external command" if why == "ok" else "")
            return CommandResult(A.MAV_RESULT_DENIED, f"Arming denied: {why}", A.MAV_SEVERITY_CRITICAL)
        ok, why = cmd.disarm(t_ns, force=round(p[1]) == px4.FORCE_DISARM_MAGIC)
        if ok:
            return CommandResult(A.MAV_RESULT_ACCEPTED, "Disarmed by external command" if why == "ok" else "")
        return CommandResult(A.MAV_RESULT_DENIED, f"Disarming denied: {why}", A.MAV_SEVERITY_CRITICAL)
    if command == px4.CMD_TAKEOFF:
        alt_amsl = p[6]
        rel = None if not math.isfinite(alt_amsl) else alt_amsl - home_alt_m
        if rel is not None and rel <= 0:
            rel = None  # PX4: an altitude below home means "use MIS_TAKEOFF_ALT"
        ok, why = cmd.takeoff(t_ns, rel)
        if not ok:
            return CommandResult(A.MAV_RESULT_DENIED, f"Takeoff denied: {why}", A.MAV_SEVERITY_CRITICAL)
        return CommandResult(A.MAV_RESULT_ACCEPTED,
                             "Takeoff: already airborne, holding" if why.startswith("already") else "")
    if command == px4.CMD_LAND:
        ok, why = cmd.land(t_ns)
        if not ok:
            return CommandResult(A.MAV_RESULT_DENIED, f"Land denied: {why}", A.MAV_SEVERITY_CRITICAL)
        return CommandResult(A.MAV_RESULT_ACCEPTED, "")
    return None


def custom_mode(fc: Any, cmd: Commander | None, asked_position: bool) -> int:
    """PX4's custom_mode for the HEARTBEAT."""
    if fc.mode in _OFFBOARD:
        return px4.CUSTOM_OFFBOARD
    if cmd is not None and fc.mode == Mode.HOLD:
        if cmd.nav == "takeoff":
            return px4.CUSTOM_TAKEOFF
        if cmd.nav == "land":
            return px4.CUSTOM_LAND
    if fc.mode == Mode.HOLD and asked_position:
        return px4.CUSTOM_POSITION
    return px4.CUSTOM_HOLD


__all__ = ["CommandResult", "custom_mode", "vehicle_command"]
