"""Build the MuJoCo model (MJCF XML) of a quad-X with an optional suspended payload.

Usage::

    xml = build_mjcf(VEHICLES["honeybee"], Payload("single"), physics_dt_s=0.001)
    model = mujoco.MjModel.from_xml_string(xml)

MuJoCo frames (only inside rig/physics/): world z-up ENU (x East, y North, z Up), body FLU.
The frame body starts level with its nose pointing North, i.e. rotated +90 deg about world z.

Model contents
- body "frame": mass M and the vehicle's diagonal inertia at its origin (= CoM).
  `frame_joint` = "free" (a freejoint; normal use), "slide" (three world-aligned slides:
  translation only, attitude locked; for tests of the free-floating pendulum) or "fixed"
  (welded to the world at `initial_pos_ned`; for fixed-pivot tests).
- sites "rotor1".."rotor4" at the PX4 quad-X positions and actuators "motor1".."motor4"
  whose control is the commanded rotor thrust in N (0..thrust_max) and whose activation is the
  actual thrust, lagged by a first-order filter (time constant motor_tau_s) that MuJoCo
  integrates with the body. The gear "0 0 1 0 0 +-k_yaw" adds the yaw reaction torque: FRD yaw
  + (nose right) for CCW motors 1, 2, which is -z in FLU.
- site "com" at the frame CoM and actuators "drag_x/y/z": linear drag along the body axes,
  force c_i (ctrl_i - v_i) with ctrl = the wind in body axes (see DRAG_AXES).
- with `payload.drag_ns_m` > 0, a site "massK" at every payload mass and actuators
  "pdragK_x/y/z": linear air drag along the world ENU axes (against the world site "ref"),
  force c (ctrl - v) with ctrl = the wind in world ENU (see PAYLOAD_DRAG_AXES).
- payload: the cable pivot (the hook) is `payload.hook_below_m` below the frame origin (its
  CoM) on the body's down axis (FLU -z; 0: at the CoM). Each link is a body at its pivot
  with two hinges (a universal joint: no twist dof, so a tiny point-mass inertia never makes
  the system stiff) and an inertial point `length` below. Hinge "cableK_f" (axis -y FLU) moves
  the mass towards the frame's front for a positive angle, "cableK_r" (axis -x FLU) towards
  its right. Link 2 hangs from mass 1 the same way.
- no collisions: every geom has contype=0 conaffinity=0, contacts are disabled; except with
  `ground=True` (a run that starts landed): a floor plane at the local origin's height
  (NED z = 0) and four landing-gear spheres on the frame collide with each other only, their
  lowest point LEG_HEIGHT_M below the frame's CoM (so the vehicle rests at z = -LEG_HEIGHT_M).
- gravity 9.81 m/s^2, RK4 integrator (explicit, 4th order: keeps the pendulum frequency errors
  far below 0.01 % at 1 kHz; the stiffest term, cable damping on a point mass, is well inside
  its stability region because the hinge inertia is m l^2, not the tiny point inertia).
"""

from __future__ import annotations

import math
from typing import Literal

from rig.physics.vehicles import GRAVITY_MPS2, Payload, Vehicle

FrameJoint = Literal["free", "slide", "fixed"]
LEG_HEIGHT_M = 0.05  # ground=True: the frame's CoM this far above the floor when landed
_LEG_R = 0.01

# Point-mass inertia as a fraction of m l^2: the compound-pendulum frequency error is about
# half of this ratio, i.e. 5e-6 -- far below the 0.1 % budget, yet numerically harmless.
_POINT_INERTIA_RATIO = 1e-5

# Rotor positions in FRD as multiples of a = L / sqrt(2), PX4 order (docs/conventions.md),
# and the sign of the yaw reaction torque about FRD z (+ for CCW motors 1, 2).
ROTOR_XY_FRD: tuple[tuple[float, float], ...] = ((1, 1), (-1, -1), (1, -1), (-1, 1))
ROTOR_YAW_SIGN_FRD: tuple[int, ...] = (1, 1, -1, -1)
# Drag actuators after the four motors: ctrl[4:7] is the wind along body FLU x, y, z (m/s).
DRAG_AXES: tuple[str, ...] = ("drag_x", "drag_y", "drag_z")
# Then, with payload drag, three per payload mass ("pdrag1_x" ...): ctrl is the wind along
# world ENU x, y, z (m/s), the same for every mass.
PAYLOAD_DRAG_AXES: tuple[str, ...] = ("x", "y", "z")


