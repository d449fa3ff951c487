"""Tests of rig/physics: pendulum frequencies against theory, signs and frames, errors,
determinism, wind and sensor noise.

Frequencies are measured from linearly interpolated zero crossings of the swing angle over
>= 10 periods. Initial amplitudes are 3 deg, where the pendulum's amplitude-dependent
frequency shift is theta0^2 / 16 ~ 0.02 %, so the 1 % (single) and 2 % (double) tolerances
test the model (mass distribution, pivot, coupling), not the integrator or the small-angle
approximation.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.linalg import eigh

from rig.analysis.metrics import growth_rate
from rig.errors import PhysicsError
from rig.geometry import quat_from_rotvec, quat_mul
from rig.physics import GRAVITY_MPS2 as G
from rig.physics import (
    VEHICLES,
    Payload,
    Plant,
    SensorNoise,
    Wind,
    build_mjcf,
    hover_thrust,
)
from rig.physics.frames import (
    enu_to_ned,
    quat_from_euler,
    quat_mujoco_to_ned,
    quat_ned_to_mujoco,
    quat_to_rotmat,
)

HONEYBEE = VEHICLES["honeybee"]
AMP = math.radians(3.0)


# ----------------------------------------------------------------------------- helpers
def zero_crossing_omega(t: np.ndarray, x: np.ndarray) -> float:
    """Angular frequency (rad/s) from linearly interpolated zero crossings."""
    s = np.signbit(x)
    i = np.nonzero(s[1:] != s[:-1])[0]
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    assert len(tc) >= 21, "need >= 10 periods"
    return math.pi * (len(tc) - 1) / (tc[-1] - tc[0])


def record_swing(plant: Plant, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Hold motors at hover, return (t, swing_n) sampled every physics step."""
    n = int(duration_s / plant.physics_dt_s)
    t, x = np.empty(n), np.empty(n)
    u = [plant.hover_cmd] * 4
    for k in range(n):
        plant.step(u)
        s = plant.state()
        t[k], x[k] = s.t_ns * 1e-9, s.swing_n
    return t, x


def periods(omega: float, count: float = 11.0) -> float:
    return count * 2.0 * math.pi / omega


# ----------------------------------------------------------------------------- parameters
def test_vehicle_and_payload_parameters() -> None:
    assert HONEYBEE.mass_kg == 0.66 and HONEYBEE.thrust_max_n == 6.85
    assert HONEYBEE.inertia_kgm2 == (9.305e-4, 1.326e-3, 1.95e-3)
    # conventions.md: (M + m) g / (4 T_max)
    assert hover_thrust(HONEYBEE, Payload("single")) == pytest.approx(0.86 * 9.81 / (4 * 6.85), rel=1e-12)
    assert hover_thrust(HONEYBEE, Payload("none")) == pytest.approx(0.66 * 9.81 / (4 * 6.85), rel=1e-12)
    assert hover_thrust(HONEYBEE, Payload("double")) == pytest.approx(0.96 * 9.81 / (4 * 6.85), rel=1e-12)
    assert 0.4 < hover_thrust(VEHICLES["heavy_x"], Payload("single")) < 0.5
    with pytest.raises(ValueError):
        Payload("triple")  # type: ignore[arg-type]  # a bad value on purpose


def test_mjcf_has_no_collisions_and_right_masses() -> None:
    for kind in ("none", "single", "double"):
        model = mujoco.MjModel.from_xml_string(build_mjcf(HONEYBEE, Payload(kind), 0.001))
        assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
        assert model.opt.timestep == 0.001
        n_masses = {"none": 0, "single": 1, "double": 2}[kind]
        # four motors, three body-axis drag actuators, three world-axis drag actuators per mass
        assert model.nu == 7 + 3 * n_masses
        assert model.na == 4  # the motors' lag filters: the actual thrusts
        total = HONEYBEE.mass_kg + Payload(kind).total_mass_kg
        assert float(model.body_mass.sum()) == pytest.approx(total, rel=1e-12)


# ----------------------------------------------------------------------------- frequencies
@pytest.mark.parametrize(("m", "l"), [(0.2, 0.5), (0.1, 1.0), (0.5, 0.3)])
def test_single_pendulum_free_floating_frequency(m: float, l: float) -> None:
    # Attitude locked, constant vertical thrust (M + m) g: the frame is force-driven, so
    # omega^2 = (g / l) (M + m) / M. Tolerance 1 % (brief); measured error is ~0.02 %.
    plant = Plant(HONEYBEE, Payload("single", m, l), lock_attitude=True)
    plant.reset(swing_n_rad=AMP)
    M = HONEYBEE.mass_kg
    w_th = math.sqrt(G / l * (M + m) / M)
    t, x = record_swing(plant, periods(w_th))
    assert zero_crossing_omega(t, x) == pytest.approx(w_th, rel=0.01)


