"""PX4's position and velocity control (mc_pos_control PositionControl), acceleration and thrust map.

    pc = PositionControl(params, initial_pos_ned=(0, 0, -2))
    pc.update(dt, pos, vel, yaw_now, setpoint, hold_all=False, fallback=None)   # velocity-loop rate
    pc.q_sp, pc.thrust, pc.outcome                       # -> attitude control; which setpoint flew

Per axis (PX4: NaN = not controlled at this level): a finite position runs the position P, a
finite velocity is its feed-forward (or the velocity setpoint alone) and runs the velocity PID,
a finite acceleration is the PID's feed-forward (or flown alone). A setpoint that leaves an
axis with no finite acceleration, or x and y unpaired, fails; the last valid setpoint (for up
to 200 ms) or PX4's failsafe setpoint flies instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import rig.control.px4.kernels as k
from rig.control.px4.params import NAN, FcParams

Vec3 = tuple[float, float, float]
ActiveSetpoint = tuple[Vec3, Vec3, Vec3, float]  # position, velocity, acceleration, yaw (NED)
_N3: Vec3 = (NAN, NAN, NAN)
# PX4's failsafe setpoint with a valid velocity estimate (MulticopterPositionControl::
# generateFailsafeSetpoint): stop in place, vx = vy = vz = 0, nothing else controlled.
FAILSAFE_SETPOINT: ActiveSetpoint = (_N3, (0.0, 0.0, 0.0), _N3, NAN)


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
        - horizontal, tracking anti-windup only when the limits cut the acceleration (PX4 PR
          19962): if |a_sp_xy| > |a_produced_xy|, e_xy -= (2/Kp_xy) (a_sp_xy - a_produced_xy).
          The vertical thrust is computed on its own, so a climb makes the tilted thrust
          vector produce more horizontal acceleration than requested; correcting for that
          would wind the integrator up instead of down.
        - ``sat`` None: no anti-windup at all (PX4's pass on a setpoint with an axis left
          uncontrolled, whose thrust is NaN, so neither test holds).
        - NaN errors count as 0; I += Ki e dt.
    * ``reset_xy``: the horizontal integrators to zero (PX4 resetIntegralXY).
    * ``update``: the three in one call (velocity setpoint limited by ``clamp_velocity_sp``;
      ``mask``: axes controlled this call, the others output NaN and do not integrate).
    """

    def __init__(self, params: FcParams, P: np.ndarray | None = None, S: np.ndarray | None = None) -> None:
        self.p = params
        self._P = k.pack_params(params) if P is None else P
        self._S = k.new_state(params) if S is None else S
        self.reset()

    # the gains the kernel flies, read from its parameter array (a PARAM_SET re-packs it)
    kp = property(lambda self: tuple(self._P[k.KP:k.KP + 3].tolist()))
    ki = property(lambda self: tuple(self._P[k.KI:k.KI + 3].tolist()))
    kd = property(lambda self: tuple(self._P[k.KD:k.KD + 3].tolist()))

    @property
    def integ(self) -> list[float]:
        return self._S[k.VINT:k.VINT + 3].tolist()

    @property
    def vel_dot(self) -> list[float]:
        return self._S[k.VDOT:k.VDOT + 3].tolist()

    def reset(self) -> None:
        """Integrator and derivative filter to zero."""
        self._S[k.VINT:k.VINT + 3] = 0.0
        self._S[k.VDOT:k.VDOT + 3] = 0.0
        self._S[k.VPREV_OK] = 0.0

    def reset_xy(self) -> None:
        """Horizontal integrators to zero (PX4 PositionControl::resetIntegralXY)."""
        k.vel_reset_xy(self._S)

    def update_derivative(self, dt: float, v: tuple[float, float, float]) -> None:
        """The measured velocity's derivative, low-passed at MPC_VELD_LP."""
        k.vel_derivative(self._P, self._S, float(dt), float(v[0]), float(v[1]), float(v[2]))

    def output(self, e: Sequence[float]) -> list[float]:
        """Kp e + I - Kd dv/dt per axis (NaN where e is NaN)."""
        return [k.vel_output(self._P, self._S, i, float(e[i])) for i in range(3)]

    def integrate(self, dt: float, e: Sequence[float], sat: VelSaturation | None) -> None:
        """The integrator step with PX4's anti-windup (see the class docstring)."""
        s = sat if sat is not None else VelSaturation()
        k.vel_integrate(self._P, self._S, float(dt), float(e[0]), float(e[1]), float(e[2]), sat is not None,
                        bool(s.thrust_at_min), bool(s.thrust_at_max), float(s.acc_sp_xy[0]),
                        float(s.acc_sp_xy[1]), float(s.acc_produced_xy[0]), float(s.acc_produced_xy[1]))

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
    return k.constrain_xy(float(v0[0]), float(v0[1]), float(v1[0]), float(v1[1]), float(vmax))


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
    So at acc = 0 the thrust is hover, level; for az = -g/2
    it is 1.5 hover. NaN components count as 0.
    """
    o = np.empty(16)
    k.accel_to_attitude(k.pack_params(params), float(acc_sp_ned[0]), float(acc_sp_ned[1]),
                        float(acc_sp_ned[2]), float(yaw_sp), o, 0)
    return _thrust_attitude(o)


def _thrust_attitude(o: np.ndarray) -> ThrustAttitude:
    """The kernel's 16 values as a ThrustAttitude."""
    v = o.tolist()
    sat = VelSaturation(thrust_at_min=bool(v[9]), thrust_at_max=bool(v[10]), acc_sp_xy=(v[11], v[12]),
                        acc_produced_xy=(v[13], v[14]))
    return ThrustAttitude(q_sp=(v[0], v[1], v[2], v[3]), thrust=v[4], tilt_rad=v[5], saturated=bool(v[6]),
                          tilt_limited=bool(v[7]), xy_limited=bool(v[8]), sat=sat,
                          acc_produced=(v[13], v[14], v[15]))


