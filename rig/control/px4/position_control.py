"""PX4's position and velocity control (mc_pos_control PositionControl), acceleration and thrust map.

    pc = PositionControl(params, initial_pos_ned=(0, 0, -2))
    pc.update(dt, pos, vel, yaw_now, setpoint, hold_all=False)   # at the velocity-loop rate
    pc.q_sp, pc.thrust                                             # -> attitude control

Per axis (PX4: NaN = not controlled at this level): a finite velocity runs the velocity PID
(with a finite acceleration as its feed-forward); an acceleration alone is flown directly;
an axis with neither is held in position at the point latched when it became uncontrolled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rig.control.px4.filters import lp_alpha
from rig.control.px4.params import NAN, FcParams, G
from rig.geometry import q_from_dcm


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
    """PX4 velocity PID: acc_sp = Kp e + I - Kd dv/dt (+ acc_ff) (NED, m/s^2).

    * D acts on the measured velocity's derivative, low-passed at MPC_VELD_LP, so a setpoint
      step produces no D kick (``update_derivative``, once per loop step).
    * ``output(e)``: Kp e + I - Kd dv/dt; NaN on axes whose error is NaN (not controlled).
    * ``integrate(dt, e, sat)`` (PX4 PositionControl::_velocityControl, after the thrust map
      of the same step, ``sat``):
        - vertical: frozen while the thrust is at MPC_THR_MIN and e_z >= 0 (wants less
          thrust) or at MPC_THR_MAX and e_z <= 0; clamped to +-g.
        - horizontal, tracking anti-windup: e_xy -= (2/Kp_xy) (a_sp_xy - a_produced_xy).
        - NaN errors count as 0; I += Ki e dt.
    * ``update``: the three in one call (velocity setpoint limited by ``clamp_velocity_sp``;
      ``mask``: axes controlled this call, the others output NaN and do not integrate).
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

    def update_derivative(self, dt: float, v: tuple[float, float, float]) -> None:
        """The measured velocity's derivative, low-passed at MPC_VELD_LP."""
        if self._vel_prev is not None and dt > 0.0:
            a = lp_alpha(dt, self.p.veld_lp_hz)
            for i in range(3):
                raw = (v[i] - self._vel_prev[i]) / dt
                self.vel_dot[i] += a * (raw - self.vel_dot[i])
        self._vel_prev = v

    def output(self, e: Sequence[float]) -> list[float]:
        """Kp e + I - Kd dv/dt per axis (NaN where e is NaN)."""
        return [self.kp[i] * e[i] + self.integ[i] - self.kd[i] * self.vel_dot[i] for i in range(3)]

    def integrate(self, dt: float, e: Sequence[float], sat: VelSaturation | None) -> None:
        """The integrator step with PX4's anti-windup (see the class docstring)."""
        e = list(e)
        if sat is not None:
            if (sat.thrust_at_min and e[2] >= 0.0) or (sat.thrust_at_max and e[2] <= 0.0):
                e[2] = 0.0
            arw = 2.0 / self.kp[0]
            e[0] -= arw * (sat.acc_sp_xy[0] - sat.acc_produced_xy[0])
            e[1] -= arw * (sat.acc_sp_xy[1] - sat.acc_produced_xy[1])
        for i in range(3):
            if e[i] == e[i]:
                self.integ[i] += self.ki[i] * e[i] * dt
        self.integ[2] = max(-G, min(G, self.integ[2]))

    def update(self, dt: float, vel_sp_ned: Sequence[float], vel_ned: Sequence[float],
               acc_ff: Sequence[float] | None = None, *, sat: VelSaturation | None = None,
               mask: tuple[bool, bool, bool] = (True, True, True)) -> np.ndarray:
        """One velocity-loop step (dt s). Returns acc_sp_ned (3,); NaN on axes not in mask."""
        v = (float(vel_ned[0]), float(vel_ned[1]), float(vel_ned[2]))
        self.update_derivative(dt, v)
        vsp = clamp_velocity_sp(vel_sp_ned, self.p)
        e = [vsp[i] - v[i] if mask[i] else NAN for i in range(3)]
        out = np.array(self.output(e))
        if acc_ff is not None:
            for i in range(3):
                f = float(acc_ff[i])
                if f == f:
                    out[i] += f
        self.integrate(dt, e, sat)
        return out