def test_single_pendulum_free_frame_no_attitude_lock() -> None:
    # Fully free frame (freejoint), no cable damping: the cable force passes through the CoM,
    # so the frame stays level and the free-floating formula holds. Tolerance 1 %.
    m, l = 0.2, 0.5
    plant = Plant(HONEYBEE, Payload("single", m, l, damping_nms=0.0, drag_ns_m=0.0))
    plant.reset(swing_e_rad=AMP)
    M = HONEYBEE.mass_kg
    w_th = math.sqrt(G / l * (M + m) / M)
    n = int(periods(w_th) / plant.physics_dt_s)
    t, x = np.empty(n), np.empty(n)
    for k in range(n):
        plant.step([plant.hover_cmd] * 4)
        s = plant.state()
        t[k], x[k] = s.t_ns * 1e-9, s.swing_e
    assert zero_crossing_omega(t, x) == pytest.approx(w_th, rel=0.01)
    assert abs(w_th - 5.056) < 1e-3  # thesis worked check
    s = plant.state()
    assert np.allclose(s.quat, [1, 0, 0, 0], atol=1e-9)  # no torque on the frame


@pytest.mark.parametrize(("m", "l"), [(0.2, 0.5), (0.1, 1.0), (0.5, 0.3)])
def test_single_pendulum_fixed_pivot_frequency(m: float, l: float) -> None:
    # Frame welded to the world: omega^2 = g / l. Tolerance 1 %; measured ~0.014 %.
    plant = Plant(HONEYBEE, Payload("single", m, l), fixed_frame=True)
    plant.reset(swing_n_rad=AMP)
    w_th = math.sqrt(G / l)
    t, x = record_swing(plant, periods(w_th))
    assert zero_crossing_omega(t, x) == pytest.approx(w_th, rel=0.01)


@pytest.mark.parametrize(("m1", "l1", "m2", "l2"), [(0.2, 0.5, 0.1, 0.6), (0.13, 0.325, 0.07, 0.5)])
@pytest.mark.parametrize("mode", [0, 1])
def test_double_pendulum_fixed_pivot_modes(m1: float, l1: float, m2: float, l2: float, mode: int) -> None:
    # Thesis quartic: m1 l1 l2 w^4 - (m1 + m2) g (l1 + l2) w^2 + (m1 + m2) g^2 = 0.
    # Each mode is excited from its linear eigenvector (absolute link angles), largest angle
    # 3 deg, no damping (the quartic is undamped). Tolerance 2 % (brief); the fast mode shows
    # ~0.2 % from the larger relative link angle (amplitude nonlinearity).
    roots = np.sort(np.roots([m1 * l1 * l2, -(m1 + m2) * G * (l1 + l2), (m1 + m2) * G * G]).real)
    w_th = math.sqrt(roots[mode])
    mass = np.array([[(m1 + m2) * l1 * l1, m2 * l1 * l2], [m2 * l1 * l2, m2 * l2 * l2]])
    stiff = np.diag([(m1 + m2) * G * l1, m2 * G * l2])
    ev, vecs = eigh(stiff, mass)
    assert math.sqrt(ev[mode]) == pytest.approx(w_th, rel=1e-9)  # quartic == linearization
    v = vecs[:, mode] / np.abs(vecs[:, mode]).max() * AMP
    plant = Plant(HONEYBEE, Payload("double", m1, l1, 0.0, m2, l2), fixed_frame=True)
    plant.reset(swing_n_rad=float(v[0]), swing2_n_rad=float(v[1]))
    t, x = record_swing(plant, periods(w_th))
    assert zero_crossing_omega(t, x) == pytest.approx(w_th, rel=0.02)


# ----------------------------------------------------------------------------- hover, motors
@pytest.mark.parametrize(("vehicle", "kind"), [("honeybee", "single"), ("honeybee", "none"), ("honeybee", "double"),
                                               ("heavy_x", "single")])
def test_hover_is_an_equilibrium(vehicle: str, kind: str) -> None:
    # Open loop at hover thrust: reset() is an exact equilibrium, so 2 s drift < 1 cm.
    plant = Plant(VEHICLES[vehicle], Payload(kind))
    s0 = plant.state()
    assert np.allclose(s0.motor_thrust_n, plant.hover_cmd * VEHICLES[vehicle].thrust_max_n)
    plant.step([plant.hover_cmd] * 4, n=2000)
    s = plant.state()
    assert s.t_ns == 2_000_000_000
    assert abs(s.pos_ned[2] - s0.pos_ned[2]) < 0.01
    assert np.linalg.norm(s.pos_ned - s0.pos_ned) < 0.01
    assert np.linalg.norm(s.omega_frd) < 1e-6
    assert np.linalg.norm(s.acc_ned) < 1e-6


