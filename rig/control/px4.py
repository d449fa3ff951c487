"""PX4-like multicopter flight-controller core (pure: no Zenoh, no sleeping, no wall clock).

The cascade follows PX4 (main, 2026) where a companion computer can tell the difference:

    position P  ->  velocity PID  ->  acceleration -> (attitude, collective thrust)
                ->  attitude P (quaternion, yaw weighted)  ->  rate PID  ->  quad-X mixer

Everything is driven by caller-supplied time in integer nanoseconds (sim time). Frames and
motor order follow ``docs/conventions.md``: world NED, body FRD, quaternions w-first and
body -> world, motors 1 FR (CCW), 2 RL (CCW), 3 FL (CW), 4 RR (CW).

Usage::

    params = FcParams.for_vehicle(hover_thrust=0.236, inertia=(9.305e-4, 1.326e-3, 1.95e-3),
                                  arm_length_m=0.11, thrust_max_n=6.85, k_yaw_m=0.016)
    fc = FlightController(params, initial_pos_ned=(0, 0, -2))
    fc.submit_setpoint(t_ns, Setpoint(acceleration=(1.0, nan, nan)))   # from the companion
    motors = fc.update(t_ns, Estimate(pos, vel, quat, omega))           # at every state sample

Normalized torque and ``torque_scale``
--------------------------------------
PX4's rate controller outputs a normalized torque ``u`` in [-1, 1] per axis; PX4's control
allocator (pseudo-inverse, ``normalize_rpy``) maps it onto the motors. For a quad X that
normalization gives a per-motor change of ``+-u/sqrt(2)`` for roll and pitch and ``+-u`` for
yaw (``mix_quad_x`` below does exactly that), so ``u = 1`` is a body torque of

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

import enum
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

G = 9.81  # m/s^2, the rig's gravity (same value as rig.physics.vehicles.GRAVITY_MPS2)
NAN = float("nan")
_INV_SQRT2 = 1.0 / math.sqrt(2.0)

# Reference angular acceleration per unit normalized torque (see module docstring).
ALPHA_REF_RP = 200.0  # rad/s^2, roll and pitch (PX4 x500 ~194)
ALPHA_REF_YAW = 100.0  # rad/s^2, yaw


# --------------------------------------------------------------------------- parameters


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
    hover_thrust: float = 0.5  # MPC_THR_HOVER (set from the vehicle: for_vehicle)
    # limits
    xy_vel_max: float = 12.0  # MPC_XY_VEL_MAX, m/s
    z_vel_max_up: float = 3.0  # MPC_Z_VEL_MAX_UP, m/s
    z_vel_max_dn: float = 1.5  # MPC_Z_VEL_MAX_DN, m/s
    acc_hor_max: float = 5.0  # MPC_ACC_HOR_MAX, m/s^2 (offboard: only used for rejection)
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
    dgyro_lp_hz: float = 30.0  # IMU_DGYRO_CUTOFF, low-pass on the angular acceleration (D term)
    # normalized torque -> this vehicle (see module docstring); 1.0 = PX4 reference airframe
    torque_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    # offboard
    of_loss_t_s: float = 1.0  # COM_OF_LOSS_T
    invalid_sp_hold_s: float = 0.2  # last valid setpoint replaces an invalid one this long
    stream_window_s: float = 0.5  # offboard needs >= stream_min_count valid setpoints in this window
    stream_min_count: int = 2
    reject_report_s: float = 1.0  # at most one "setpoint_rejected" event per this period
    # loop timing
    velocity_dt_s: float = 0.02  # position/velocity loop period (50 Hz, as in the thesis seed)

    @property
    def acc_reject_max(self) -> float:
        """A setpoint component |a_i| above this (m/s^2) is garbage and rejected: 2*MPC_ACC_HOR_MAX."""
        return 2.0 * self.acc_hor_max

    @classmethod
    def for_vehicle(
        cls,
        hover_thrust: float,
        inertia: Sequence[float] | np.ndarray,
        arm_length_m: float,
        thrust_max_n: float,
        k_yaw_m: float = 0.016,
        **overrides: object,
    ) -> "FcParams":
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
                   **overrides)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- small math


def _lp_alpha(dt: float, cutoff_hz: float) -> float:
    """First-order low-pass blend factor for a step dt; 1.0 (no filtering) if cutoff <= 0."""
    if cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


def _qmul(a: tuple[float, float, float, float],
          b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _qnorm(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if n < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _dcm_z(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Third column of R(q): the body z axis (FRD down) expressed in the world frame."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z)


def _q_from_two_vectors(src: tuple[float, float, float],
                        dst: tuple[float, float, float]) -> tuple[float, float, float, float]:
    """Shortest rotation taking src to dst (PX4 matrix::Quaternion(src, dst))."""
    cx = src[1] * dst[2] - src[2] * dst[1]
    cy = src[2] * dst[0] - src[0] * dst[2]
    cz = src[0] * dst[1] - src[1] * dst[0]
    dt = src[0] * dst[0] + src[1] * dst[1] + src[2] * dst[2]
    if math.sqrt(cx * cx + cy * cy + cz * cz) < 1e-5 and dt < 0.0:
        ax_, ay_, az_ = abs(src[0]), abs(src[1]), abs(src[2])
        if ax_ < ay_:
            v = (1.0, 0.0, 0.0) if ax_ < az_ else (0.0, 0.0, 1.0)
        else:
            v = (0.0, 1.0, 0.0) if ay_ < az_ else (0.0, 0.0, 1.0)
        cx = src[1] * v[2] - src[2] * v[1]
        cy = src[2] * v[0] - src[0] * v[2]
        cz = src[0] * v[1] - src[1] * v[0]
        w = 0.0
    else:
        w = dt + math.sqrt((src[0] ** 2 + src[1] ** 2 + src[2] ** 2) * (dst[0] ** 2 + dst[1] ** 2 + dst[2] ** 2))
    return _qnorm((w, cx, cy, cz))


def _q_from_dcm(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float,
                r20: float, r21: float, r22: float) -> tuple[float, float, float, float]:
    """Rotation matrix (rows) -> w-first unit quaternion (Shepperd's method)."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2.0
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2.0
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11) * 2.0
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return _qnorm(q)