def constrain_xy(v0: tuple[float, float], v1: tuple[float, float], vmax: float) -> tuple[float, float]:
    """PX4 ControlMath::constrainXY: v0 + v1 limited to |.| <= vmax, giving v0 priority
    (v1 scaled so that the sum just fits). NaN in v1 gives NaN."""
    sx, sy = v0[0] + v1[0], v0[1] + v1[1]
    if math.hypot(sx, sy) <= vmax:
        return (sx, sy)
    if sx != sx or sy != sy:
        return (NAN, NAN)
    n0 = math.hypot(v0[0], v0[1])
    if n0 >= vmax:
        return (v0[0] / n0 * vmax, v0[1] / n0 * vmax)
    n1 = math.hypot(v1[0], v1[1])
    if n1 < 0.001:
        return (v0[0] / n0 * vmax, v0[1] / n0 * vmax)
    ux, uy = v1[0] / n1, v1[1] / n1
    m = ux * v0[0] + uy * v0[1]
    c = v0[0] * v0[0] + v0[1] * v0[1] - vmax * vmax
    k = -m + math.sqrt(m * m - c)
    return (v0[0] + ux * k, v0[1] + uy * k)


def _add_if_not_nan(sp: float, add: float) -> float:
    """PX4 _addIfNotNan: sp + add if both are finite, add if sp is NaN, else sp."""
    if sp == sp:
        return sp + add if add == add else sp
    return add


@dataclass
class ThrustAttitude:
    """Result of ``accel_to_attitude``.

    q_sp: w-first body->world attitude setpoint; thrust: collective, normalized (motor
    command units, hover = hover_thrust); tilt_rad: angle between body z and world down;
    saturated: any limit hit (tilt, thrust min/max); sat: details for velocity anti-windup;
    acc_produced: NED acceleration the limited thrust vector produces under the
    hover-thrust model (horizontal: thr_xy g / hover, PX4's acc_sp_xy_produced).
    """

    q_sp: tuple[float, float, float, float]
    thrust: float
    tilt_rad: float
    saturated: bool
    tilt_limited: bool
    xy_limited: bool  # the thrust vector was cut (vertical or horizontal) to MPC_THR_MAX
    sat: VelSaturation
    acc_produced: tuple[float, float, float]