@pytest.mark.parametrize(
    ("motor", "signs"),
    # (roll, pitch, yaw) rate signs from conventions.md: left motors (2, 3) roll +,
    # front motors (1, 3) pitch + (nose up), CCW motors (1, 2) yaw +.
    [(1, (-1, 1, 1)), (2, (1, -1, 1)), (3, (1, 1, -1)), (4, (-1, -1, -1))],
)
def test_motor_effect_on_body_rates(motor: int, signs: tuple[int, int, int]) -> None:
    veh = HONEYBEE
    plant = Plant(veh, Payload("none"))
    u = np.full(4, plant.hover_cmd)
    u[motor - 1] += 0.05
    impulse = 0.0  # integral of the extra thrust of `motor` (N s), from the lagged thrust
    hover_n = plant.hover_cmd * veh.thrust_max_n
    before = hover_n
    for _ in range(20):
        plant.step(u)
        after = plant.state().motor_thrust_n[motor - 1]
        # trapezoid: the lag is continuous in time (MuJoCo integrates it with the body)
        impulse += (0.5 * (before + after) - hover_n) * plant.physics_dt_s
        before = after
    omega = plant.state().omega_frd
    assert tuple(int(np.sign(w)) for w in omega) == signs
    # Magnitudes: roll -y T, pitch x T, yaw k T (2 % tolerance: gyroscopic coupling and the
    # small attitude change over 20 ms are second order).
    a = veh.arm_length_m / math.sqrt(2)
    expected = np.array([a, a, veh.k_yaw_m]) * impulse / np.array(veh.inertia_kgm2)
    assert np.allclose(np.abs(omega), expected, rtol=0.02)


def test_motor_lag_is_exact_first_order() -> None:
    # The lag is MuJoCo's actuator filter, T' = (T_cmd - T) / tau, integrated by RK4 with the
    # body: its step response is 1 - exp(-t / tau) up to RK4's truncation of exp(-dt / tau),
    # (dt / tau)^5 / 120 = 6.6e-9 per step at tau 15 ms, i.e. 1e-7 after 15 steps (measured
    # 1.01e-7 of the response); tolerance 2e-7 of the response.
    veh = HONEYBEE
    for n_calls, n in ((1, 15), (15, 1), (5, 3)):  # one nstep call or many: the same physics
        plant = Plant(veh, Payload("none"))
        t0 = plant.hover_cmd * veh.thrust_max_n
        for _ in range(n_calls):
            plant.step([1.0, 0.0, 2.0, -1.0], n=n)  # clipped to [0, 1]
        f = 1.0 - math.exp(-15 * plant.physics_dt_s / veh.motor_tau_s)
        target = np.array([1.0, 0.0, 1.0, 0.0]) * veh.thrust_max_n
        response = (plant.state().motor_thrust_n - t0) / (target - t0)
        assert np.allclose(response, f, rtol=2e-7, atol=0)


def test_nstep_equals_single_steps() -> None:
    # step(cmd, n) runs mj_step(nstep=n) in C; n calls of step(cmd, 1) must give the same
    # trajectory bit for bit (no wind: the held body-axis wind is zero either way).
    a = Plant(HONEYBEE, Payload("single"))
    b = Plant(HONEYBEE, Payload("single"))
    a.reset(swing_n_rad=0.1)
    b.reset(swing_n_rad=0.1)
    u = np.full(4, a.hover_cmd) + [0.02, -0.01, 0.0, 0.01]
    for _ in range(50):
        a.step(u, n=4)
        for _ in range(4):
            b.step(u)
    sa, sb = a.state(), b.state()
    assert sa.t_ns == sb.t_ns == 200_000_000
    for name in ("pos_ned", "vel_ned", "quat", "omega_frd", "acc_ned", "motor_thrust_n"):
        assert np.array_equal(getattr(sa, name), getattr(sb, name)), name


def test_free_fall_acceleration_is_kinematic() -> None:
    plant = Plant(HONEYBEE, Payload("none"))
    plant.step([0, 0, 0, 0], n=300)  # thrust decays to ~0 (tau = 15 ms)
    s = plant.state()
    assert s.vel_ned[2] > 2.0
    # +g down (no gravity removed) less the body-z drag; state() uses the current drag, so
    # this holds to the residual thrust exp(-20) T_hover ~ 3e-8 m/s^2.
    expected = G - HONEYBEE.drag_coeff[2] * s.vel_ned[2] / HONEYBEE.mass_kg
    assert s.acc_ned == pytest.approx([0, 0, expected], abs=1e-6)


