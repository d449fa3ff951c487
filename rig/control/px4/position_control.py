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
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from rig.control.px4.filters import lp_alpha
from rig.control.px4.params import G, NAN, FcParams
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
            a = lp_alpha(dt, self.p.veld_lp_hz)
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
    q = q_from_dcm(xx, yx, zx, xy, yy, zy, xz, yz, zz)
    g_over_h = G / hover
    acc_prod = np.array((tx * g_over_h, ty * g_over_h, (tz + hover) * g_over_h))
    sat = VelSaturation(thrust_at_min=at_min, thrust_at_max=at_max, acc_sp_xy=(ax, ay),
                        acc_produced_xy=(acc_prod[0], acc_prod[1]))
    return ThrustAttitude(q_sp=np.array(q), thrust=thrust, tilt_rad=tilt,
                          saturated=bool(at_min or at_max or tilt_limited),
                          tilt_limited=tilt_limited, sat=sat, acc_produced=acc_prod)


class PositionControl:
    """The position/velocity loop and the thrust map, run at the velocity-loop rate.

    ``update`` takes the active offboard setpoint ``(velocity, acceleration, yaw)`` (NaN =
    unused) or None (hold: every axis on position), and ``hold_all`` to latch the hold
    position on all axes at the current position (mode change, failsafe). Its results are
    attributes: ``q_sp``, ``thrust``, ``tilt``, ``acc_sp`` (the applied acceleration, see
    FlightController.applied_acc_sp), ``vel_sp`` and ``yaw_sp``.
    """

    def __init__(self, params: FcParams, initial_pos_ned: Sequence[float]) -> None:
        self.p = params
        self.vel_pid = VelocityPid(params)
        self.hold_pos = [float(x) for x in initial_pos_ned]
        self.axis_src = ["pos", "pos", "pos"]  # per axis: pos / vel / acc
        self.yaw_sp: float | None = None
        self.sat = VelSaturation()
        self.q_sp = (1.0, 0.0, 0.0, 0.0)
        self.thrust = params.hover_thrust
        self.tilt = 0.0
        self.acc_sp = np.zeros(3)
        self.vel_sp = np.full(3, NAN)

    def update(self, dt: float, pos: tuple[float, float, float], vel: tuple[float, float, float],
               yaw_now: float,
               setpoint: tuple[tuple[float, float, float], tuple[float, float, float], float] | None,
               hold_all: bool = False) -> None:
        """One velocity-loop step (dt s) on the estimate (NED) and the active setpoint."""
        p = self.p
        if hold_all:
            self.hold_pos = list(pos)
            self.axis_src = ["pos", "pos", "pos"]
        if self.yaw_sp is None:
            self.yaw_sp = yaw_now
        if setpoint is not None:
            spv, spa, spyaw = setpoint
            if spyaw == spyaw:
                self.yaw_sp = spyaw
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
                if self.axis_src[i] != "pos":
                    self.hold_pos[i] = pos[i]
                mask[i] = True
            self.axis_src[i] = src
        if any(self.axis_src[i] == "pos" for i in range(3)):
            pv = position_p(self.hold_pos, pos, p)
            for i in range(3):
                if self.axis_src[i] == "pos":
                    vel_sp[i] = pv[i]
        acc_pid = self.vel_pid.update(dt, vel_sp, vel, ff, sat=self.sat,
                                      mask=(mask[0], mask[1], mask[2]))
        acc = [acc_pid[i] if mask[i] else acc_direct[i] for i in range(3)]
        ta = accel_to_attitude(acc, self.yaw_sp, p)
        self.sat = ta.sat
        ax, ay = ta.sat.acc_sp_xy
        if ta.tilt_limited or ta.sat.thrust_at_max:
            px, py = ta.sat.acc_produced_xy
            if ax * ax + ay * ay > px * px + py * py:
                ax, ay = px, py  # a limit acted: report what the thrust vector produces
        self.acc_sp[0] = ax
        self.acc_sp[1] = ay
        self.acc_sp[2] = acc[2]
        self.vel_sp[:] = clamp_velocity_sp(vel_sp, p)
        self.q_sp = (float(ta.q_sp[0]), float(ta.q_sp[1]), float(ta.q_sp[2]), float(ta.q_sp[3]))
        self.thrust = ta.thrust
        self.tilt = ta.tilt_rad


__all__ = ["PositionControl", "ThrustAttitude", "VelSaturation", "VelocityPid", "accel_to_attitude",
           "clamp_velocity_sp", "position_p"]