def _f(x: float) -> str:
    """Format a float for XML without losing precision."""
    return repr(float(x))


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _link_xml(index: int, mass: float, length: float, damping: float, inner: str, indent: str,
              pivot_z: float = 0.0) -> str:
    """One cable link: a body at its pivot (`pivot_z` in the parent body), two hinges, a point
    mass `length` below."""
    i_pt = max(_POINT_INERTIA_RATIO * mass * length * length, 1e-12)
    r_ball = min(0.03, 0.1 * length)  # visual only
    return (
        f'{indent}<body name="payload{index}" pos="0 0 {_f(pivot_z)}">\n'
        f'{indent}  <joint name="cable{index}_r" type="hinge" axis="-1 0 0" damping="{_f(damping)}"/>\n'
        f'{indent}  <joint name="cable{index}_f" type="hinge" axis="0 -1 0" damping="{_f(damping)}"/>\n'
        f'{indent}  <inertial pos="0 0 {_f(-length)}" mass="{_f(mass)}" diaginertia="{_vec(i_pt, i_pt, i_pt)}"/>\n'
        f'{indent}  <geom name="cable{index}" type="capsule" fromto="0 0 0 0 0 {_f(-length)}" size="0.002" '
        f'rgba="0.2 0.2 0.2 1"/>\n'
        f'{indent}  <geom name="mass{index}" type="sphere" pos="0 0 {_f(-length)}" size="{_f(r_ball)}" '
        f'rgba="0.9 0.4 0.1 1"/>\n'
        f'{indent}  <site name="mass{index}" pos="0 0 {_f(-length)}" size="0.002"/>\n'
        f"{inner}"
        f"{indent}</body>\n"
    )


