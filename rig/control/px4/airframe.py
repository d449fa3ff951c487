"""A vehicle's fc parameters by PX4 name, as a PX4 airframe file would set them.

    params = vehicle_params(VEHICLES["honeybee"], Payload("single", 0.2, 0.5))
    print(airframe_text("honeybee", params))     # `rig params honeybee`

``torque_scale`` has no PX4 parameter of its own: it multiplies the rate controller's P, I and
D (and, here, the integrator's contribution), which is what PX4's MC_ROLLRATE_K /
MC_PITCHRATE_K / MC_YAWRATE_K do, so it is shown as those. The rig's integrator limit acts on
the integrator before the scale, so its PX4 equivalent MC_RR_INT_LIM is 0.3 x the scale.
"""

from __future__ import annotations

import math
from typing import Any

from rig.control.px4.params import ALPHA_REF_RP, ALPHA_REF_YAW, FcParams
from rig.physics.vehicles import Payload, Vehicle, hover_thrust


def vehicle_params(vehicle: Vehicle, payload: Payload, **overrides: Any) -> FcParams:
    """PX4 defaults fitted to a vehicle carrying a payload (hover thrust, torque scale)."""
    return FcParams.for_vehicle(hover_thrust(vehicle, payload), vehicle.inertia_kgm2, vehicle.arm_length_m,
                                vehicle.thrust_max_n, vehicle.k_yaw_m, **overrides)


def px4_params(p: FcParams) -> dict[str, tuple[float, str]]:
    """PX4 parameter name -> (value in PX4's units, what it is here). Every entry is a value
    the rig's fc flies with."""
    d = math.degrees
    ts = p.torque_scale
    out: dict[str, tuple[float, str]] = {
        "MPC_XY_P": (p.xy_p, "position P, horizontal (1/s)"),
        "MPC_Z_P": (p.z_p, "position P, vertical (1/s)"),
        "MPC_XY_VEL_P_ACC": (p.xy_vel_p, "velocity P, horizontal (1/s)"),
        "MPC_XY_VEL_I_ACC": (p.xy_vel_i, "velocity I, horizontal (1/s^2)"),
        "MPC_XY_VEL_D_ACC": (p.xy_vel_d, "velocity D, horizontal"),
        "MPC_Z_VEL_P_ACC": (p.z_vel_p, "velocity P, vertical (1/s)"),
        "MPC_Z_VEL_I_ACC": (p.z_vel_i, "velocity I, vertical (1/s^2)"),
        "MPC_Z_VEL_D_ACC": (p.z_vel_d, "velocity D, vertical"),
        "MPC_VELD_LP": (p.veld_lp_hz, "velocity-derivative low-pass (Hz, 1st order)"),
        "MPC_XY_VEL_MAX": (p.xy_vel_max, "horizontal velocity limit (m/s)"),
        "MPC_Z_VEL_MAX_UP": (p.z_vel_max_up, "climb rate limit (m/s)"),
        "MPC_Z_VEL_MAX_DN": (p.z_vel_max_dn, "descent rate limit (m/s)"),
        "MPC_ACC_HOR_MAX": (p.acc_hor_max, "not applied to offboard setpoints (m/s^2)"),
        "MPC_TILTMAX_AIR": (d(p.tilt_max_rad), "tilt limit (deg)"),
        "MPC_THR_HOVER": (p.hover_thrust, "hover thrust of this vehicle and payload"),
        "MPC_USE_HTE": (0, "hover-thrust estimator off: MPC_THR_HOVER is exact here"),
        "MPC_THR_MIN": (p.thr_min, "collective thrust minimum"),
        "MPC_THR_MAX": (p.thr_max, "collective thrust maximum"),
        "MPC_THR_XY_MARG": (p.thr_xy_marg, "horizontal thrust margin kept at full vertical thrust"),
        "MC_ROLL_P": (p.roll_p, "attitude P, roll (1/s)"),
        "MC_PITCH_P": (p.pitch_p, "attitude P, pitch (1/s)"),
        "MC_YAW_P": (p.yaw_p, "attitude P, yaw (1/s)"),
        "MC_YAW_WEIGHT": (p.yaw_weight, "yaw weight in the attitude error"),
        "MC_ROLLRATE_MAX": (d(p.rollrate_max_rad), "roll rate limit (deg/s)"),
        "MC_PITCHRATE_MAX": (d(p.pitchrate_max_rad), "pitch rate limit (deg/s)"),
        "MC_YAWRATE_MAX": (d(p.yawrate_max_rad), "yaw rate limit (deg/s)"),
    }
    for i, (ax, lim) in enumerate((("ROLL", "RR"), ("PITCH", "PR"), ("YAW", "YR"))):
        out[f"MC_{ax}RATE_P"] = (p.rate_p[i], "rate P (PX4 default)")
        out[f"MC_{ax}RATE_I"] = (p.rate_i[i], "rate I (PX4 default)")
        out[f"MC_{ax}RATE_D"] = (p.rate_d[i], "rate D (PX4 default)")
        out[f"MC_{ax}RATE_K"] = (ts[i], "rate gain: torque_scale of this airframe")
        out[f"MC_{lim}_INT_LIM"] = (p.rate_int_lim[i] * ts[i], f"rate integrator limit ({p.rate_int_lim[i]:g} x K)")
    out.update({
        "MC_AIRMODE": (0, "allocator: sequential desaturation, airmode off"),
        "IMU_GYRO_CUTOFF": (p.gyro_lp_hz, "gyro low-pass (Hz, 2nd order)"),
        "IMU_DGYRO_CUTOFF": (p.dgyro_lp_hz, "D-term low-pass (Hz, 2nd order)"),
        "IMU_GYRO_RATEMAX": (p.rate_loop_hz, "rate loop: every state sample (Hz)"),
        "COM_OF_LOSS_T": (p.of_loss_t_s, "offboard loss timeout (s)"),
    })
    return out


def airframe_text(name: str, p: FcParams, vehicle: Vehicle | None = None) -> str:
    """The parameters as lines of a PX4 airframe file (``param set-default NAME VALUE``)."""
    lines = [f"# {name}: the rig's fc parameters by PX4 name (rig/control/px4/airframe.py)"]
    if vehicle is not None:
        tau_rp = 2.0 * vehicle.arm_length_m * vehicle.thrust_max_n
        alpha = (tau_rp / vehicle.inertia_kgm2[0], tau_rp / vehicle.inertia_kgm2[1],
                 4.0 * vehicle.k_yaw_m * vehicle.thrust_max_n / vehicle.inertia_kgm2[2])
        lines.append(f"# angular acceleration per unit torque command: roll {alpha[0]:.0f}, pitch "
                     f"{alpha[1]:.0f}, yaw {alpha[2]:.0f} rad/s^2; MC_*RATE_K = reference "
                     f"({ALPHA_REF_RP:g}, {ALPHA_REF_RP:g}, {ALPHA_REF_YAW:g}) / that")
    lines.append(f"# velocity loop {1.0 / p.velocity_dt_s:g} Hz (PX4: every local-position update)")
    for k, (v, what) in px4_params(p).items():
        val = f"{v:.6g}" if isinstance(v, float) else str(v)
        lines.append(f"param set-default {k:<18} {val:<10} # {what}")
    return "\n".join(lines)


__all__ = ["airframe_text", "px4_params", "vehicle_params"]