# ----------------------------------------------------------------------------- frames, signs
def test_quaternion_30deg_pitch_maps_body_x() -> None:
    th = math.radians(30)
    q = quat_from_euler(0.0, th, 0.0)
    assert quat_to_rotmat(q) @ [1, 0, 0] == pytest.approx([math.cos(th), 0, -math.sin(th)], abs=1e-12)
    # Through the plant: put MuJoCo's frame at that attitude, read it back.
    plant = Plant(HONEYBEE, Payload("none"))
    plant.data.qpos[3:7] = quat_ned_to_mujoco(q)
    mujoco.mj_forward(plant.model, plant.data)
    # MuJoCo sees the nose (FLU x) pointing North and up: ENU (0, cos, +sin).
    assert plant.data.xmat[plant._frame_id].reshape(3, 3) @ [1, 0, 0] == pytest.approx(
        [0, math.cos(th), math.sin(th)], abs=1e-12
    )
    s = plant.state()
    assert quat_to_rotmat(s.quat) @ [1, 0, 0] == pytest.approx([math.cos(th), 0, -math.sin(th)], abs=1e-12)


def test_quaternion_conversion_matches_matrices() -> None:
    rng = np.random.default_rng(3)
    p = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], dtype=float)  # ENU <-> NED
    qm = np.diag([1.0, -1.0, -1.0])  # FLU <-> FRD
    for _ in range(20):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        r_ned = quat_to_rotmat(quat_mujoco_to_ned(q))
        assert r_ned == pytest.approx(p @ quat_to_rotmat(q) @ qm, abs=1e-12)
        back = quat_ned_to_mujoco(quat_mujoco_to_ned(q))
        assert quat_to_rotmat(back) == pytest.approx(quat_to_rotmat(q), abs=1e-12)
    assert enu_to_ned(np.array([1.0, 2.0, 3.0])).tolist() == [2.0, 1.0, -3.0]


def test_swing_angle_signs_and_rates() -> None:
    plant = Plant(HONEYBEE, Payload("single"), fixed_frame=True)
    d = plant.data
    # Hinge "cable1_f" moves the mass to the frame's front = North at reset heading.
    d.qpos[plant._link_qadr[0][1]] = 0.1
    mujoco.mj_forward(plant.model, d)
    s = plant.state()
    assert s.swing_n == pytest.approx(0.1, abs=1e-12) and abs(s.swing_e) < 1e-12
    assert s.payload_pos_ned[0] > s.pos_ned[0] and s.payload_pos_ned[2] > s.pos_ned[2]
    # reset() with angles round-trips; East displacement -> swing_e > 0.
    plant.reset(swing_n_rad=-0.2, swing_e_rad=0.15)
    s = plant.state()
    assert (s.swing_n, s.swing_e) == pytest.approx((-0.2, 0.15), abs=1e-12)
    assert s.payload_pos_ned[1] > s.pos_ned[1] and s.payload_pos_ned[0] < s.pos_ned[0]
    assert np.linalg.norm(s.payload_pos_ned - s.pos_ned) == pytest.approx(0.5, rel=1e-12)
    # Swing rates agree with the finite difference of the angles (free frame, both axes).
    plant = Plant(HONEYBEE, Payload("single"), lock_attitude=True)
    plant.reset(swing_n_rad=0.2, swing_e_rad=0.1)
    angles, rates = [], []
    for _ in range(400):
        plant.step([plant.hover_cmd] * 4)
        s = plant.state()
        angles.append((s.swing_n, s.swing_e))
        rates.append((s.swing_rate_n, s.swing_rate_e))
    fd = np.gradient(np.array(angles), plant.physics_dt_s, axis=0)[1:-1]
    # central difference error ~ w^2 dt^2 / 6 * rate: 1e-4 relative at most
    assert np.allclose(fd, np.array(rates)[1:-1], atol=1e-4 * np.abs(rates).max())


def test_acceleration_matches_velocity_derivative() -> None:
    plant = Plant(HONEYBEE, Payload("single"), lock_attitude=True)
    plant.reset(swing_n_rad=0.2)
    vel, acc = [], []
    for _ in range(300):
        plant.step([plant.hover_cmd] * 4)
        s = plant.state()
        vel.append(s.vel_ned)
        acc.append(s.acc_ned)
    fd = np.gradient(np.array(vel), plant.physics_dt_s, axis=0)[1:-1]
    assert np.abs(np.array(acc)).max() > 0.1
    assert np.allclose(fd, np.array(acc)[1:-1], atol=1e-3 * np.abs(acc).max())


