"""Flight-controller parameters (PX4 names and defaults) and their fit to a vehicle.

    params = FcParams.for_vehicle(hover_thrust=0.236, inertia=(9.305e-4, 1.326e-3, 1.95e-3),
                                  arm_length_m=0.11, thrust_max_n=6.85, k_yaw_m=0.016)

Normalized torque and ``torque_scale``
--------------------------------------
PX4's rate controller outputs a normalized torque ``u`` in [-1, 1] per axis; PX4's control
allocator (pseudo-inverse, ``normalize_rpy``) maps it onto the motors. For a quad X that
normalization gives a per-motor change of ``+-u/sqrt(2)`` for roll and pitch and ``+-u`` for
yaw (``mix_quad_x`` in mixer.py does exactly that), so ``u = 1`` is a body torque of

    roll/pitch: tau = 2 * L * T_max            (L arm length, T_max thrust per rotor)
    yaw:        tau = 4 * k_yaw * T_max

and an angular acceleration ``alpha_unit = tau / I`` per unit of ``u``. PX4's default rate
gains (MC_ROLLRATE_P 0.15 ...) are tuned for the airframe they ship with, i.e. for a certain
``alpha_unit``; the rate-loop crossover is roughly ``K_P * alpha_unit`` (rad/s). On a small
vehicle such as the honeybee ``alpha_unit`` is ~8x larger than on PX4's x500 reference and
the unscaled defaults would put the roll-rate crossover at ~240 rad/s, far beyond the 15 ms
motor lag (67 rad/s): unstable. ``FcParams.for_vehicle`` therefore keeps the PX4 gains as
they are and sets ``torque_scale = alpha_ref / alpha_unit`` per axis; the rate-PID output is
multiplied by it before the mixer (equivalent to scaling P, I, D and the integrator limit by
the same factor). ``alpha_ref`` is chosen so the PX4 defaults give the loop PX4 intends:

    roll/pitch: alpha_ref = 200 rad/s^2 per unit (PX4 x500: 2*0.246 m*8.55 N/0.0217 kg m^2
                = 194); rate-P crossover 0.15*200 = 30 rad/s = 7.5x MC_ROLL_P.
    yaw:        alpha_ref = 100 rad/s^2 per unit; yaw-rate crossover 0.2*100 = 20 rad/s,
                ~7x MC_YAW_P. (The x500 figure, ~14, gives a 2.7 rad/s yaw-rate loop,
                slower than its own yaw attitude P of 2.8: badly damped; we do not copy it.)

Honeybee: torque_scale = (0.123, 0.176, 0.445).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

G = 9.81  # m/s^2, the rig's gravity (same value as rig.physics.vehicles.GRAVITY_MPS2)
NAN = float("nan")

# Changes whenever the fc's closed-loop behaviour changes: models identified from flights of an
# older fc are not reused (rig/control/mpc_companion.py keys its model cache on it).
FC_BEHAVIOUR = "px4-main-2026-validity-allocator-filters"

# Reference angular acceleration per unit normalized torque (see module docstring).
ALPHA_REF_RP = 200.0  # rad/s^2, roll and pitch (PX4 x500 ~194)
ALPHA_REF_YAW = 100.0  # rad/s^2, yaw



@dataclass
class FcParams:
    """Flight-controller parameters; PX4 names in the comments, PX4 defaults as values."""

    # velocity PID (acceleration out)
    xy_vel_p: float = 1.8  # MPC_XY_VEL_P_ACC, 1/s
    xy_vel_i: float = 0.4  # MPC_XY_VEL_I_ACC, 1/s^2
    xy_vel_d: float = 0.2  # MPC_XY_VEL_D_ACC, -
    z_vel_p: float = 4.0  # MPC_Z_VEL_P_ACC
    z_vel_i: float = 2.0  # MPC_Z_VEL_I_ACC
    z_vel_d: float = 0.0  # MPC_Z_VEL_D_ACC
    veld_lp_hz: float = 5.0  # MPC_VELD_LP, low-pass on the velocity derivative (D term)
    # position P
    xy_p: float = 0.95  # MPC_XY_P, 1/s
    z_p: float = 1.0  # MPC_Z_P, 1/s
    # thrust / tilt
    tilt_max_rad: float = math.radians(45.0)  # MPC_TILTMAX_AIR
    thr_min: float = 0.12  # MPC_THR_MIN
    thr_max: float = 1.0  # MPC_THR_MAX
    thr_xy_marg: float = 0.3  # MPC_THR_XY_MARG, horizontal thrust kept when vertical saturates
    hover_thrust: float = 0.5  # MPC_THR_HOVER (set from the vehicle: for_vehicle)
    # limits
    xy_vel_max: float = 12.0  # MPC_XY_VEL_MAX, m/s
    z_vel_max_up: float = 3.0  # MPC_Z_VEL_MAX_UP, m/s
    z_vel_max_dn: float = 1.5  # MPC_Z_VEL_MAX_DN, m/s
    acc_hor_max: float = 5.0  # MPC_ACC_HOR_MAX, m/s^2 (not applied to offboard setpoints, as PX4)
    # attitude P
    roll_p: float = 4.0  # MC_ROLL_P, 1/s
    pitch_p: float = 4.0  # MC_PITCH_P
    yaw_p: float = 2.8  # MC_YAW_P
    yaw_weight: float = 0.4  # MC_YAW_WEIGHT
    rollrate_max_rad: float = math.radians(220.0)  # MC_ROLLRATE_MAX
    pitchrate_max_rad: float = math.radians(220.0)  # MC_PITCHRATE_MAX
    yawrate_max_rad: float = math.radians(200.0)  # MC_YAWRATE_MAX
    # rate PID (normalized torque out)
    rate_p: tuple[float, float, float] = (0.15, 0.15, 0.2)  # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    rate_i: tuple[float, float, float] = (0.2, 0.2, 0.1)  # MC_*RATE_I
    rate_d: tuple[float, float, float] = (0.003, 0.003, 0.0)  # MC_*RATE_D
    rate_int_lim: tuple[float, float, float] = (0.3, 0.3, 0.3)  # MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM
    gyro_lp_hz: float = 40.0  # IMU_GYRO_CUTOFF, 2nd-order low-pass on the rates the loop sees
    dgyro_lp_hz: float = 20.0  # IMU_DGYRO_CUTOFF, 2nd-order low-pass on the angular acceleration (D term)
    rate_loop_hz: float = 250.0  # the rate loop's sample rate (each state sample), for the filters
    # normalized torque -> this vehicle (see module docstring); 1.0 = PX4 reference airframe
    torque_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    # offboard
    of_loss_t_s: float = 1.0  # COM_OF_LOSS_T
    stream_window_s: float = 0.5  # offboard needs >= stream_min_count setpoints in this window
    stream_min_count: int = 2
    reject_report_s: float = 1.0  # at most one "setpoint_rejected" event per this period
    # loop timing
    velocity_dt_s: float = 0.02  # position/velocity loop period (50 Hz, as in the thesis seed)

    @classmethod
    def for_vehicle(
        cls,
        hover_thrust: float,
        inertia: Sequence[float] | np.ndarray,
        arm_length_m: float,
        thrust_max_n: float,
        k_yaw_m: float = 0.016,
        **overrides: object,
    ) -> FcParams:
        """PX4 defaults with ``hover_thrust`` and ``torque_scale`` fitted to a quad-X vehicle.

        ``inertia``: the diagonal (3,) or a 3x3 matrix (kg m^2, FRD). ``torque_scale`` per
        axis = alpha_ref / alpha_unit with alpha_unit = (2 L T_max / Ixx, 2 L T_max / Iyy,
        4 k_yaw T_max / Izz), see the module docstring. Other fields via ``overrides``.
        """
        inert = np.asarray(inertia, dtype=float)
        if inert.shape == (3, 3):
            inert = np.diag(inert)
        if inert.shape != (3,) or np.any(inert <= 0):
            raise ValueError("for_vehicle: inertia must be 3 positive values or a 3x3 matrix")
        if not (0.0 < hover_thrust < 1.0) or arm_length_m <= 0 or thrust_max_n <= 0 or k_yaw_m <= 0:
            raise ValueError("for_vehicle: need 0 < hover_thrust < 1 and positive arm, thrust, k_yaw")
        tau_rp = 2.0 * arm_length_m * thrust_max_n
        tau_y = 4.0 * k_yaw_m * thrust_max_n
        alpha = (tau_rp / inert[0], tau_rp / inert[1], tau_y / inert[2])
        scale = (ALPHA_REF_RP / alpha[0], ALPHA_REF_RP / alpha[1], ALPHA_REF_YAW / alpha[2])
        return cls(hover_thrust=float(hover_thrust), torque_scale=tuple(float(s) for s in scale),
                   **overrides)  # type: ignore[arg-type]  # overrides are FcParams fields, checked by the dataclass


__all__ = ["ALPHA_REF_RP", "ALPHA_REF_YAW", "FC_BEHAVIOUR", "G", "NAN", "FcParams"]