def yaw_from_quat(q: Sequence[float]) -> float:
    """ZYX yaw (rad) of a w-first body->world quaternion."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


# --------------------------------------------------------------------------- velocity / position


@dataclass
class VelSaturation:
    """What the thrust map did to the last acceleration setpoint (feeds velocity anti-windup).

    ``thrust_at_min`` / ``thrust_at_max``: collective clamped at MPC_THR_MIN / MPC_THR_MAX (or
    the horizontal thrust was cut). ``acc_sp_xy``: the horizontal acceleration requested,
    ``acc_produced_xy``: what the limited thrust vector produces (PX4's acc_sp_xy_produced).
    """

    thrust_at_min: bool = False
    thrust_at_max: bool = False
    acc_sp_xy: tuple[float, float] = (0.0, 0.0)
    acc_produced_xy: tuple[float, float] = (0.0, 0.0)


def clamp_velocity_sp(vel_sp: Sequence[float], params: FcParams) -> tuple[float, float, float]:
    """Velocity setpoint limited like PX4: |v_xy| <= MPC_XY_VEL_MAX (norm, direction kept),
    -MPC_Z_VEL_MAX_UP <= v_z <= MPC_Z_VEL_MAX_DN (NED: negative is up). NaN entries stay NaN."""
    vx, vy, vz = float(vel_sp[0]), float(vel_sp[1]), float(vel_sp[2])
    if vx == vx and vy == vy:
        n = math.hypot(vx, vy)
        if n > params.xy_vel_max:
            vx, vy = vx * params.xy_vel_max / n, vy * params.xy_vel_max / n
    else:
        lim = params.xy_vel_max
        vx = min(max(vx, -lim), lim) if vx == vx else vx
        vy = min(max(vy, -lim), lim) if vy == vy else vy
    if vz == vz:
        vz = min(max(vz, -params.z_vel_max_up), params.z_vel_max_dn)
    return (vx, vy, vz)


def position_p(pos_sp: Sequence[float], pos: Sequence[float], params: FcParams) -> tuple[float, float, float]:
    """Position hold P: vel_sp = K_p (pos_sp - pos), K_p = (MPC_XY_P, MPC_XY_P, MPC_Z_P),
    then limited by ``clamp_velocity_sp``."""
    return clamp_velocity_sp((params.xy_p * (float(pos_sp[0]) - float(pos[0])),
                              params.xy_p * (float(pos_sp[1]) - float(pos[1])),
                              params.z_p * (float(pos_sp[2]) - float(pos[2]))), params)


class VelocityPid:
    """PX4 velocity PID: acc_sp = Kp e + I - Kd dv/dt + acc_ff (NED, m/s^2).

    * e = vel_sp - vel with vel_sp limited (``clamp_velocity_sp``).
    * D acts on the measured velocity's derivative, low-passed at MPC_VELD_LP, so a setpoint
      step produces no D kick.
    * Integrator (PX4 PositionControl::_velocityControl), using ``sat`` = the thrust map's
      result for the previous output (one velocity period late, 20 ms):
        - vertical: frozen while the thrust is at MPC_THR_MIN and e_z >= 0 (wants less
          thrust) or at MPC_THR_MAX and e_z <= 0; clamped to +-g.
        - horizontal, tracking anti-windup: e_xy -= (2/Kp_xy) (a_sp_xy - a_limited_xy) where
          a_limited_xy is the produced acceleration if it is smaller than the request.
        - I += Ki e dt.
    * ``mask``: axes the PID controls this call; other axes output NaN and their integrator
      is frozen (their D filter keeps running so a hand-over is smooth).
    """

    def __init__(self, params: FcParams) -> None:
        self.p = params
        self.kp = (params.xy_vel_p, params.xy_vel_p, params.z_vel_p)
        self.ki = (params.xy_vel_i, params.xy_vel_i, params.z_vel_i)
        self.kd = (params.xy_vel_d, params.xy_vel_d, params.z_vel_d)
        self.reset()

    def reset(self) -> None:
        """Integrator and derivative filter to zero."""
        self.integ = [0.0, 0.0, 0.0]
        self.vel_dot = [0.0, 0.0, 0.0]
        self._vel_prev: tuple[float, float, float] | None = None

    def update(self, dt: float, vel_sp_ned: Sequence[float], vel_ned: Sequence[float],
               acc_ff: Sequence[float] | None = None, *, sat: VelSaturation | None = None,
               mask: tuple[bool, bool, bool] = (True, True, True)) -> np.ndarray:
        """One velocity-loop step (dt s). Returns acc_sp_ned (3,); NaN on axes not in mask."""
        v = (float(vel_ned[0]), float(vel_ned[1]), float(vel_ned[2]))
        # derivative of the measurement, low-passed
        if self._vel_prev is not None and dt > 0.0:
            a = _lp_alpha(dt, self.p.veld_lp_hz)
            for i in range(3):
                raw = (v[i] - self._vel_prev[i]) / dt
                self.vel_dot[i] += a * (raw - self.vel_dot[i])
        self._vel_prev = v
        vsp = clamp_velocity_sp(vel_sp_ned, self.p)
        e = [vsp[i] - v[i] if mask[i] else 0.0 for i in range(3)]
        out = np.empty(3)
        for i in range(3):
            if not mask[i] or e[i] != e[i]:
                out[i] = NAN
                e[i] = 0.0
                continue
            ff = 0.0
            if acc_ff is not None:
                f = float(acc_ff[i])
                ff = f if f == f else 0.0
            out[i] = self.kp[i] * e[i] + self.integ[i] - self.kd[i] * self.vel_dot[i] + ff
        if sat is not None:
            if (sat.thrust_at_min and e[2] >= 0.0) or (sat.thrust_at_max and e[2] <= 0.0):
                e[2] = 0.0
            ax, ay = sat.acc_sp_xy
            px, py = sat.acc_produced_xy
            if ax * ax + ay * ay > px * px + py * py:
                lx, ly = px, py
            else:
                lx, ly = ax, ay
            arw = 2.0 / self.kp[0]
            if mask[0]:
                e[0] -= arw * (ax - lx)
            if mask[1]:
                e[1] -= arw * (ay - ly)
        for i in range(3):
            if mask[i]:
                self.integ[i] += self.ki[i] * e[i] * dt
        self.integ[2] = max(-G, min(G, self.integ[2]))
        return out


# --------------------------------------------------------------------------- thrust / attitude sp


@dataclass
class ThrustAttitude:
    """Result of ``accel_to_attitude``.

    q_sp: (4,) w-first body->world attitude setpoint; thrust: collective, normalized (motor
    command units, hover = hover_thrust); tilt_rad: angle between body z and world down;
    saturated: any limit hit (tilt, thrust min/max); sat: details for velocity anti-windup;
    acc_produced: (3,) NED acceleration the limited thrust vector produces under the
    hover-thrust model (horizontal: thr_xy g / hover, PX4's acc_sp_xy_produced).
    """

    q_sp: np.ndarray
    thrust: float
    tilt_rad: float
    saturated: bool
    tilt_limited: bool
    sat: VelSaturation
    acc_produced: np.ndarray


def accel_to_attitude(acc_sp_ned: Sequence[float], yaw_sp: float, params: FcParams) -> ThrustAttitude:
    """PX4 PositionControl::_accelerationControl + thrust saturation + bodyzToAttitude.

    body_z = normalize(-ax, -ay, g) (horizontal and vertical decoupled, MPC_ACC_DECOUPLE),
    tilt limited to MPC_TILTMAX_AIR; vertical thrust from "hover thrust makes 1 g":
    thr_z = az hover / g - hover (NED, negative = up), collective = thr_z / cos(tilt),
    at least MPC_THR_MIN; then |thr_z| <= MPC_THR_MAX and the horizontal part cut to what
    is left (vertical has priority). So at acc = 0 the thrust is hover, level; for az = -g/2
    it is 1.5 hover. NaN components count as 0.
    """
    ax, ay, az = (float(acc_sp_ned[0]), float(acc_sp_ned[1]), float(acc_sp_ned[2]))
    ax = ax if ax == ax else 0.0
    ay = ay if ay == ay else 0.0
    az = az if az == az else 0.0
    hover = params.hover_thrust
    # body z (down) direction, tilt limited about world down (0, 0, 1)
    n = math.sqrt(ax * ax + ay * ay + G * G)
    bx, by, bz = -ax / n, -ay / n, G / n
    angle = math.acos(max(-1.0, min(1.0, bz)))
    tilt_limited = angle > params.tilt_max_rad
    if tilt_limited:
        angle = params.tilt_max_rad
        rn = math.hypot(bx, by)
        if rn < 1e-12:
            rx, ry = 1.0, 0.0
        else:
            rx, ry = bx / rn, by / rn
        s = math.sin(angle)
        bx, by, bz = s * rx, s * ry, math.cos(angle)
    thr_ned_z = az * hover / G - hover
    collective = min(thr_ned_z / bz, -params.thr_min) if bz > 1e-6 else -params.thr_min
    at_min = bz <= 1e-6 or thr_ned_z / bz >= -params.thr_min
    tx, ty, tz = bx * collective, by * collective, bz * collective
    at_max = False
    if tz < -params.thr_max:
        tz = -params.thr_max
        at_max = True
    xy_max_sq = params.thr_max * params.thr_max - tz * tz
    xy_max = math.sqrt(xy_max_sq) if xy_max_sq > 0.0 else 0.0
    xy_n = math.hypot(tx, ty)
    if xy_n > xy_max:
        tx, ty = tx / xy_n * xy_max, ty / xy_n * xy_max
        at_max = True
    thrust = math.sqrt(tx * tx + ty * ty + tz * tz)
    # attitude from body z (= -thrust direction) and yaw (PX4 ControlMath::bodyzToAttitude)
    if thrust > 1e-9:
        zx, zy, zz = -tx / thrust, -ty / thrust, -tz / thrust
    else:
        zx, zy, zz = 0.0, 0.0, 1.0
    tilt = math.acos(max(-1.0, min(1.0, zz)))
    yaw = float(yaw_sp)
    if yaw != yaw:
        yaw = 0.0
    ycx, ycy = -math.sin(yaw), math.cos(yaw)  # desired yaw direction rotated by +90 deg
    # body_x = y_C x body_z
    xx = ycy * zz
    xy = -ycx * zz
    xz = ycx * zy - ycy * zx
    if zz < 0.0:
        xx, xy, xz = -xx, -xy, -xz
    if abs(zz) < 1e-6:
        xx, xy, xz = 0.0, 0.0, 1.0
    xn = math.sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / xn, xy / xn, xz / xn
    # body_y = body_z x body_x
    yx = zy * xz - zz * xy
    yy = zz * xx - zx * xz
    yz = zx * xy - zy * xx
    q = _q_from_dcm(xx, yx, zx, xy, yy, zy, xz, yz, zz)
    g_over_h = G / hover
    acc_prod = np.array((tx * g_over_h, ty * g_over_h, (tz + hover) * g_over_h))
    sat = VelSaturation(thrust_at_min=at_min, thrust_at_max=at_max, acc_sp_xy=(ax, ay),
                        acc_produced_xy=(acc_prod[0], acc_prod[1]))
    return ThrustAttitude(q_sp=np.array(q), thrust=thrust, tilt_rad=tilt,
                          saturated=bool(at_min or at_max or tilt_limited),
                          tilt_limited=tilt_limited, sat=sat, acc_produced=acc_prod)


# --------------------------------------------------------------------------- attitude / rate


class AttitudeP:
    """PX4 AttitudeControl: quaternion-error P with reduced attitude first, yaw weighted.

    The reduced setpoint turns the current thrust axis onto the desired one by the shortest
    rotation (roll/pitch first); the remaining yaw is blended in with MC_YAW_WEIGHT; the
    error eq = 2 imag(canonical(q^-1 q_d)) times (MC_ROLL_P, MC_PITCH_P, MC_YAW_P / w) gives
    the body rate setpoint (FRD, rad/s), limited to MC_*RATE_MAX. For small errors the
    yaw gain is effectively MC_YAW_P.
    """

    def __init__(self, params: FcParams) -> None:
        self.p = params
        self.limits = (params.rollrate_max_rad, params.pitchrate_max_rad, params.yawrate_max_rad)

    def update(self, q: Sequence[float], q_sp: Sequence[float], yaw_weight: float | None = None) -> np.ndarray:
        """Rate setpoint (3,) from attitude q and setpoint q_sp (w-first, body->world)."""
        w = self.p.yaw_weight if yaw_weight is None else float(yaw_weight)
        w = min(max(w, 0.0), 1.0)
        r = self.update_f((float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                          (float(q_sp[0]), float(q_sp[1]), float(q_sp[2]), float(q_sp[3])), w)
        return np.array(r)

    def update_f(self, q: tuple[float, float, float, float], qd: tuple[float, float, float, float],
                 w: float) -> tuple[float, float, float]:
        """Float-tuple version of ``update`` (the hot path)."""
        e_z = _dcm_z(q)
        e_z_d = _dcm_z(qd)
        qd_red = _q_from_two_vectors(e_z, e_z_d)
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = qd
        else:
            qd_red = _qmul(qd_red, q)
        qri = (qd_red[0], -qd_red[1], -qd_red[2], -qd_red[3])
        qm = _qmul(qri, qd)
        if qm[0] < 0.0:
            qm = (-qm[0], -qm[1], -qm[2], -qm[3])
        m0 = min(max(qm[0], -1.0), 1.0)
        m3 = min(max(qm[3], -1.0), 1.0)
        qd2 = _qmul(qd_red, (math.cos(w * math.acos(m0)), 0.0, 0.0, math.sin(w * math.asin(m3))))
        qe = _qmul((q[0], -q[1], -q[2], -q[3]), qd2)
        sgn = 2.0 if qe[0] >= 0.0 else -2.0
        kyaw = self.p.yaw_p / w if w > 1e-4 else self.p.yaw_p
        lr, lp, ly = self.limits
        rr = min(max(sgn * qe[1] * self.p.roll_p, -lr), lr)
        rp = min(max(sgn * qe[2] * self.p.pitch_p, -lp), lp)
        ry = min(max(sgn * qe[3] * kyaw, -ly), ly)
        return (rr, rp, ry)


class RatePid:
    """PX4 RateControl: torque = P e + I - D d(omega)/dt, normalized (PX4 units).

    D acts on the measured angular acceleration (finite difference, low-passed at
    IMU_DGYRO_CUTOFF). Integrator: I += f Ki e dt with PX4's i_factor
    f = max(0, 1 - (e/400 deg/s)^2), limited to +-MC_*_INT_LIM (0.3), and not pushed further
    into a saturation the mixer reported (``set_saturation``).
    """

    def __init__(self, params: FcParams) -> None:
        self.p = params
        self.kp = tuple(params.rate_p)
        self.ki = tuple(params.rate_i)
        self.kd = tuple(params.rate_d)
        self.lim = tuple(params.rate_int_lim)
        self.sat_pos = [False, False, False]
        self.sat_neg = [False, False, False]
        self.reset()

    def reset(self) -> None:
        """Integrator and angular-acceleration filter to zero."""
        self.integ = [0.0, 0.0, 0.0]
        self.ang_acc = [0.0, 0.0, 0.0]
        self._prev: tuple[float, float, float] | None = None

    def set_saturation(self, sat_pos: Sequence[bool], sat_neg: Sequence[bool]) -> None:
        """Mixer saturation per axis (positive / negative direction) for the next integration."""
        for i in range(3):
            self.sat_pos[i] = bool(sat_pos[i])
            self.sat_neg[i] = bool(sat_neg[i])

    def update(self, dt: float, rate_sp: Sequence[float], rate_meas: Sequence[float]) -> np.ndarray:
        """Normalized torque (3,) for body rates (FRD, rad/s)."""
        r = self.update_f(dt, (float(rate_sp[0]), float(rate_sp[1]), float(rate_sp[2])),
                          (float(rate_meas[0]), float(rate_meas[1]), float(rate_meas[2])))
        return np.array(r)

    def update_f(self, dt: float, sp: tuple[float, float, float],
                 w: tuple[float, float, float]) -> tuple[float, float, float]:
        """Float-tuple version of ``update`` (the hot path)."""
        prev = self._prev
        acc = self.ang_acc
        if prev is not None and dt > 0.0:
            a = _lp_alpha(dt, self.p.dgyro_lp_hz)
            for i in range(3):
                acc[i] += a * ((w[i] - prev[i]) / dt - acc[i])
        self._prev = w
        out = [0.0, 0.0, 0.0]
        integ = self.integ
        i400 = 1.0 / math.radians(400.0)
        for i in range(3):
            e = sp[i] - w[i]
            out[i] = self.kp[i] * e + integ[i] - self.kd[i] * acc[i]
            if self.sat_pos[i] and e > 0.0:
                e = 0.0
            if self.sat_neg[i] and e < 0.0:
                e = 0.0
            f = e * i400
            f = max(0.0, 1.0 - f * f)
            v = integ[i] + f * self.ki[i] * e * dt
            integ[i] = min(max(v, -self.lim[i]), self.lim[i])
        return (out[0], out[1], out[2])


# --------------------------------------------------------------------------- mixer

# per-motor signs, PX4 order 1 FR, 2 RL, 3 FL, 4 RR (docs/conventions.md)
MIX_ROLL = (-1.0, 1.0, 1.0, -1.0)  # roll + (right side down) from the left motors 2, 3
MIX_PITCH = (1.0, -1.0, 1.0, -1.0)  # pitch + (nose up) from the front motors 1, 3
MIX_YAW = (1.0, 1.0, -1.0, -1.0)  # yaw + (nose right) from the CCW motors 1, 2


@dataclass(slots=True)
class MixResult:
    """Mixer output: motors (4,) in [0, 1]; per-axis saturation flags (roll, pitch, yaw)
    in the positive / negative direction; the roll-pitch and yaw scale factors applied."""

    motors: np.ndarray
    sat_pos: tuple[bool, bool, bool]
    sat_neg: tuple[bool, bool, bool]
    rp_scale: float
    yaw_scale: float


def mix_quad_x_detail(thrust: float, torque: Sequence[float]) -> MixResult:
    """Quad-X mixer with PX4's normalization and thrust > roll/pitch > yaw priority.

    motor_i = T + (r_i u_roll + p_i u_pitch)/sqrt(2) + y_i u_yaw (PX4 normalize_rpy for a
    quad X). Desaturation: the collective T is kept (clipped to [0, 1]); if roll/pitch alone
    would leave [0, 1] they are scaled down together (direction kept); then yaw is reduced
    to what is left; finally the outputs are clipped to [0, 1].
    """
    t = min(max(float(thrust), 0.0), 1.0)
    ur, up, uy = float(torque[0]), float(torque[1]), float(torque[2])
    # roll/pitch part per motor (MIX_ROLL, MIX_PITCH): (d1, -d1, d2, -d2)
    d1 = (up - ur) * _INV_SQRT2
    d2 = (up + ur) * _INV_SQRT2
    dmax = max(abs(d1), abs(d2))
    head = min(t, 1.0 - t)  # room for a symmetric +-d around t
    k_rp = 1.0 if dmax <= head else head / dmax
    b1, b2, b3, b4 = t + k_rp * d1, t - k_rp * d1, t + k_rp * d2, t - k_rp * d2
    # yaw part (MIX_YAW): (+uy, +uy, -uy, -uy); largest k_y in [0, 1] that fits
    if uy > 0.0:
        room = min(1.0 - b1, 1.0 - b2, b3, b4)
    elif uy < 0.0:
        room = min(b1, b2, 1.0 - b3, 1.0 - b4)
    else:
        room = 1.0
    ay = abs(uy)
    k_y = 1.0 if ay <= room else max(0.0, room) / ay
    yk = k_y * uy
    m = np.array((b1 + yk, b2 + yk, b3 - yk, b4 - yk))
    np.clip(m, 0.0, 1.0, out=m)
    rp_sat = k_rp < 1.0 - 1e-9
    y_sat = k_y < 1.0 - 1e-9
    return MixResult(motors=m,
                     sat_pos=(rp_sat and ur > 0.0, rp_sat and up > 0.0, y_sat and uy > 0.0),
                     sat_neg=(rp_sat and ur < 0.0, rp_sat and up < 0.0, y_sat and uy < 0.0),
                     rp_scale=k_rp, yaw_scale=k_y)


def mix_quad_x(thrust: float, torque: Sequence[float]) -> np.ndarray:
    """Motor commands (4,) in [0, 1], PX4 order, from collective thrust and normalized torque
    (vehicle units, i.e. after ``torque_scale``). See ``mix_quad_x_detail``."""
    return mix_quad_x_detail(thrust, torque).motors


# --------------------------------------------------------------------------- flight controller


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
class Estimate:
    """The fc's state estimate: position and velocity NED, attitude quat (w-first,
    body->world), body rates FRD (rad/s)."""

    pos_ned: Sequence[float] | np.ndarray
    vel_ned: Sequence[float] | np.ndarray
    quat: Sequence[float] | np.ndarray
    omega_frd: Sequence[float] | np.ndarray


@dataclass
class Event:
    """Something a ground station would be told. kind: offboard_engaged, offboard_lost,
    setpoint_rejected, failsafe_hold, mode_refused, mode_changed."""

    t_ns: int
    kind: str
    detail: str


@dataclass
class FcStatus:
    """Snapshot of the fc for telemetry and records."""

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


class FlightController:
    """The whole fc core: modes, offboard rules, failsafe, cascade, mixer.

    * Starts armed, in HOLD at ``initial_pos_ned`` (yaw held at the first estimate's yaw).
    * ``submit_setpoint``: validates and stores an offboard setpoint; invalid ones are counted
      in ``rejected`` by reason and never reach the loops.
    * Offboard needs a stream: >= ``stream_min_count`` valid setpoints within
      ``stream_window_s``. With ``auto_offboard`` the fc switches to offboard as soon as such a
      stream exists (also after a failsafe, once a new stream arrives); ``request_mode(HOLD)``
      suspends that until offboard is requested again.
    * Offboard loss: no valid setpoint for COM_OF_LOSS_T -> FAILSAFE_HOLD at the current
      position. An invalid setpoint: the last valid one keeps being used; if no valid one
      arrives within ``invalid_sp_hold_s`` (0.2 s) of the first invalid one -> FAILSAFE_HOLD.
    * ``update``: attitude, rate and mixer on every call; position/velocity loop when
      ``velocity_dt_s`` has elapsed since its last run (the attitude setpoint is held between).
    """

    def __init__(self, params: FcParams | None = None,
                 initial_pos_ned: Sequence[float] = (0.0, 0.0, -2.0),
                 auto_offboard: bool = True) -> None:
        self.params = params if params is not None else FcParams()
        p = self.params
        self.auto_offboard = auto_offboard
        self.armed = True
        self.mode = Mode.HOLD
        self.failsafe = False
        self.failsafe_reason = ""
        self.rejected: dict[str, int] = {}
        self.vel_pid = VelocityPid(p)
        self.att_p = AttitudeP(p)
        self.rate_pid = RatePid(p)
        self._events: list[Event] = []
        self._hold_pos = list(_vec3(initial_pos_ned))
        self._axis_src = ["pos", "pos", "pos"]  # per axis: pos / vel / acc
        self._yaw_sp: float | None = None
        self._active_sp: tuple[tuple[float, float, float], tuple[float, float, float], float] | None = None
        self._sp_has_acc = False
        self._valid_ns: list[int] = []  # times of the most recent valid setpoints
        self._last_valid_ns: int | None = None
        self._invalid_since_ns: int | None = None
        self._failsafe_ns: int | None = None
        self._auto_suspended = False
        self._latch_hold_all = False
        self._rej_last_event_ns: int | None = None
        self._rej_suppressed = 0
        self._vel_dt_ns = int(round(p.velocity_dt_s * 1e9))
        self._last_vel_ns: int | None = None
        self._last_fast_ns: int | None = None
        self._sat = VelSaturation()
        self._q_sp = (1.0, 0.0, 0.0, 0.0)
        self._thrust = p.hover_thrust
        self._tilt = 0.0
        self._acc_sp = np.zeros(3)
        self._vel_sp = np.full(3, NAN)
        self._rate_sp = (0.0, 0.0, 0.0)
        self._torque = (0.0, 0.0, 0.0)
        self._motors = np.full(4, p.hover_thrust)
        self._ts = tuple(float(s) for s in p.torque_scale)
        self._yaw_w = min(max(p.yaw_weight, 0.0), 1.0)

    # ---------------------------------------------------------------- events / status

    def _emit(self, t_ns: int, kind: str, detail: str) -> None:
        self._events.append(Event(int(t_ns), kind, detail))

    def pop_events(self) -> list[Event]:
        """Events since the last call (oldest first)."""
        ev, self._events = self._events, []
        return ev

    @property
    def applied_acc_sp(self) -> np.ndarray:
        """(3,) NED acceleration setpoint applied at the last velocity-loop run. Horizontal:
        after tilt/thrust limiting (the request if it was producible, else what the limited
        thrust produces). Offboard acceleration: the companion's setpoint; velocity/hold: the
        velocity-PID output. The sysid input u is the North component."""
        return self._acc_sp.copy()

    def status(self) -> FcStatus:
        """A snapshot of mode, limits and setpoints (copies)."""
        t = self._last_fast_ns
        return FcStatus(mode=self.mode, armed=self.armed, failsafe=self.failsafe,
                        failsafe_reason=self.failsafe_reason, rejected=dict(self.rejected),
                        acc_sp=self._acc_sp.copy(), thrust=self._thrust, tilt_rad=self._tilt,
                        vel_sp=self._vel_sp.copy(),
                        yaw_sp=NAN if self._yaw_sp is None else self._yaw_sp,
                        q_sp=np.array(self._q_sp), rate_sp=np.array(self._rate_sp),
                        torque=np.array(self._torque), motors=self._motors.copy(),
                        offboard_stream_ok=t is not None and self._stream_ok(t))

    # ---------------------------------------------------------------- setpoints and modes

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

    def submit_setpoint(self, t_ns: int, sp: Setpoint) -> bool:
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

    def _stream_ok(self, t_ns: int) -> bool:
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
            if not self._stream_ok(t_ns):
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

    def _check_modes(self, t_ns: int) -> None:
        p = self.params
        if self.mode in _OFFBOARD:
            if self._last_valid_ns is None or t_ns - self._last_valid_ns > int(p.of_loss_t_s * 1e9):
                self._enter_failsafe(t_ns, "offboard_lost", f"no valid setpoint for {p.of_loss_t_s:g} s")
            elif (self._invalid_since_ns is not None
                  and t_ns - self._invalid_since_ns > int(p.invalid_sp_hold_s * 1e9)):
                self._enter_failsafe(t_ns, "offboard_lost",
                                     f"invalid setpoints for {p.invalid_sp_hold_s:g} s")
        elif self.auto_offboard and not self._auto_suspended and self._stream_ok(t_ns):
            self._engage_offboard(t_ns)

    # ---------------------------------------------------------------- the loops

    def _outer(self, t_ns: int, dt: float, pos: tuple[float, float, float],
               vel: tuple[float, float, float], yaw_now: float) -> None:
        p = self.params
        if self._latch_hold_all:
            self._hold_pos = list(pos)
            self._axis_src = ["pos", "pos", "pos"]
            self._latch_hold_all = False
        if self._yaw_sp is None:
            self._yaw_sp = yaw_now
        offboard = self.mode in _OFFBOARD and self._active_sp is not None
        if offboard:
            spv, spa, spyaw = self._active_sp  # type: ignore[misc]
            if spyaw == spyaw:
                self._yaw_sp = spyaw
        else:
            spv, spa = (NAN, NAN, NAN), (NAN, NAN, NAN)
        vel_sp = [NAN, NAN, NAN]
        acc_direct = [NAN, NAN, NAN]
        mask = [False, False, False]
        ff = [NAN, NAN, NAN]
        for i in range(3):
            if spv[i] == spv[i]:
                src = "vel"
                vel_sp[i] = spv[i]
                mask[i] = True
                ff[i] = spa[i]
            elif spa[i] == spa[i]:
                src = "acc"
                acc_direct[i] = spa[i]
            else:
                src = "pos"
                if self._axis_src[i] != "pos":
                    self._hold_pos[i] = pos[i]
                mask[i] = True
            self._axis_src[i] = src
        if any(self._axis_src[i] == "pos" for i in range(3)):
            pv = position_p(self._hold_pos, pos, p)
            for i in range(3):
                if self._axis_src[i] == "pos":
                    vel_sp[i] = pv[i]
        acc_pid = self.vel_pid.update(dt, vel_sp, vel, ff, sat=self._sat,
                                      mask=(mask[0], mask[1], mask[2]))
        acc = [acc_pid[i] if mask[i] else acc_direct[i] for i in range(3)]
        ta = accel_to_attitude(acc, self._yaw_sp, p)
        self._sat = ta.sat
        ax, ay = ta.sat.acc_sp_xy
        if ta.tilt_limited or ta.sat.thrust_at_max:
            px, py = ta.sat.acc_produced_xy
            if ax * ax + ay * ay > px * px + py * py:
                ax, ay = px, py  # a limit acted: report what the thrust vector produces
        self._acc_sp[0] = ax
        self._acc_sp[1] = ay
        self._acc_sp[2] = acc[2]
        self._vel_sp[:] = clamp_velocity_sp(vel_sp, p)
        self._q_sp = (float(ta.q_sp[0]), float(ta.q_sp[1]), float(ta.q_sp[2]), float(ta.q_sp[3]))
        self._thrust = ta.thrust
        self._tilt = ta.tilt_rad

    def update(self, t_ns: int, est: Estimate) -> np.ndarray:
        """One fc step at time t_ns (ns) with the current estimate; returns motors (4,) [0, 1]."""
        t_ns = int(t_ns)
        p = self.params
        self._check_modes(t_ns)
        q = est.quat
        qf = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
        lv = self._last_vel_ns
        if lv is None or t_ns - lv >= self._vel_dt_ns - self._vel_dt_ns // 20:
            dt = p.velocity_dt_s if lv is None else min(max((t_ns - lv) * 1e-9, 1e-4), 0.1)
            pe, ve = est.pos_ned, est.vel_ned
            w, x, y, z = qf
            yaw_now = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            self._outer(t_ns, dt, (float(pe[0]), float(pe[1]), float(pe[2])),
                        (float(ve[0]), float(ve[1]), float(ve[2])), yaw_now)
            self._last_vel_ns = t_ns
        lf = self._last_fast_ns
        dtf = 0.004 if lf is None else min(max((t_ns - lf) * 1e-9, 1e-5), 0.05)
        self._last_fast_ns = t_ns
        om = est.omega_frd
        rate_sp = self.att_p.update_f(qf, self._q_sp, self._yaw_w)
        torque = self.rate_pid.update_f(dtf, rate_sp, (float(om[0]), float(om[1]), float(om[2])))
        ts = self._ts
        mix = mix_quad_x_detail(self._thrust, (torque[0] * ts[0], torque[1] * ts[1], torque[2] * ts[2]))
        self.rate_pid.set_saturation(mix.sat_pos, mix.sat_neg)
        self._rate_sp = rate_sp
        self._torque = torque
        self._motors = mix.motors
        return mix.motors.copy()


__all__ = [
    "ALPHA_REF_RP", "ALPHA_REF_YAW", "AttitudeP", "Estimate", "Event", "FcParams", "FcStatus",
    "FlightController", "MixResult", "Mode", "RatePid", "Setpoint", "ThrustAttitude",
    "VelSaturation", "VelocityPid", "accel_to_attitude", "clamp_velocity_sp", "mix_quad_x",
    "mix_quad_x_detail", "position_p", "yaw_from_quat",
]