# ----------------------------------------------------------------------------- errors
def test_nan_command_raises() -> None:
    plant = Plant(HONEYBEE, Payload("single"))
    for bad in ([math.nan, 0.3, 0.3, 0.3], [0.3, math.inf, 0.3, 0.3]):
        with pytest.raises(PhysicsError, match="non-finite motor command"):
            plant.step(bad)
    with pytest.raises(PhysicsError, match="4 values"):
        plant.step([0.3, 0.3, 0.3])


def test_bad_state_raises() -> None:
    plant = Plant(HONEYBEE, Payload("single"))
    plant.step([plant.hover_cmd] * 4, n=10)
    plant.data.qvel[0] = math.nan
    with pytest.raises(PhysicsError, match=r"^physics: .*t=0\.010 s") as err:
        plant.step([plant.hover_cmd] * 4)
    assert "\n" not in str(err.value)
    plant.reset()
    plant.data.qvel[3] = 1e5  # absurd body rate (rad/s), below MuJoCo's own 1e10 limit
    with pytest.raises(PhysicsError, match="absurd state"):
        plant.step([plant.hover_cmd] * 4)
    plant.reset()
    plant.data.qpos[2] = 1e12  # huge: MuJoCo's own check fires
    with pytest.raises(PhysicsError, match="BADQPOS"):
        plant.step([plant.hover_cmd] * 4)
    plant.reset()
    plant.step([plant.hover_cmd] * 4)  # usable again after reset


# ----------------------------------------------------------------------------- determinism
def _trajectory(seed: int) -> np.ndarray:
    plant = Plant(HONEYBEE, Payload("single"), wind=Wind((1.0, -0.5, 0.0), 0.8, 1.0, seed=seed))
    noise = SensorNoise(0.01, 0.02, 0.003, 0.01, 0.005, seed=seed)
    rows = []
    u = np.full(4, plant.hover_cmd)
    for k in range(200):
        plant.step(u + 0.01 * math.sin(k / 10), n=5)
        s = noise.apply(plant.state())
        rows.append(np.concatenate([s.pos_ned, s.vel_ned, s.quat, s.omega_frd, s.acc_ned, [s.swing_n, s.swing_e]]))
    return np.array(rows)


def test_determinism_with_gusts_and_noise() -> None:
    a, b = _trajectory(5), _trajectory(5)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _trajectory(6))
    # reset() reproduces the same run on the same plant (wind stream restarts).
    plant = Plant(HONEYBEE, Payload("single"), wind=Wind((0, 0, 0), 1.0, seed=1))
    plant.step([plant.hover_cmd] * 4, n=500)
    first = plant.state().pos_ned
    plant.reset()
    plant.step([plant.hover_cmd] * 4, n=500)
    assert np.array_equal(first, plant.state().pos_ned)


def test_state_arrays_do_not_alias() -> None:
    plant = Plant(HONEYBEE, Payload("double"), lock_attitude=False)
    plant.reset(swing_n_rad=0.1)
    s = plant.state()
    buffers = [plant.data.qpos, plant.data.qvel, plant.data.qacc, plant.data.xpos, plant.data.xquat,
               plant.data.xipos, plant.data.ctrl, plant.data.act]
    arrays = [s.pos_ned, s.vel_ned, s.quat, s.omega_frd, s.acc_ned, s.payload_pos_ned, s.motor_thrust_n,
              s.payload2_pos_ned]
    for arr in arrays:
        assert not any(np.shares_memory(arr, buf) for buf in buffers)
    ref = plant.state()
    for arr in arrays:
        arr[:] = 1234.0
    again = plant.state()
    for name in ("pos_ned", "vel_ned", "quat", "omega_frd", "acc_ned", "payload_pos_ned", "motor_thrust_n"):
        assert np.array_equal(getattr(ref, name), getattr(again, name))
    t2 = plant.state()
    assert not np.shares_memory(t2.pos_ned, again.pos_ned)


