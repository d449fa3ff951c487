"""The fc's parameters by PX4 name: read, range-check, set (the inverse of airframe.px4_params).

    table = px4_table(params)                 # name -> Px4Param (value in PX4 units, type, range)
    set_px4(params, "MPC_XY_VEL_P_ACC", 2.5)  # FcParams field(s) changed in place; ValueError if
                                              # the name is unknown or the value out of range
    refresh(fc)                               # a FlightController re-reads its cached gains

The names, units and meanings are the ones `rig params` prints (airframe.px4_params): the
values the fc flies with. Ranges are PX4's parameter metadata (min/max of the PX4 main
parameter definitions) where they bind; a value outside them is refused, as QGroundControl
refuses it. Parameters of the rig's commander (takeoff/land: MIS_TAKEOFF_ALT, MPC_TKO_SPEED,
MPC_LAND_SPEED, COM_DISARM_LAND) live on the Commander and are listed by
`rig.control.px4.commander.COMMANDER_PARAMS`.

``LIVE`` names change the flight at once when set over MAVLink (gains, limits, timeouts);
the others (filters, loop rates) are fixed when the fc starts, and are set from a
parameter file only (`nodes.fc.params_file`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rig.control.px4.airframe import px4_params
from rig.control.px4.params import FcParams

INT32, REAL32 = 6, 9  # MAV_PARAM_TYPE_INT32 / _REAL32, as PX4 types its parameters


@dataclass(frozen=True)
class Px4Param:
    name: str
    value: float
    ptype: int  # INT32 or REAL32
    lo: float
    hi: float
    what: str


# name -> (min, max, int?) from PX4's parameter metadata (module.yaml / *_params.c)
RANGES: dict[str, tuple[float, float, bool]] = {
    "MPC_XY_P": (0.0, 2.0, False), "MPC_Z_P": (0.0, 1.5, False),
    "MPC_XY_VEL_P_ACC": (1.2, 5.0, False), "MPC_XY_VEL_I_ACC": (0.0, 60.0, False),
    "MPC_XY_VEL_D_ACC": (0.1, 2.0, False), "MPC_Z_VEL_P_ACC": (2.0, 15.0, False),
    "MPC_Z_VEL_I_ACC": (0.2, 3.0, False), "MPC_Z_VEL_D_ACC": (0.0, 2.0, False),
    "MPC_VELD_LP": (0.0, 10.0, False), "MPC_XY_VEL_MAX": (0.0, 20.0, False),
    "MPC_Z_VEL_MAX_UP": (0.5, 8.0, False), "MPC_Z_VEL_MAX_DN": (0.5, 4.0, False),
    "MPC_ACC_HOR_MAX": (2.0, 15.0, False), "MPC_TILTMAX_AIR": (20.0, 89.0, False),
    "MPC_THR_HOVER": (0.1, 0.8, False), "MPC_USE_HTE": (0, 0, True),
    "MPC_THR_MIN": (0.05, 1.0, False), "MPC_THR_MAX": (0.0, 1.0, False),
    "MPC_THR_XY_MARG": (0.0, 0.5, False),
    "MC_ROLL_P": (0.0, 12.0, False), "MC_PITCH_P": (0.0, 12.0, False), "MC_YAW_P": (0.0, 5.0, False),
    "MC_YAW_WEIGHT": (0.0, 1.0, False),
    "MC_ROLLRATE_MAX": (0.0, 1800.0, False), "MC_PITCHRATE_MAX": (0.0, 1800.0, False),
    "MC_YAWRATE_MAX": (0.0, 1800.0, False),
    "MC_AIRMODE": (0, 0, True),
    "IMU_GYRO_CUTOFF": (0.0, 1000.0, False), "IMU_DGYRO_CUTOFF": (0.0, 1000.0, False),
    "IMU_GYRO_RATEMAX": (100.0, 2000.0, False), "COM_OF_LOSS_T": (0.0, 60.0, False),
}
for _ax, _lim in (("ROLL", "RR"), ("PITCH", "PR"), ("YAW", "YR")):
    RANGES[f"MC_{_ax}RATE_P"] = (0.0, 0.6, False)
    RANGES[f"MC_{_ax}RATE_I"] = (0.0, 0.6, False)
    RANGES[f"MC_{_ax}RATE_D"] = (0.0, 0.01, False)
    RANGES[f"MC_{_ax}RATE_K"] = (0.01, 5.0, False)
    RANGES[f"MC_{_lim}_INT_LIM"] = (0.0, 5.0, False)

#: names whose change the fc applies while flying (the others need a restart)
LIVE = frozenset(n for n in RANGES if not n.startswith("IMU_") and n not in ("MPC_USE_HTE", "MC_AIRMODE"))


def px4_table(p: FcParams) -> dict[str, Px4Param]:
    """Every parameter the fc has, by PX4 name, in `rig params` order."""
    out = {}
    for name, (value, what) in px4_params(p).items():
        lo, hi, is_int = RANGES[name]
        out[name] = Px4Param(name, float(value), INT32 if is_int else REAL32, lo, hi, what)
    return out


def check_value(p: FcParams, name: str, value: float) -> str:
    """"" if `value` may be set for `name`, else why not (one phrase)."""
    if name not in RANGES:
        return f"unknown parameter {name}"
    lo, hi, is_int = RANGES[name]
    if not math.isfinite(value):
        return f"{name} = {value}: not a finite number"
    if is_int and value != round(value):
        return f"{name} = {value:g}: an integer parameter"
    if not lo <= value <= hi:
        if lo == hi:
            return f"{name} = {value:g}: this fc supports only {lo:g}"
        return f"{name} = {value:g} is out of range [{lo:g}, {hi:g}]"
    return ""


def _axis(name: str) -> int:
    for i, key in enumerate(("ROLL", "PITCH", "YAW")):
        if name.startswith(f"MC_{key}RATE"):
            return i
    return {"MC_RR_INT_LIM": 0, "MC_PR_INT_LIM": 1, "MC_YR_INT_LIM": 2}[name]


def _with(t: tuple[float, float, float], i: int, v: float) -> tuple[float, float, float]:
    out = list(t)
    out[i] = float(v)
    return (out[0], out[1], out[2])


_SCALAR = {
    "MPC_XY_P": "xy_p", "MPC_Z_P": "z_p", "MPC_XY_VEL_P_ACC": "xy_vel_p", "MPC_XY_VEL_I_ACC": "xy_vel_i",
    "MPC_XY_VEL_D_ACC": "xy_vel_d", "MPC_Z_VEL_P_ACC": "z_vel_p", "MPC_Z_VEL_I_ACC": "z_vel_i",
    "MPC_Z_VEL_D_ACC": "z_vel_d", "MPC_VELD_LP": "veld_lp_hz", "MPC_XY_VEL_MAX": "xy_vel_max",
    "MPC_Z_VEL_MAX_UP": "z_vel_max_up", "MPC_Z_VEL_MAX_DN": "z_vel_max_dn",
    "MPC_ACC_HOR_MAX": "acc_hor_max", "MPC_THR_HOVER": "hover_thrust", "MPC_THR_MIN": "thr_min",
    "MPC_THR_MAX": "thr_max", "MPC_THR_XY_MARG": "thr_xy_marg", "MC_ROLL_P": "roll_p",
    "MC_PITCH_P": "pitch_p", "MC_YAW_P": "yaw_p", "MC_YAW_WEIGHT": "yaw_weight",
    "IMU_GYRO_CUTOFF": "gyro_lp_hz", "IMU_DGYRO_CUTOFF": "dgyro_lp_hz", "IMU_GYRO_RATEMAX": "rate_loop_hz",
    "COM_OF_LOSS_T": "of_loss_t_s",
}
_DEG = {"MPC_TILTMAX_AIR": "tilt_max_rad", "MC_ROLLRATE_MAX": "rollrate_max_rad",
        "MC_PITCHRATE_MAX": "pitchrate_max_rad", "MC_YAWRATE_MAX": "yawrate_max_rad"}


def set_px4(p: FcParams, name: str, value: float) -> None:
    """Set one parameter by PX4 name on `p` (in place); ValueError(`check_value`'s reason)."""
    value = float(value)
    why = check_value(p, name, value)
    if why:
        raise ValueError(why)
    if name in _SCALAR:
        setattr(p, _SCALAR[name], value)
    elif name in _DEG:
        setattr(p, _DEG[name], math.radians(value))
    elif name in ("MPC_USE_HTE", "MC_AIRMODE"):
        pass  # only the value the fc has (checked above)
    elif name.endswith("_INT_LIM"):
        i = _axis(name)
        # shown as the limit x K (airframe.px4_params): the rig's limit acts before the scale
        p.rate_int_lim = _with(p.rate_int_lim, i, value / p.torque_scale[i])
    else:
        i = _axis(name)
        field = {"P": "rate_p", "I": "rate_i", "D": "rate_d", "K": "torque_scale"}[name[-1]]
        if field == "torque_scale":
            lim = p.rate_int_lim[i] * p.torque_scale[i]  # keep MC_xR_INT_LIM as shown
            p.torque_scale = _with(p.torque_scale, i, value)
            p.rate_int_lim = _with(p.rate_int_lim, i, lim / value)
        else:
            setattr(p, field, _with(getattr(p, field), i, value))


def refresh(fc: Any) -> None:
    """Make a FlightController fly its (changed) `fc.params`: the gains and limits its stages
    copied when they were built. Filter states and integrators are kept, as on PX4."""
    p = fc.params
    vp = fc.pos_ctl.vel_pid
    vp.kp = (p.xy_vel_p, p.xy_vel_p, p.z_vel_p)
    vp.ki = (p.xy_vel_i, p.xy_vel_i, p.z_vel_i)
    vp.kd = (p.xy_vel_d, p.xy_vel_d, p.z_vel_d)
    fc.att_p.limits = (p.rollrate_max_rad, p.pitchrate_max_rad, p.yawrate_max_rad)
    rp = fc.rate_pid
    rp.kp, rp.ki, rp.kd, rp.lim = tuple(p.rate_p), tuple(p.rate_i), tuple(p.rate_d), tuple(p.rate_int_lim)
    fc._ts = tuple(float(s) for s in p.torque_scale)
    fc._yaw_w = min(max(p.yaw_weight, 0.0), 1.0)


__all__ = ["INT32", "LIVE", "RANGES", "REAL32", "Px4Param", "check_value", "px4_table", "refresh", "set_px4"]
