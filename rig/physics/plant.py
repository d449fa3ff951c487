"""The pure MuJoCo plant: a quad-X with a suspended payload, motor lag, drag and wind.

Usage::

    from rig.physics import Plant, VEHICLES, Payload, hover_thrust
    plant = Plant(VEHICLES["honeybee"], Payload("single"))     # reset() is called for you
    u = hover_thrust(plant.vehicle, plant.payload)
    plant.step([u, u, u, u], n=10)                            # 10 physics steps (10 ms at 1 kHz)
    s = plant.state()                                         # PlantState, NED/FRD, fresh arrays

No Zenoh, no clocks, no sleeping: time advances only by `step`. Everything returned is in the
rig's frames (NED world, FRD body, quaternion w-first, see docs/conventions.md); MuJoCo's
ENU/FLU never leaves rig/physics/.

Physics (dt = physics_dt_s, RK4), all inside MuJoCo (rig/physics/mjcf.py):
1. motor command clipped to [0, 1], commanded thrust u * thrust_max (the motors' ctrl);
2. motor lag: the actuators' first-order filter, T' = (T_cmd - T) / tau, integrated by RK4 with
   the body (continuous time; the thrust in `PlantState` is the filter state);
3. linear drag on the frame, F_body = -drag_coeff * (v_body - wind_body), by three body-axis
   actuators evaluated at every RK4 stage; plus any external force (`set_external_force`) at
   the frame CoM (xfrc_applied);
4. linear air drag on every payload mass, F = -payload.drag_ns_m * (v - wind), by three
   world-axis actuators per mass (a site transmission against a world reference site),
   evaluated at every RK4 stage like the frame's.
`step(cmd, n)` is exactly n calls of `step(cmd)` (the same bits). It runs them as one
`mj_step(nstep=n)` in C unless a wind needs Python on every physics step, and then it loops:
gusts (the wind is advanced by dt every step), or any wind on a rotating frame (the frame's
drag actuators take the wind in body axes, which turn with the attitude).
A MuJoCo warning (NaN/inf/huge qpos, qvel, qacc, bad ctrl, ...) or a non-finite / absurd
state raises `rig.errors.PhysicsError`. MuJoCo resets its data on such a warning, so the plant
must be `reset()` before further use.

Test-only options: `lock_attitude=True` (frame translates freely, rotation locked; thrust
stays vertical) and `fixed_frame=True` (frame welded at `initial_pos_ned`: a fixed pivot).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

# The rig never renders through MuJoCo's OpenGL: without this, `import mujoco` loads GLFW
# (~0.1 s of every start-up). A MUJOCO_GL the user set is kept.
os.environ.setdefault("MUJOCO_GL", "disable")
import mujoco
import numpy as np

from rig.errors import PhysicsError
from rig.physics.frames import enu_to_ned, ned_to_enu
from rig.physics.kernels import (
    ACC,
    HOOK,
    LINKED,
    OMEGA,
    PAYLOAD,
    POS,
    QUAT,
    RATE_E,
    ROTATES,
    STATE_LEN,
    SWING_N,
    THRUST,
    TRANSLATES,
    VEL,
    extract_state,
)
from rig.physics.mjcf import DRAG_AXES, PAYLOAD_DRAG_AXES, build_mjcf
from rig.physics.vehicles import Payload, Vehicle, hover_thrust
from rig.physics.wind import Wind

# State sanity limits (SI): far beyond anything a quadrotor does, far below MuJoCo's 1e10.
_QPOS_LIMIT = 1e6  # m or rad
_QVEL_LIMIT = 1e4  # m/s or rad/s
_BODY = mujoco.mjtObj.mjOBJ_BODY


@dataclass
class PlantState:
    """Ground-truth plant state at `t_ns` (sim time). All arrays are fresh copies."""

    t_ns: int  # ns since reset
    pos_ned: np.ndarray  # (3,) m, frame CoM (= cable pivot), world NED
    vel_ned: np.ndarray  # (3,) m/s, world NED
    quat: np.ndarray  # (4,) w-first, rotates body FRD into world NED, w >= 0
    omega_frd: np.ndarray  # (3,) rad/s, body FRD
    acc_ned: np.ndarray  # (3,) m/s^2, kinematic acceleration of the frame (no gravity), NED
    swing_n: float  # rad, atan2(d_N, d_D) of d = payload1 - hook (the cable; 0 without payload)
    swing_e: float  # rad, atan2(d_E, d_D)
    swing_rate_n: float  # rad/s, time derivative of swing_n
    swing_rate_e: float  # rad/s, time derivative of swing_e
    payload_pos_ned: np.ndarray  # (3,) m, (first) payload mass; = pos_ned without payload
    motor_thrust_n: np.ndarray  # (4,) N, actual (lagged) rotor thrusts, PX4 motor order
    payload2_pos_ned: np.ndarray | None = None  # (3,) m, second mass ("double" only)

    @classmethod
    def from_flat(cls, t_ns: int, x: np.ndarray, payload2: np.ndarray | None = None) -> PlantState:
        """A state over the flat vector `x` (rig/physics/kernels.py's layout): views, no copies."""
        sn, se, rn, re = x[SWING_N:RATE_E + 1].tolist()
        return cls(t_ns, x[POS], x[VEL], x[QUAT], x[OMEGA], x[ACC], sn, se, rn, re, x[PAYLOAD], x[THRUST], payload2)

    def flat(self) -> np.ndarray:
        """This state as one flat vector (rig/physics/kernels.py's layout); a fresh array."""
        return np.concatenate((self.pos_ned, self.vel_ned, self.quat, self.omega_frd, self.acc_ned,
                               (self.swing_n, self.swing_e, self.swing_rate_n, self.swing_rate_e),
                               self.payload_pos_ned, self.motor_thrust_n))


class Plant:
    """MuJoCo quad-X + payload plant. See the module docstring."""

    def __init__(
        self,
        vehicle: Vehicle,
        payload: Payload,
        *,
        physics_dt_s: float = 0.001,
        wind: Wind | None = None,
        initial_pos_ned: tuple[float, float, float] = (0.0, 0.0, -2.0),
        seed: int = 0,
        lock_attitude: bool = False,
        fixed_frame: bool = False,
        ground: bool = False,
    ) -> None:
        if lock_attitude and fixed_frame:
            raise ValueError("plant: lock_attitude and fixed_frame are exclusive")
        dt_ns = round(physics_dt_s * 1e9)
        if dt_ns <= 0 or abs(dt_ns - physics_dt_s * 1e9) > 1e-3:
            raise ValueError(f"plant: physics_dt_s must be a positive whole number of ns, got {physics_dt_s}")
        self.vehicle = vehicle
        self.payload = payload
        self.wind = wind
        self.seed = seed  # reserved: the plant itself has no randomness; Wind carries its own seed
        self.physics_dt_s = float(physics_dt_s)
        self.initial_pos_ned = tuple(float(v) for v in initial_pos_ned)
        self._dt_ns = dt_ns
        self._frame_joint = "fixed" if fixed_frame else ("slide" if lock_attitude else "free")

        self.xml = build_mjcf(
            vehicle, payload, physics_dt_s, frame_joint=self._frame_joint, initial_pos_ned=self.initial_pos_ned,
            ground=ground,
        )
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data

        self._frame_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "frame")
        n_links = {"none": 0, "single": 1, "double": 2}[payload.kind]
        self._link_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"payload{k}") for k in range(1, n_links + 1)]
        self._link_qadr = [
            (
                int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"cable{k}_r")]),
                int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"cable{k}_f")]),
            )
            for k in range(1, n_links + 1)
        ]
        self._translates = self._frame_joint in ("free", "slide")  # qvel[0:3], qacc[0:3] = world ENU
        self._rotates = self._frame_joint == "free"  # qpos[3:7] quat, qvel[3:6] body FLU rates

        self._tmax = float(vehicle.thrust_max_n)
        self.hover_cmd = hover_thrust(vehicle, payload)

        # Views into MuJoCo buffers and preallocated scratch (step() allocates nothing).
        motors = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor{k}") for k in range(1, 5)]
        drags = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in DRAG_AXES]
        assert motors == [0, 1, 2, 3] and drags == [4, 5, 6], "actuator order (see mjcf.py)"
        n_pdrag = len(self._link_ids) if payload.drag_ns_m > 0 else 0
        pdrags = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"pdrag{k}_{a}")
                  for k in range(1, n_pdrag + 1) for a in PAYLOAD_DRAG_AXES]
        assert pdrags == list(range(7, 7 + 3 * n_pdrag)), "actuator order (see mjcf.py)"
        # the payload drag actuators' ctrl, one row per mass: the wind in world ENU
        self._wind_masses = d.ctrl[7:7 + 3 * n_pdrag].reshape(n_pdrag, 3)
        self._ctrl = d.ctrl[0:4]  # commanded thrust, N
        self._thrust = d.act[0:4]  # actual (lagged) thrust, N: the motors' filter state
        self._wind_body = d.ctrl[4:7]  # the wind along body FLU x, y, z (the drag actuators)
        self._qpos = d.qpos
        self._qvel = d.qvel
        self._xfrc = d.xfrc_applied[self._frame_id]
        self._hook = payload.kind != "none" and payload.hook_below_m > 0
        self._warn = d.warning.number
        self._lin_vel = d.qvel[0:3]  # frame linear velocity (free / slide joint), world ENU
        self._quat_enu = d.qpos[3:7]  # frame attitude (free joint)
        self._xmat = d.xmat[self._frame_id].reshape(3, 3)  # body FLU -> world ENU (after kinematics)
        self._frame_pos = d.xpos[self._frame_id]  # world ENU (after kinematics)
        self._frame_quat = d.xquat[self._frame_id]  # body FLU -> world ENU
        self._lin_acc = d.qacc[0:3]  # frame linear acceleration (free / slide joint), world ENU
        self._ang_vel = d.qvel[3:6]  # frame body rates (free joint), FLU
        self._mass1_pos = d.xipos[self._link_ids[0]] if self._link_ids else np.zeros(3)  # CoM, ENU
        self._link1_origin = d.xpos[self._link_ids[0]] if self._link_ids else np.zeros(3)  # the hook, ENU
        self._state_flags = ((TRANSLATES if self._translates else 0) | (ROTATES if self._rotates else 0)
                             | (LINKED if self._link_ids else 0) | (HOOK if self._hook else 0))
        self._gusty = False  # set by reset(): whether the wind must be advanced every step
        self._per_step = False  # set by reset(): the wind needs Python every step
        self._windy = False  # set by reset(): a wind that the drag actuators must see
        self._cmd = np.zeros(4)
        self._rot9 = np.zeros(9)
        self._rot = self._rot9.reshape(3, 3)
        self._wind_enu = np.zeros(3)
        self._ext_enu = np.zeros(3)
        self._vel6 = np.zeros(6)
        self._frame_vel6 = np.zeros(6)
        self._k = 0
        self.reset()

    # ------------------------------------------------------------------ time
    @property
    def t_ns(self) -> int:
        """Sim time since reset, ns (integer, exact: steps * dt_ns)."""
        return self._k * self._dt_ns

    @property
    def t_s(self) -> float:
        return self._k * self._dt_ns * 1e-9

    # ------------------------------------------------------------------ set-up
    def reset(
        self,
        *,
        swing_n_rad: float = 0.0,
        swing_e_rad: float = 0.0,
        swing2_n_rad: float | None = None,
        swing2_e_rad: float | None = None,
    ) -> None:
        """Vehicle at initial_pos_ned, level, nose North, at rest; motors at hover thrust.

        The payload hangs at rest, by default straight down; the optional (absolute, NED)
        swing angles set an initial displacement with zero rates. For a double pendulum the
        lower link defaults to the upper link's angles (a straight cable).
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)  # qpos0 = XML pose (initial position, level, nose North)
        self._k = 0
        self._ctrl[:] = self.hover_cmd * self._tmax
        self._thrust[:] = self._ctrl
        self._ext_enu[:] = 0.0
        self._xfrc[:] = 0.0
        self._wind_enu[:] = 0.0
        self._gusty = self.wind is not None and self.wind.has_gusts
        if self.wind is not None:
            self.wind.reset()
            w = self.wind.current()
            self._wind_enu[:] = (w[1], w[0], -w[2])
        self._windy = self._gusty or bool(np.any(self._wind_enu))
        self._per_step = self._gusty or (self._windy and self._rotates)
        if self._link_ids:
            self._set_link_angles(0, swing_n_rad, swing_e_rad)
            if len(self._link_ids) == 2:
                self._set_link_angles(
                    1,
                    swing_n_rad if swing2_n_rad is None else swing2_n_rad,
                    swing_e_rad if swing2_e_rad is None else swing2_e_rad,
                )
        elif swing_n_rad or swing_e_rad:
            raise ValueError("plant: initial swing given but the payload kind is 'none'")
        self._set_wind_body()
        self._wind_masses[:] = self._wind_enu
        mujoco.mj_forward(m, d)

    def _set_link_angles(self, link: int, swing_n: float, swing_e: float) -> None:
        """Set link `link`'s hinges so its direction has the given absolute NED swing angles."""
        if not (abs(swing_n) < math.pi / 2 and abs(swing_e) < math.pi / 2):
            raise ValueError("plant: initial swing angles must be within +-90 deg")
        m, d = self.model, self.data
        qr, qf = self._link_qadr[link]
        d.qpos[qr] = d.qpos[qf] = 0.0
        mujoco.mj_kinematics(m, d)
        u_ned = np.array((math.tan(swing_n), math.tan(swing_e), 1.0))
        u_enu = ned_to_enu(u_ned / np.linalg.norm(u_ned))
        # At zero hinge angles the link body has its parent's orientation.
        u_loc = d.xmat[self._link_ids[link]].reshape(3, 3).T @ u_enu
        # Hinges: angle a about -x, then b about -y: d_loc = (sin b, -sin a cos b, -cos a cos b).
        d.qpos[qf] = math.asin(max(-1.0, min(1.0, u_loc[0])))
        d.qpos[qr] = math.atan2(-u_loc[1], -u_loc[2])

    def set_external_force(self, force_ned: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)) -> None:
        """A constant external force (N, NED) on the frame CoM, added every step until changed."""
        f = np.asarray(force_ned, dtype=float).reshape(3)
        if not np.all(np.isfinite(f)):
            raise PhysicsError(f"physics: non-finite external force {f.tolist()} at t={self.t_s:.3f} s")
        self._ext_enu[:] = ned_to_enu(f)
        self._xfrc[0:3] = self._ext_enu

    @property
    def aero_force_ned(self) -> np.ndarray:
        """Drag/wind force (N, NED) on the frame at the current state; fresh array.

        The drag actuators' force, c_i (wind_i - v_i) along the body axes, rotated to the world.
        """
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        f_body = d.actuator_force[4:7]
        return enu_to_ned(self._xmat @ f_body)

    # ------------------------------------------------------------------ stepping
    def step(self, motor_cmd: np.ndarray | list[float] | tuple[float, ...], n: int = 1) -> None:
        """Advance `n` physics steps holding `motor_cmd` (4 values in [0, 1], PX4 order).

        One `mj_step(nstep=n)` in C unless the wind needs Python every step (module doc)."""
        cmd = self._cmd
        try:
            cmd[:] = motor_cmd
        except ValueError:
            shape = np.shape(motor_cmd)
            raise PhysicsError(f"physics: motor command must have 4 values, got shape {shape}") from None
        c0, c1, c2, c3 = cmd.tolist()
        if not math.isfinite(c0 + c1 + c2 + c3):  # NaN and inf propagate into the sum
            raise PhysicsError(f"physics: non-finite motor command {cmd.tolist()} at t={self.t_s:.3f} s")
        ctrl = self._ctrl
        np.minimum(cmd, 1.0, out=ctrl)  # clip to [0, 1] (np.clip is slow on tiny arrays)
        np.maximum(ctrl, 0.0, out=ctrl)
        ctrl *= self._tmax
        m, d = self.model, self.data
        k0 = self._k
        if self._per_step:
            for _ in range(n):
                if self._gusty:
                    self._advance_gusts()
                else:
                    self._set_wind_body()  # the attitude moved since the last step
                mujoco.mj_step(m, d)
                self._k += 1
                if any(self._warn.tolist()):  # cheaper than ndarray.any() on 8 ints
                    self._raise_warning(self._k - 1, 1)
        else:  # no wind, or a frame that does not rotate: the actuators' ctrl stays valid
            mujoco.mj_step(m, d, n)
            self._k += n
            if any(self._warn.tolist()):  # cheaper than ndarray.any() on 8 ints
                self._raise_warning(k0, n)
        self._check_state()

    def _set_wind_body(self) -> None:
        """The drag actuators' ctrl: the wind along the body FLU axes at the current attitude."""
        if self._rotates:
            mujoco.mju_quat2Mat(self._rot9, self._quat_enu)
            np.dot(self._wind_enu, self._rot, out=self._wind_body)  # R^T w
        else:
            # Frame level, nose North: body FLU x = North (ENU y), y = West (-ENU x), z = Up.
            w = self._wind_enu
            self._wind_body[0], self._wind_body[1], self._wind_body[2] = w[1], -w[0], w[2]

    def _advance_gusts(self) -> None:
        """Gusts: advance the wind by dt; give it to the frame's and the masses' drag."""
        w = self.wind.velocity(self.physics_dt_s)  # type: ignore[union-attr]  # gusts run only with a wind model
        self._wind_enu[0], self._wind_enu[1], self._wind_enu[2] = w[1], w[0], -w[2]
        self._set_wind_body()
        self._wind_masses[:] = self._wind_enu

    def _raise_warning(self, k0: int, n: int) -> None:
        names = []
        for i, count in enumerate(self._warn):
            if count:
                info = self.data.warning[i].lastinfo
                names.append(f"{mujoco.mjtWarning(i).name} (index {info})")
        t = k0 * self._dt_ns * 1e-9
        within = f" (within the {n} steps from there)" if n > 1 else ""
        raise PhysicsError(
            f"physics: MuJoCo warning {', '.join(names)} at t={t:.3f} s{within}; the state was reset, "
            f"call reset()"
        )

    def _check_state(self) -> None:
        # One C call each: the sum of squares is NaN/inf for a bad entry and fails the comparison.
        qpos, qvel = self._qpos, self._qvel
        if qpos.dot(qpos) < _QPOS_LIMIT * _QPOS_LIMIT and qvel.dot(qvel) < _QVEL_LIMIT * _QVEL_LIMIT:
            return
        for name, arr, limit in (("qpos", qpos, _QPOS_LIMIT), ("qvel", qvel, _QVEL_LIMIT)):
            if arr.size and not float(np.dot(arr, arr)) < limit * limit:
                what = "non-finite" if not np.all(np.isfinite(arr)) else "absurd"
                raise PhysicsError(f"physics: {what} state at t={self.t_s:.3f} s ({name})")

    # ------------------------------------------------------------------ output
    def state(self) -> PlantState:
        """Ground-truth state now (fresh arrays, NED/FRD).

        Runs mj_forward (with the wind of the last step), so positions, velocities, the
        acceleration and the drag are consistent with the current qpos/qvel and motor thrust.
        This does not change the trajectory: step() sets the wind in body axes before it steps.
        The frame changes are one compiled call (rig/physics/kernels.py: the same float
        operations as the Python it replaced, so the same bits) over views made once.
        """
        m, d = self.model, self.data
        if self._rotates and self._windy:
            self._set_wind_body()
        mujoco.mj_forward(m, d)
        if self._link_ids:  # velocity of the mass (body CoM) in world orientation: [ang(3), lin(3)]
            mujoco.mj_objectVelocity(m, d, _BODY, self._link_ids[0], self._vel6, 0)
            if self._hook and self._rotates:
                mujoco.mj_objectVelocity(m, d, _BODY, self._frame_id, self._frame_vel6, 0)
        x = np.empty(STATE_LEN)
        extract_state(self._frame_pos, self._frame_quat, self._lin_vel, self._lin_acc, self._ang_vel,
                      self._mass1_pos, self._link1_origin, self._vel6, self._frame_vel6, self._thrust,
                      self._state_flags, x)
        payload2 = enu_to_ned(d.xipos[self._link_ids[1]]) if len(self._link_ids) == 2 else None
        return PlantState.from_flat(self._k * self._dt_ns, x, payload2)