# ----------------------------------------------------------------------------- wind, noise
def test_wind_drag_force_sign() -> None:
    # Vehicle held (fixed frame), 2 m/s wind from the South (blowing North): drag pushes North,
    # F = drag_coeff_x * 2 m/s (nose North, so body x = North).
    plant = Plant(HONEYBEE, Payload("single"), fixed_frame=True, wind=Wind((2.0, 0.0, 0.0)))
    plant.step([plant.hover_cmd] * 4)
    assert plant.aero_force_ned == pytest.approx([HONEYBEE.drag_coeff[0] * 2.0, 0, 0], abs=1e-12)
    # Free vehicle at hover: accelerates North, drag force falls as it catches up with the air.
    plant = Plant(HONEYBEE, Payload("none"), wind=Wind((2.0, 0.0, 0.0)))
    plant.step([plant.hover_cmd] * 4)
    f0 = plant.aero_force_ned[0]
    s = plant.state()
    assert f0 > 0 and s.acc_ned[0] > 0
    plant.step([plant.hover_cmd] * 4, n=500)
    s = plant.state()
    assert s.vel_ned[0] > 0 and 0 < plant.aero_force_ned[0] < f0
    # Moving through still air, drag opposes the velocity (rotated frame: body-axis drag).
    plant = Plant(HONEYBEE, Payload("none"))
    plant.data.qvel[0:3] = [1.0, 0.0, 0.0]  # 1 m/s East (MuJoCo ENU)
    plant.step([plant.hover_cmd] * 4)
    f = plant.aero_force_ned  # at the current state: the velocity after the step
    v_e = plant.state().vel_ned[1]
    assert 0.999 < v_e < 1.0  # the drag slowed it a little
    assert f[1] == pytest.approx(-HONEYBEE.drag_coeff[1] * v_e, rel=1e-9) and abs(f[0]) < 1e-12


def test_nstep_is_single_steps_in_a_steady_wind() -> None:
    # step(cmd, n) is n calls of step(cmd), bit for bit, also where the wind in body axes
    # turns with the attitude: a steady 3.6 m/s wind and a vehicle yawing at ~0.2 rad/s.
    a = Plant(HONEYBEE, Payload("single"), wind=Wind((3.0, -2.0, 0.0)))
    b = Plant(HONEYBEE, Payload("single"), wind=Wind((3.0, -2.0, 0.0)))
    u = np.full(4, a.hover_cmd) + [0.001, 0.001, -0.001, -0.001]  # a yaw torque: the heading turns
    for _ in range(250):
        a.step(u, 4)
        for _ in range(4):
            b.step(u)
    sa, sb = a.state(), b.state()
    assert abs(sa.omega_frd[2]) > 0.1 and np.linalg.norm(sa.vel_ned) > 0.3
    assert np.array_equal(sa.vel_ned, sb.vel_ned) and np.array_equal(sa.pos_ned, sb.pos_ned)
    assert np.array_equal(a.data.qpos, b.data.qpos) and np.array_equal(a.data.qvel, b.data.qvel)


def test_payload_drag_damps_a_fixed_pivot_swing() -> None:
    # Point mass m on a welded frame with linear air drag b and no joint damping:
    # theta'' = -(g / l) theta - (b / m) theta', so the envelope decays at sigma = -b / (2 m).
    # A joint damping c = b l^2 gives the same sigma. Tolerance 0.5 % (measured: 0.003 % for
    # both; the drag is an actuator MuJoCo evaluates at every RK4 stage, and the point mass
    # has a tiny rotational inertia, 1e-5 m l^2).
    m, l, b = 0.2, 0.5, 0.04
    plant = Plant(HONEYBEE, Payload("single", m, l, damping_nms=0.0, drag_ns_m=b), fixed_frame=True)
    plant.reset(swing_n_rad=AMP)
    t, x = record_swing(plant, periods(math.sqrt(G / l)))
    assert growth_rate(t, x) == pytest.approx(-b / (2 * m), rel=0.005)
    joint = Plant(HONEYBEE, Payload("single", m, l, damping_nms=b * l * l, drag_ns_m=0.0),
                  fixed_frame=True)
    joint.reset(swing_n_rad=AMP)
    tj, xj = record_swing(joint, periods(math.sqrt(G / l)))
    assert growth_rate(tj, xj) == pytest.approx(-b / (2 * m), rel=0.005)
    # The default payload is a cable: the thesis's damping magnitude as drag, no joint torque.
    assert Payload().drag_ns_m == 0.012 and Payload().damping_nms == 0.0


def test_payload_drag_leans_the_cable_downwind() -> None:
    # Welded frame, 2 m/s wind blowing North, drag b on the mass: at rest the cable leans North
    # by tan(theta) = b w / (m g). The drag itself damps the start-up swing (sigma = -b / 2m =
    # -1 1/s), so after 12 s the residual is ~exp(-12) of the 22 deg step. Tolerance 0.01 %
    # (measured 0.0006 %).
    m, l, b, w = 0.2, 0.5, 0.4, 2.0
    plant = Plant(HONEYBEE, Payload("single", m, l, damping_nms=0.0, drag_ns_m=b),
                  fixed_frame=True, wind=Wind((w, 0.0, 0.0)))
    plant.step([plant.hover_cmd] * 4, n=12000)
    s = plant.state()
    assert s.swing_n == pytest.approx(math.atan(b * w / (m * G)), rel=1e-4)
    assert abs(s.swing_e) < 1e-9
    with pytest.raises(ValueError, match="drag_ns_m"):
        Payload(drag_ns_m=-1.0)