def accel_to_attitude(acc_sp_ned: Sequence[float], yaw_sp: float, params: FcParams) -> ThrustAttitude:
    """PX4 PositionControl::_accelerationControl + thrust saturation + bodyzToAttitude.

    body_z = normalize(-ax, -ay, g) (horizontal and vertical decoupled, MPC_ACC_DECOUPLE),
    tilt limited to MPC_TILTMAX_AIR; vertical thrust from "hover thrust makes 1 g":
    thr_z = az hover / g - hover (NED, negative = up), collective = thr_z / cos(tilt),
    at least MPC_THR_MIN; then |thr_z| <= sqrt(MPC_THR_MAX^2 - min(|thr_xy|, MPC_THR_XY_MARG)^2)
    and the horizontal part cut to what is left (vertical priority with a horizontal margin).
    So at acc = 0 the thrust is hover, level; for az = -g/2 it is 1.5 hover. NaN components count as 0.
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
    tx, ty, tz = bx * collective, by * collective, bz * collective
    at_min = tz >= -params.thr_min  # PX4's vertical anti-windup tests the unsaturated thrust
    at_max = tz <= -params.thr_max
    # vertical priority, keeping MPC_THR_XY_MARG of horizontal thrust (PX4 _velocityControl)
    tmax2 = params.thr_max * params.thr_max
    xy_n = math.hypot(tx, ty)
    alloc = min(xy_n, params.thr_xy_marg)
    tz_max = math.sqrt(max(tmax2 - alloc * alloc, 0.0))
    xy_limited = tz < -tz_max
    if xy_limited:
        tz = -tz_max
    xy_max_sq = tmax2 - tz * tz
    xy_max = math.sqrt(xy_max_sq) if xy_max_sq > 0.0 else 0.0
    if xy_n > xy_max:
        tx, ty = tx / xy_n * xy_max, ty / xy_n * xy_max
        xy_limited = True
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
    q = q_from_dcm(xx, yx, zx, xy, yy, zy, xz, yz, zz)
    g_over_h = G / hover
    acc_prod = (tx * g_over_h, ty * g_over_h, (tz + hover) * g_over_h)
    sat = VelSaturation(thrust_at_min=at_min, thrust_at_max=at_max, acc_sp_xy=(ax, ay),
                        acc_produced_xy=(acc_prod[0], acc_prod[1]))
    return ThrustAttitude(q_sp=q, thrust=thrust, tilt_rad=tilt,
                          saturated=bool(at_min or at_max or tilt_limited or xy_limited),
                          tilt_limited=tilt_limited, xy_limited=xy_limited, sat=sat,
                          acc_produced=acc_prod)


class PositionControl:
    """PX4 PositionControl, run at the velocity-loop rate.

    ``update`` takes the setpoint ``(position, velocity, acceleration, yaw)`` (NaN = not
    controlled; the offboard setpoint, already replaced by PX4's failsafe setpoint if it was
    invalid) or None (hold: position hold at ``hold_pos``), and ``hold_all`` to latch the hold
    position at the current position (mode change, failsafe). Per axis, as PX4:

        vel_sp = vel_ff + MPC_XY_P/MPC_Z_P (pos_sp - pos)      (either part may be NaN)
        vel_sp_xy limited to MPC_XY_VEL_MAX (position part first, ControlMath::constrainXY),
        vel_sp_z to [-MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN]
        acc_sp = acc_ff + velocity PID (vel_sp - vel)           (either part may be NaN)
        acc_sp -> attitude and collective thrust (``accel_to_attitude``), then the velocity
        integrator with this step's saturation.

    Results are attributes: ``q_sp``, ``thrust``, ``tilt``, ``acc_sp`` (the applied
    acceleration, see FlightController.applied_acc_sp), ``vel_sp`` and ``yaw_sp``.
    """

    def __init__(self, params: FcParams, initial_pos_ned: Sequence[float]) -> None:
        self.p = params
        self.vel_pid = VelocityPid(params)
        self.hold_pos = [float(x) for x in initial_pos_ned]
        self.yaw_sp: float | None = None
        self.sat = VelSaturation()
        self.q_sp = (1.0, 0.0, 0.0, 0.0)
        self.thrust = params.hover_thrust
        self.tilt = 0.0
        self.acc_sp = (0.0, 0.0, 0.0)  # float tuples: the fc reads them on every velocity step
        self.vel_sp = (NAN, NAN, NAN)

    def update(self, dt: float, pos: tuple[float, float, float], vel: tuple[float, float, float],
               yaw_now: float,
               setpoint: tuple[tuple[float, float, float], tuple[float, float, float],
                               tuple[float, float, float], float] | None,
               hold_all: bool = False) -> None:
        """One velocity-loop step (dt s) on the estimate (NED) and the setpoint."""
        p = self.p
        if hold_all:
            self.hold_pos = list(pos)
        if self.yaw_sp is None:
            self.yaw_sp = yaw_now
        if setpoint is None:
            sp_pos, sp_vel, sp_acc = self.hold_pos, (NAN, NAN, NAN), (NAN, NAN, NAN)
        else:
            sp_pos, sp_vel, sp_acc, yaw = setpoint
            if yaw == yaw:
                self.yaw_sp = yaw
        self.vel_pid.update_derivative(dt, vel)
        # position P, velocity feed-forward, limits (PositionControl::_positionControl)
        kp = (p.xy_p, p.xy_p, p.z_p)
        vpp = [kp[i] * (sp_pos[i] - pos[i]) for i in range(3)]
        vsp = [_add_if_not_nan(sp_vel[i], vpp[i]) for i in range(3)]
        v0 = [x if x == x else 0.0 for x in vpp]
        vx, vy = constrain_xy((v0[0], v0[1]), (vsp[0] - v0[0], vsp[1] - v0[1]), p.xy_vel_max)
        vz = vsp[2]
        if vz == vz:
            vz = min(max(vz, -p.z_vel_max_up), p.z_vel_max_dn)
        # velocity PID and acceleration feed-forward (_velocityControl)
        e = [vx - vel[0], vy - vel[1], vz - vel[2]]
        acc_pid = self.vel_pid.output(e)
        acc = [_add_if_not_nan(sp_acc[i], acc_pid[i]) for i in range(3)]
        ta = accel_to_attitude(acc, self.yaw_sp, p)
        self.vel_pid.integrate(dt, e, ta.sat)
        self.sat = ta.sat
        ax, ay = ta.sat.acc_sp_xy
        if ta.tilt_limited or ta.xy_limited:
            px, py = ta.sat.acc_produced_xy
            if ax * ax + ay * ay > px * px + py * py:
                ax, ay = px, py  # a limit acted: report what the thrust vector produces
        self.acc_sp = (ax, ay, acc[2])
        self.vel_sp = (vx, vy, vz)
        self.q_sp = ta.q_sp
        self.thrust = ta.thrust
        self.tilt = ta.tilt_rad


__all__ = ["PositionControl", "ThrustAttitude", "VelSaturation", "VelocityPid", "accel_to_attitude",
           "clamp_velocity_sp", "constrain_xy", "position_p"]