def xy_controlled(setpoint: ActiveSetpoint) -> bool:
    """True if the setpoint sets the horizontal position or velocity (both x and y): else PX4
    resets the horizontal velocity integrators (MulticopterPositionControl, resetIntegralXY;
    the kernel's ``xy_controlled``)."""
    pos, vel = setpoint[0], setpoint[1]
    return (vel[0] == vel[0] and vel[1] == vel[1]) or (pos[0] == pos[0] and pos[1] == pos[1])


class PositionControl:
    """PX4 PositionControl with MulticopterPositionControl's setpoint handling, run at the
    velocity-loop rate.

    ``update`` takes the setpoint ``(position, velocity, acceleration, yaw)`` (NaN = not
    controlled) or None (hold: position hold at ``hold_pos``), ``hold_all`` to latch the hold
    position at the current position (mode change, failsafe), and ``fallback``: the last valid
    setpoint if it is recent enough (Offboard.fallback_setpoint), else None. As
    MulticopterPositionControl:

    * no horizontal position or velocity in the setpoint (acceleration offboard): the
      horizontal velocity integrators are reset first (PX4 PR 23733);
    * a pass of PositionControl on the setpoint; if it fails (x/y unpaired, or an axis with no
      finite acceleration), a second pass on ``fallback`` (PX4 PR 25283), or without one a
      second pass on what the first pass left in PX4's setpoint members; if that fails too,
      a pass on PX4's failsafe setpoint (stop: velocity 0). Every pass integrates, as in PX4.

    One pass, per axis, as PX4:

        vel_sp = vel_ff + MPC_XY_P/MPC_Z_P (pos_sp - pos)      (either part may be NaN)
        vel_sp_xy limited to MPC_XY_VEL_MAX (position part first, ControlMath::constrainXY),
        vel_sp_z to [-MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN]
        acc_sp = acc_ff + velocity PID (vel_sp - vel)           (either part may be NaN)
        acc_sp -> attitude and collective thrust (``accel_to_attitude``), then the velocity
        integrator with this step's saturation.

    Results are attributes: ``q_sp``, ``thrust``, ``tilt``, ``acc_sp`` (the applied
    acceleration, see FlightController.applied_acc_sp), ``vel_sp``, ``yaw_sp`` and
    ``outcome`` ("ok", "fallback" or "failsafe": which setpoint the last update flew).
    """

    def __init__(self, params: FcParams, initial_pos_ned: Sequence[float], P: np.ndarray | None = None,
                 S: np.ndarray | None = None) -> None:
        self.p = params
        init = (float(initial_pos_ned[0]), float(initial_pos_ned[1]), float(initial_pos_ned[2]))
        self._P = k.pack_params(params) if P is None else P
        self._S = k.new_state(params, init) if S is None else S
        self._SP = k.setpoint_rows(self._S)  # views into S
        self._E = self._S[k.EST:k.EST + 13]
        self.vel_pid = VelocityPid(params, self._P, self._S)

    # the results, read from the kernels' state
    q_sp = property(lambda self: tuple(self._S[k.QSP:k.QSP + 4].tolist()))
    thrust = property(lambda self: float(self._S[k.THRUST]))
    tilt = property(lambda self: float(self._S[k.TILT]))
    acc_sp = property(lambda self: tuple(self._S[k.ACC:k.ACC + 3].tolist()))
    vel_sp = property(lambda self: tuple(self._S[k.VSP:k.VSP + 3].tolist()))
    outcome = property(lambda self: ("ok", "fallback", "failsafe")[int(self._S[k.OUTCOME])])

    @property
    def hold_pos(self) -> list[float]:
        """Where position hold holds (NED, m); the commander moves it for take-off and landing."""
        return self._S[k.HOLD:k.HOLD + 3].tolist()

    @hold_pos.setter
    def hold_pos(self, pos: Sequence[float]) -> None:
        self._S[k.HOLD:k.HOLD + 3] = (float(pos[0]), float(pos[1]), float(pos[2]))

    @property
    def yaw_sp(self) -> float | None:
        return float(self._S[k.YAW_SP]) if self._S[k.YAW_OK] else None

    @yaw_sp.setter
    def yaw_sp(self, yaw: float | None) -> None:
        """None: the next update holds the current heading (as after a mode change)."""
        self._S[k.YAW_OK] = 0.0 if yaw is None else 1.0
        if yaw is not None:
            self._S[k.YAW_SP] = float(yaw)

    @property
    def sat(self) -> VelSaturation:
        v = self._S[k.SAT:k.SAT + 6].tolist()
        return VelSaturation(thrust_at_min=bool(v[0]), thrust_at_max=bool(v[1]), acc_sp_xy=(v[2], v[3]),
                             acc_produced_xy=(v[4], v[5]))

    def update(self, dt: float, pos: tuple[float, float, float], vel: tuple[float, float, float],
               yaw_now: float, setpoint: ActiveSetpoint | None, hold_all: bool = False,
               fallback: ActiveSetpoint | None = None) -> None:
        """One velocity-loop step (dt s) on the estimate (NED) and the setpoint."""
        E, SP = self._E, self._SP
        E[0:3] = pos
        E[3:6] = vel
        if setpoint is not None:
            SP[k.SP_ACTIVE] = (*setpoint[0], *setpoint[1], *setpoint[2], setpoint[3])
        if fallback is not None:
            SP[k.SP_VALID] = (*fallback[0], *fallback[1], *fallback[2], fallback[3])
        k.position_control(self._P, self._S, float(dt), float(yaw_now), 0 if setpoint is None else 1,
                           fallback is not None, bool(hold_all))


__all__ = ["FAILSAFE_SETPOINT", "ActiveSetpoint", "PositionControl", "ThrustAttitude", "VelSaturation",
           "VelocityPid", "accel_to_attitude", "clamp_velocity_sp", "constrain_xy", "position_p", "xy_controlled"]