def build_mjcf(
    vehicle: Vehicle,
    payload: Payload,
    physics_dt_s: float = 0.001,
    *,
    frame_joint: FrameJoint = "free",
    initial_pos_ned: tuple[float, float, float] = (0.0, 0.0, -2.0),
    ground: bool = False,
) -> str:
    """Return the MJCF XML for `vehicle` carrying `payload` (see module docstring)."""
    if not physics_dt_s > 0:
        raise ValueError(f"physics_dt_s must be > 0, got {physics_dt_s}")
    if frame_joint not in ("free", "slide", "fixed"):
        raise ValueError(f"frame_joint must be free/slide/fixed, got {frame_joint!r}")
    n, e, d = (float(v) for v in initial_pos_ned)
    pos_enu = (e, n, -d)
    # Nose North: FLU x -> ENU y, i.e. +90 deg about ENU z.
    c = math.sqrt(0.5)
    quat_enu = (c, 0.0, 0.0, c)

    ixx, iyy, izz = vehicle.inertia_kgm2  # FRD diagonal == FLU diagonal
    a = vehicle.arm_length_m / math.sqrt(2.0)
    r_rotor = 0.3 * vehicle.arm_length_m

    if frame_joint == "free":
        joint_xml = '      <freejoint name="root"/>\n'
    elif frame_joint == "slide":
        # Body is yawed +90 deg: local -y = East, local x = North, local z = Up, so the three
        # slide velocities are world ENU components (same layout as a freejoint's qvel[0:3]).
        joint_xml = (
            '      <joint name="slide_e" type="slide" axis="0 -1 0"/>\n'
            '      <joint name="slide_n" type="slide" axis="1 0 0"/>\n'
            '      <joint name="slide_u" type="slide" axis="0 0 1"/>\n'
        )
    else:
        joint_xml = ""

    rotors = []
    actuators = []
    for k, ((sx, sy), yaw_sign) in enumerate(zip(ROTOR_XY_FRD, ROTOR_YAW_SIGN_FRD), start=1):
        x_flu, y_flu = sx * a, -sy * a  # FRD -> FLU: y flips
        rotors.append(
            f'      <site name="rotor{k}" pos="{_vec(x_flu, y_flu, 0.0)}" size="0.005"/>\n'
            f'      <geom name="prop{k}" type="cylinder" pos="{_vec(x_flu, y_flu, 0.01)}" '
            f'size="{_vec(r_rotor, 0.003)}" rgba="{"0.1 0.6 0.9 0.5" if k in (1, 3) else "0.5 0.5 0.5 0.5"}"/>\n'
        )
        # FRD z is -FLU z, hence the minus on the yaw gear.
        yaw_gear_flu = -yaw_sign * vehicle.k_yaw_m
        # The motor lag lives in MuJoCo: act is the rotor thrust, act' = (ctrl - act) / tau.
        # dyntype "filter", not "filterexact": under RK4, MuJoCo 4.1 advances a filterexact act
        # with the exact formula on the RK4-averaged slope (3 % short after 3 steps at tau 15 ms,
        # measured), while RK4 on the plain filter is exact to ~1e-8 per step.
        actuators.append(
            f'    <general name="motor{k}" site="rotor{k}" gear="{_vec(0, 0, 1, 0, 0, yaw_gear_flu)}" '
            f'dyntype="filter" dynprm="{_f(vehicle.motor_tau_s)}" gainprm="1" '
            f'ctrllimited="true" ctrlrange="0 {_f(vehicle.thrust_max_n)}"/>\n'
        )
    # Linear body-axis drag in C: a site at the frame CoM and one actuator per FLU axis,
    # force = c (ctrl - v_axis), ctrl = the wind along that axis (m/s). FRD and FLU diagonals agree.
    for axis, (name, c) in enumerate(zip(DRAG_AXES, vehicle.drag_coeff)):
        gear = [0.0] * 6
        gear[axis] = 1.0
        actuators.append(
            f'    <general name="{name}" site="com" gear="{_vec(*gear)}" gainprm="{_f(c)}" '
            f'biastype="affine" biasprm="0 0 {_f(-c)}"/>\n'
        )

    # Linear air drag on every payload mass in C, F = -drag (v - wind), world axes: a site at
    # the mass and one actuator per world ENU axis, measured against the world site "ref" (a
    # site transmission with a refsite acts and measures along the refsite's axes), force =
    # c (ctrl - v_axis) with ctrl the wind. MuJoCo evaluates it at every RK4 stage.
    n_masses = {"none": 0, "single": 1, "double": 2}[payload.kind] if payload.drag_ns_m > 0 else 0
    for k in range(1, n_masses + 1):
        c = payload.drag_ns_m
        for axis, name in enumerate(PAYLOAD_DRAG_AXES):
            gear = [0.0] * 6
            gear[axis] = 1.0
            actuators.append(
                f'    <general name="pdrag{k}_{name}" site="mass{k}" refsite="ref" gear="{_vec(*gear)}" '
                f'gainprm="{_f(c)}" biastype="affine" biasprm="0 0 {_f(-c)}"/>\n'
            )

    payload_xml = ""
    hook_z = -payload.hook_below_m  # the hook, below the CoM on the body's down axis
    if payload.kind == "single":
        payload_xml = _link_xml(1, payload.mass_kg, payload.length_m, payload.damping_nms, "", "      ", hook_z)
    elif payload.kind == "double":
        # Link 2's pivot is mass 1: its body sits l1 down link 1.
        inner = _link_xml(2, payload.mass2_kg, payload.length2_m, payload.damping_nms, "", "        ",
                          -payload.length_m)
        payload_xml = _link_xml(1, payload.mass_kg, payload.length_m, payload.damping_nms, inner, "      ", hook_z)

    arm_geoms = (
        f'      <geom name="arm13" type="capsule" fromto="{_vec(a, a, 0, -a, -a, 0)}"'
        ' size="0.008" rgba="0.3 0.3 0.3 1"/>\n'
        f'      <geom name="arm24" type="capsule" fromto="{_vec(a, -a, 0, -a, a, 0)}"'
        ' size="0.008" rgba="0.3 0.3 0.3 1"/>\n'
    )

    floor = legs = ""
    contact = '    <flag contact="disable"/>\n'
    if ground:
        contact = ""
        floor = '    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1" rgba="0.4 0.5 0.4 1"/>\n'
        lz = -(LEG_HEIGHT_M - _LEG_R)
        legs = "".join(
            f'      <geom name="leg{k}" type="sphere" pos="{_vec(sx * a, sy * a, lz)}" size="{_f(_LEG_R)}" '
            'contype="1" conaffinity="1" friction="1 0.005 0.0001" rgba="0.2 0.2 0.2 1"/>\n'
            for k, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1)), start=1))
    return (
        f'<mujoco model="{vehicle.name}_{payload.kind}">\n'
        '  <compiler angle="radian" inertiafromgeom="false"/>\n'
        f'  <option timestep="{_f(physics_dt_s)}" gravity="0 0 {_f(-GRAVITY_MPS2)}" integrator="RK4">\n'
        f"{contact}"
        '  </option>\n'
        '  <default>\n'
        '    <geom contype="0" conaffinity="0"/>\n'
        '  </default>\n'
        '  <worldbody>\n'
        '    <light pos="0 0 10" dir="0 0 -1"/>\n'
        f"{floor}"
        '    <site name="ref" pos="0 0 0" size="0.001"/>\n'
        f'    <body name="frame" pos="{_vec(*pos_enu)}" quat="{_vec(*quat_enu)}">\n'
        f"{joint_xml}"
        f'      <inertial pos="0 0 0" mass="{_f(vehicle.mass_kg)}" diaginertia="{_vec(ixx, iyy, izz)}"/>\n'
        f"{arm_geoms}{legs}"
        f'      <geom name="hub" type="box" size="{_vec(0.3 * a, 0.2 * a, 0.02)}" rgba="0.8 0.1 0.1 1"/>\n'
        f"{''.join(rotors)}"
        '      <site name="com" pos="0 0 0" size="0.002"/>\n'
        f"{payload_xml}"
        "    </body>\n"
        "  </worldbody>\n"
        "  <actuator>\n"
        f"{''.join(actuators)}"
        "  </actuator>\n"
        "</mujoco>\n"
    )
