"""PX4-like multicopter flight-controller core (pure: no Zenoh, no sleeping, no wall clock).

The cascade follows PX4 (main, 2026) where a companion computer can tell the difference, one
module per PX4 module:

    offboard.py          modes, setpoint stream, failsafe     (commander, FlightTaskOffboard)
    position_control.py  position P -> velocity PID -> acceleration -> attitude, thrust
                                                              (mc_pos_control PositionControl)
    attitude_control.py  quaternion attitude P, yaw weighted  (mc_att_control)
    rate_control.py      rate PID                             (mc_rate_control, lib/rate_control)
    filters.py           gyro and D-term low-pass             (sensors/vehicle_angular_velocity)
    mixer.py             quad-X allocation and desaturation   (control_allocator)
    params.py            FcParams: PX4 names and defaults, the fit to a vehicle
    flight_controller.py FlightController: the composer

Everything is driven by caller-supplied time in integer nanoseconds (sim time). Frames and
motor order follow ``docs/conventions.md``: world NED, body FRD, quaternions w-first and
body -> world (rig/geometry.py), motors 1 FR (CCW), 2 RL (CCW), 3 FL (CW), 4 RR (CW).

Usage::

    params = FcParams.for_vehicle(hover_thrust=0.236, inertia=(9.305e-4, 1.326e-3, 1.95e-3),
                                  arm_length_m=0.11, thrust_max_n=6.85, k_yaw_m=0.016)
    fc = FlightController(params, initial_pos_ned=(0, 0, -2))
    fc.submit_setpoint(t_ns, Setpoint.accel(1.0, 0.0, z=-2.0))   # North acc, East 0, altitude 2 m
    motors = fc.update(t_ns, Estimate(pos, vel, quat, omega))           # at every state sample
"""

from rig.control.px4.attitude_control import AttitudeP
from rig.control.px4.filters import AngularVelocityFilter, LowPassFilter2p
from rig.control.px4.flight_controller import Estimate, FcSnapshot, FlightController
from rig.control.px4.mixer import MIX_PITCH, MIX_ROLL, MIX_YAW, MixResult, mix_quad_x, mix_quad_x_detail
from rig.control.px4.offboard import FAILSAFE_SETPOINT, FcEvent, Mode, Offboard, Setpoint, validity
from rig.control.px4.params import ALPHA_REF_RP, ALPHA_REF_YAW, FC_BEHAVIOUR, NAN, FcParams, G
from rig.control.px4.position_control import (
                                              PositionControl,
                                              ThrustAttitude,
                                              VelocityPid,
                                              VelSaturation,
                                              accel_to_attitude,
                                              clamp_velocity_sp,
                                              position_p,
)
from rig.control.px4.rate_control import RatePid
from rig.geometry import yaw_from_quat

__all__ = [
    "ALPHA_REF_RP", "ALPHA_REF_YAW", "AngularVelocityFilter", "FC_BEHAVIOUR", "AttitudeP", "FAILSAFE_SETPOINT",
    "LowPassFilter2p", "Estimate", "FcEvent", "FcParams", "FcSnapshot",
    "FlightController", "G", "MIX_PITCH", "MIX_ROLL", "MIX_YAW", "MixResult", "Mode", "NAN", "Offboard",
    "PositionControl", "RatePid", "Setpoint", "ThrustAttitude", "VelSaturation", "VelocityPid",
    "accel_to_attitude", "clamp_velocity_sp", "mix_quad_x", "mix_quad_x_detail", "position_p",
    "validity", "yaw_from_quat",
]