def test_payload_drag_leans_both_links_of_a_double_pendulum() -> None:
    # The same with drag b on both masses: at rest the lower link leans by tan(theta2) =
    # b w / (m2 g), the upper one by tan(theta1) = 2 b w / ((m1 + m2) g) (it carries both drags
    # and both weights). Absolute angles of each link from the vertical, NED. Tolerance 0.1 %
    # (measured 2e-9: the double pendulum is damped by both drags and settles within 20 s).
    m1, l1, m2, l2, b, w = 0.2, 0.5, 0.1, 0.6, 0.3, 2.0
    plant = Plant(HONEYBEE, Payload("double", m1, l1, damping_nms=0.0, mass2_kg=m2, length2_m=l2,
                                    drag_ns_m=b), fixed_frame=True, wind=Wind((w, 0.0, 0.0)))
    plant.step([plant.hover_cmd] * 4, n=20000)
    s = plant.state()
    assert s.payload2_pos_ned is not None
    d1 = s.payload_pos_ned - s.pos_ned
    d2 = s.payload2_pos_ned - s.payload_pos_ned
    assert math.atan2(d1[0], d1[2]) == pytest.approx(math.atan(2 * b * w / ((m1 + m2) * G)), rel=1e-3)
    assert math.atan2(d2[0], d2[2]) == pytest.approx(math.atan(b * w / (m2 * G)), rel=1e-3)


def test_wind_gust_statistics() -> None:
    # OU gusts: stationary std and lag-tau autocorrelation exp(-1); 10 % tolerance for
    # 2000 correlation times of data.
    wind = Wind((1.0, 0.0, 0.0), gust_std_mps=0.5, gust_tau_s=0.5, seed=4)
    dt = 0.05
    w = np.array([wind.velocity(dt) for _ in range(20000)])
    assert w.mean(axis=0) == pytest.approx([1.0, 0.0, 0.0], abs=0.06)
    assert w.std(axis=0) == pytest.approx([0.5] * 3, rel=0.1)
    g = w[:, 1] - w[:, 1].mean()
    lag = int(0.5 / dt)
    rho = float(np.dot(g[:-lag], g[lag:]) / np.dot(g, g))
    assert rho == pytest.approx(math.exp(-1), abs=0.05)
    assert np.array_equal(Wind().velocity(0.001), [0.0, 0.0, 0.0])


def test_sensor_noise() -> None:
    plant = Plant(HONEYBEE, Payload("single"))
    plant.reset(swing_n_rad=0.1)
    s = plant.state()
    same = SensorNoise().apply(s)
    for name in ("pos_ned", "vel_ned", "quat", "omega_frd", "acc_ned", "payload_pos_ned", "motor_thrust_n"):
        assert np.array_equal(getattr(same, name), getattr(s, name))
        assert not np.shares_memory(getattr(same, name), getattr(s, name))
    assert (same.swing_n, same.swing_e, same.t_ns) == (s.swing_n, s.swing_e, s.t_ns)

    noise = SensorNoise(pos_m=0.01, vel_mps=0.02, att_rad=0.01, rate_radps=0.01, swing_rad=0.01, seed=2)
    before = s.pos_ned.copy()
    n = noise.apply(s)
    assert np.array_equal(s.pos_ned, before)  # input untouched
    assert not np.array_equal(n.pos_ned, s.pos_ned) and n.swing_n != s.swing_n
    assert np.linalg.norm(n.quat) == pytest.approx(1.0, abs=1e-12)
    # attitude error is a small rotation of ~att_rad size
    angle = 2 * math.acos(min(1.0, abs(float(np.dot(n.quat, s.quat)))))
    assert 0 < angle < 0.1
    # statistics: std close to the setting (10 % for 4000 samples)
    draws = np.array([noise.apply(s).pos_ned - s.pos_ned for _ in range(4000)])
    assert draws.std(axis=0) == pytest.approx([0.01] * 3, rel=0.1)


def _noisy_reference(n: SensorNoise, rng: np.random.Generator, s):  # type: ignore[no-untyped-def]  # a test helper
    """Sensor noise as one draw per quantity, numpy all the way (what SensorNoise did before
    it drew a sample's noise at once): the stream and the arithmetic it must still give."""
    pos, vel, quat, omega, acc = s.pos_ned, s.vel_ned, s.quat, s.omega_frd, s.acc_ned
    sw = [s.swing_n, s.swing_e, s.swing_rate_n, s.swing_rate_e]
    if n.pos_m > 0:
        pos = pos + n.pos_m * rng.standard_normal(3)
    if n.vel_mps > 0:
        vel = vel + n.vel_mps * rng.standard_normal(3)
    if n.att_rad > 0:
        q = quat_mul(quat, quat_from_rotvec(n.att_rad * rng.standard_normal(3)))
        q /= np.linalg.norm(q)
        quat = -q if q[0] < 0 else q
    if n.rate_radps > 0:
        omega = omega + n.rate_radps * rng.standard_normal(3)
    if n.acc_mps2 > 0:
        acc = acc + n.acc_mps2 * rng.standard_normal(3)
    for k, std in ((0, n.swing_rad), (2, n.swing_rate_radps)):
        if std > 0:
            d = std * rng.standard_normal(2)
            sw[k], sw[k + 1] = sw[k] + float(d[0]), sw[k + 1] + float(d[1])
    return [*(a.tobytes() for a in (pos, vel, quat, omega, acc)), *sw]


@pytest.mark.parametrize("stds", [
    dict(pos_m=0.005, vel_mps=0.01, att_rad=0.002, rate_radps=0.005, swing_rad=0.002),  # the profile's
    dict(pos_m=0.01, vel_mps=0.02, att_rad=0.003, rate_radps=0.01, swing_rad=0.005,
         swing_rate_radps=0.1, acc_mps2=0.3),
    dict(vel_mps=0.3, swing_rate_radps=0.1),
    dict(att_rad=1e-14),  # the small-angle branch of the rotation
])
def test_sensor_noise_is_one_draw_per_quantity_to_the_bit(stds: dict[str, float]) -> None:
    plant = Plant(HONEYBEE, Payload("single"))
    plant.reset(swing_n_rad=0.1, swing_e_rad=-0.05)
    noise, rng = SensorNoise(seed=4, **stds), np.random.default_rng(4)
    u = np.full(4, plant.hover_cmd)
    for k in range(300):
        plant.step(u + 0.02 * math.sin(k / 9), n=4)
        s = plant.state()
        got = noise.apply(s)
        assert [*(a.tobytes() for a in (got.pos_ned, got.vel_ned, got.quat, got.omega_frd,
                                        got.acc_ned)),
                got.swing_n, got.swing_e, got.swing_rate_n, got.swing_rate_e] == _noisy_reference(
                    noise, rng, s)


def test_hook_below_the_com_is_the_cable_pivot() -> None:
    # payload.hook_below_m = h: the cable hangs from a point h below the frame's CoM. On a welded
    # frame that point is a fixed pivot, so omega^2 = g / l (tolerance 1 %, as the fixed-pivot
    # test; measured 0.02 %), the mass rests h + l below the CoM, and the swing angle is the
    # cable's (hook to mass), not the CoM-to-mass direction.
    m, l, h = 0.2, 0.5, 0.05
    plant = Plant(HONEYBEE, Payload("single", m, l, drag_ns_m=0.0, hook_below_m=h), fixed_frame=True)
    s = plant.state()
    assert s.payload_pos_ned - s.pos_ned == pytest.approx([0.0, 0.0, h + l], abs=1e-12)
    plant.reset(swing_n_rad=AMP)
    s = plant.state()
    assert s.swing_n == pytest.approx(AMP, rel=1e-12)
    d = s.payload_pos_ned - s.pos_ned
    assert math.atan2(d[0], d[2]) < AMP  # seen from the CoM the cable looks steeper than it is
    w_th = math.sqrt(G / l)
    t, x = record_swing(plant, periods(w_th))
    assert zero_crossing_omega(t, x) == pytest.approx(w_th, rel=0.01)
    # Level hover, no swing: the hook hangs straight down, nothing tilts the frame.
    free = Plant(HONEYBEE, Payload("single", m, l, hook_below_m=h))
    free.step([free.hover_cmd] * 4, n=500)
    s = free.state()
    assert abs(s.swing_n) < 1e-9 and np.abs(s.omega_frd).max() < 1e-9
    with pytest.raises(ValueError, match="hook_below_m"):
        Payload(hook_below_m=-0.01)


def test_hook_swing_rate_is_the_cables() -> None:
    # A free frame rolling (differential thrust) with a hook 5 cm below the CoM: the hook moves
    # with omega x r, and swing_rate_e is the time derivative of the cable's swing_e (checked
    # against a central difference over 2 ms; tolerance 1 % of the rate, measured 0.01 %).
    plant = Plant(HONEYBEE, Payload("single", hook_below_m=0.05))
    u = plant.hover_cmd
    cmd = [u + 0.01, u - 0.01, u - 0.01, u + 0.01]
    plant.step(cmd, n=100)
    a = plant.state().swing_e
    plant.step(cmd)
    s = plant.state()
    plant.step(cmd)
    b = plant.state().swing_e
    assert abs(s.swing_rate_e) > 0.05
    assert s.swing_rate_e == pytest.approx((b - a) / 0.002, rel=0.01)
