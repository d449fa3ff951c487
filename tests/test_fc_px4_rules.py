"""PX4 behaviour a companion can tell apart: offboard setpoint validity, PX4's
failsafe setpoint, out-of-range setpoints, the allocator's sequential desaturation, the gyro
and D-term filters, and an fc stall on the real MuJoCo plant.

The validity and mixer cases are worked by hand from PX4's sources (PositionControl::update,
MulticopterPositionControl::generateFailsafeSetpoint, ControlAllocationSequentialDesaturation
with MC_AIRMODE 0); the mixer values are closed-form, checked to 1e-9 (float rounding only).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from test_fc_cascade import hb_params, hover_est

from rig.control.px4 import (
    FAILSAFE_SETPOINT,
    MIX_PITCH,
    MIX_ROLL,
    MIX_YAW,
    Estimate,
    FcParams,
    FlightController,
    G,
    LowPassFilter2p,
    Mode,
    PositionControl,
    Setpoint,
    mix_quad_x_detail,
    validity,
)
from rig.cores.fc import fc_params
from rig.cores.sim import build_plant
from rig.profile import load_profile

PROFILES = Path(__file__).resolve().parents[1] / "profiles"

NAN = float("nan")
INF = float("inf")
MS = 1_000_000
S2 = 1 / math.sqrt(2)
N3 = (NAN, NAN, NAN)


# ------------------------------------------------------------------ validity (PositionControl)

@pytest.mark.parametrize("pos, vel, acc, why", [
    # the thesis companion as PX4 needs it: North acc, East acc 0, altitude by position
    (N3, N3, (1.0, 0.0, NAN), "axis_uncontrolled"),
    ((NAN, NAN, -2.0), N3, (1.0, 0.0, NAN), ""),
    ((NAN, NAN, -2.0), (1.0, 0.0, NAN), N3, ""),          # PID pass-through, altitude by position
    (N3, (1.0, 0.0, 0.0), N3, ""),                          # altitude by vertical velocity
    (N3, (1.0, 0.0, 0.0), (0.1, 0.0, NAN), ""),             # velocity + acceleration feed-forward
    ((0.0, 0.0, -2.0), N3, N3, ""),                         # position only
    # pairs: x and y of each of position, velocity, acceleration both finite or both NaN
    (N3, N3, (1.0, NAN, 0.0), "xy_unpaired"),               # "North acceleration only"
    ((NAN, NAN, -2.0), N3, (1.0, NAN, NAN), "xy_unpaired"),
    (N3, (NAN, 1.0, 0.0), N3, "xy_unpaired"),
    ((1.0, NAN, -2.0), (0.0, 0.0, NAN), N3, "xy_unpaired"),  # a pair elsewhere does not excuse it
    # every axis needs at least one of position / velocity / acceleration
    (N3, (1.0, 0.0, NAN), N3, "axis_uncontrolled"),
    (N3, N3, N3, "axis_uncontrolled"),
    # out of range is not invalid
    (N3, (30.0, -40.0, 99.0), N3, ""),
    ((NAN, NAN, -2.0), N3, (1e6, -1e6, NAN), ""),
    # an infinite component is unset, as PX4_ISFINITE has it: it can unpair x and y, leave an
    # axis uncontrolled, or change nothing where another field controls the axis
    (N3, (INF, 0.0, 0.0), N3, "xy_unpaired"),
    ((NAN, NAN, -INF), (1.0, 0.0, NAN), N3, "axis_uncontrolled"),
    (N3, (1.0, 0.0, 0.0), (INF, -INF, NAN), ""),
    ((NAN, NAN, -2.0), (INF, INF, NAN), (1.0, 0.0, NAN), ""),
])
def test_validity_rules(pos, vel, acc, why) -> None:
    assert validity(pos, vel, acc) == why


def test_yaw_never_makes_a_setpoint_invalid() -> None:
    assert validity((NAN, NAN, -2.0), N3, (1.0, 0.0, NAN), yaw=INF) == ""
    assert validity((NAN, NAN, -2.0), N3, (1.0, 0.0, NAN), yaw=NAN) == ""


def test_infinite_component_flies_as_unset() -> None:
    """A setpoint with +-inf where the companion means "unused" flies exactly as the same
    setpoint with NaN there (motor for motor), and is not counted as rejected."""
    a, b = FlightController(hb_params()), FlightController(hb_params())
    ma = _stream(a, lambda t: Setpoint(velocity=(0.5, 0.0, INF), acceleration=(INF, -INF, NAN),
                                       position=(INF, NAN, -2.0), yaw=INF), 400)
    mb = _stream(b, lambda t: Setpoint(velocity=(0.5, 0.0, NAN), position=(NAN, NAN, -2.0)), 400)
    assert np.array_equal(np.array(ma), np.array(mb))
    assert a.rejected == {} and a.mode == Mode.OFFBOARD_VELOCITY


def _stream(fc: FlightController, sp_at, until_ms: int, est: Estimate | None = None) -> list[np.ndarray]:
    """250 Hz fc steps, setpoints every 20 ms from sp_at(t_ms) (None = send nothing)."""
    est = est or hover_est()
    out = []
    for t_ms in range(0, until_ms, 4):
        if t_ms % 20 == 0:
            sp = sp_at(t_ms)
            if sp is not None:
                fc.submit_setpoint(t_ms * MS, sp)
        out.append(fc.update(t_ms * MS, est))
    return out


def test_invalid_setpoint_flies_the_last_valid_one_for_200_ms_then_the_failsafe_setpoint() -> None:
    """From 1 s on the companion sends "North acceleration only" (invalid on PX4). PX4
    (MulticopterPositionControl, PR 25283) flies the last valid setpoint while the time is
    less than 200 ms after it: it came at 0.98 s, and the velocity loop runs every 12 ms (100 Hz
    on 4 ms samples), so the runs up to 1.176 s fly it - motor for motor what an fc that kept
    receiving it does (the failed first pass on the invalid setpoint has no finite velocity
    error, so it integrates nothing). From the run at 1.188 s on, PX4's failsafe setpoint
    (velocity 0 on every axis): stopping. The fc stays in offboard, reports it, counts the
    rejections; when the setpoints stop, offboard loss after COM_OF_LOSS_T."""
    good = Setpoint.accel(1.0, 0.0, z=-2.0)
    fc, ref = FlightController(hb_params()), FlightController(hb_params())
    m = _stream(fc, lambda t: good if t < 1000 else (Setpoint.accel(1.0) if t <= 2000 else None), 1188)
    mr = _stream(ref, lambda t: good, 1188)
    assert np.array_equal(np.array(m), np.array(mr))  # up to 1.184 s: the last valid one
    st = fc.status()
    assert st.setpoint_invalid and st.setpoint_flown == "fallback"
    assert st.acc_sp[0] == pytest.approx(1.0, abs=1e-12)
    fc.update(1188 * MS, hover_est())
    assert fc.status().setpoint_flown == "failsafe"
    _stream(fc, lambda t: None if t < 1200 else (Setpoint.accel(1.0) if t <= 2000 else None), 2000)
    st = fc.status()
    assert fc.mode == Mode.OFFBOARD_ACCEL and not fc.failsafe and st.setpoint_invalid
    assert st.setpoint_flown == "failsafe"
    assert st.vel_sp.tolist() == [0.0, 0.0, 0.0] and abs(st.acc_sp[0]) < 0.05  # stopping, not 1 m/s^2
    assert fc.rejected == {"xy_unpaired": 50}  # 1.0 .. 1.98 s
    kinds = [e.kind for e in fc.pop_events()]
    assert kinds.count("setpoint_rejected") == 1  # rate limited to one report per second
    # the last setpoint came at 1.98 s: offboard loss after COM_OF_LOSS_T, position hold
    est = hover_est()
    t = 2000
    while t < 4000:
        fc.update(t * MS, est)
        if fc.mode == Mode.FAILSAFE_HOLD:
            break
        t += 4
    assert 2980 < t <= 2984 and fc.failsafe


def test_failsafe_setpoint_after_the_fallback_is_the_explicit_one_with_xy_reset() -> None:
    """Past the 200 ms, each velocity-loop run is PX4's three passes: the invalid setpoint
    (fails), the same again (fails), PX4's failsafe setpoint (flies). "North acceleration
    only" sets no horizontal position or velocity, so the horizontal integrators are reset
    before the passes (resetIntegralXY), and the invalid passes have no finite velocity error:
    the fc flies what an fc fed the failsafe setpoint explicitly flies with its horizontal
    integrators zeroed at every run."""
    pos, vel, acc, yaw = FAILSAFE_SETPOINT
    explicit = Setpoint(position=pos, velocity=vel, acceleration=acc, yaw=yaw)
    fc, ref = FlightController(hb_params()), FlightController(hb_params())
    rng = np.random.default_rng(3)
    for t_ms in range(0, 600, 4):
        est = Estimate(np.array([0.0, 0.0, -2.0]) + 0.01 * rng.standard_normal(3),
                       0.1 * rng.standard_normal(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
        if t_ms % 20 == 0:
            fc.submit_setpoint(t_ms * MS, Setpoint.accel(1.0))
            ref.submit_setpoint(t_ms * MS, explicit)
        if t_ms % 12 == 0 and t_ms >= 24:  # a velocity-loop run in offboard (engaged at 20 ms)
            ref.pos_ctl.vel_pid.reset_xy()
        assert np.array_equal(fc.update(t_ms * MS, est), ref.update(t_ms * MS, est)), t_ms
    assert fc.status().setpoint_flown == "failsafe" and fc.pos_ctl.vel_pid.integ[2] != 0.0


def test_invalid_pass_integrates_as_px4_does() -> None:
    """PX4 runs PositionControl on the invalid setpoint first, and every pass integrates. A
    velocity setpoint with East unset (vel_x 0.5, altitude 2 m by position): the horizontal
    pair is NaN after constrainXY, the vertical error e_z = K_p,z (-2 - z) - v_z integrates in
    the failed pass and again in the fallback pass, which flies the last valid setpoint
    (vel (0.5, 0), altitude 2 m). Worked by hand from rest at z = -1.9 (10 cm low: e_z =
    K_p,z (-0.1 m) = -0.1 m/s): I_z = 2 Ki_z e_z dt (two passes), I_x = Ki_xy 0.5 dt (the
    fallback pass only; its thrust produces more than the requested horizontal acceleration
    while climbing, so no anti-windup), I_y = 0."""
    p = hb_params()
    pc = PositionControl(p, (0.0, 0.0, -1.9))
    good = ((NAN, NAN, -2.0), (0.5, 0.0, NAN), N3, NAN)
    bad = ((NAN, NAN, -2.0), (0.5, NAN, NAN), N3, NAN)
    dt = 0.01
    pc.update(dt, (0.0, 0.0, -1.9), (0.0, 0.0, 0.0), 0.0, bad, fallback=good)
    assert pc.outcome == "fallback"
    e_z = p.z_p * (-2.0 - -1.9)
    assert pc.vel_pid.integ[2] == pytest.approx(2 * p.z_vel_i * e_z * dt, rel=1e-12)
    assert pc.vel_pid.integ[0] == pytest.approx(p.xy_vel_i * 0.5 * dt, rel=1e-12)
    assert pc.vel_pid.integ[1] == 0.0
    assert pc.vel_sp == pytest.approx((0.5, 0.0, e_z), rel=1e-12)  # the fallback's, flown


def test_out_of_range_setpoints_are_flown_within_px4_limits() -> None:
    """PX4 takes finite setpoints of any size and limits them: acceleration by the tilt
    (MPC_TILTMAX_AIR 45 deg -> g tan 45 = g horizontal), velocity by MPC_XY_VEL_MAX 12 m/s
    (direction kept) and MPC_Z_VEL_MAX_UP 3 m/s."""
    fc = FlightController(hb_params())
    _stream(fc, lambda t: Setpoint.accel(25.0, 0.0, z=-2.0), 100)
    assert fc.rejected == {} and fc.mode == Mode.OFFBOARD_ACCEL
    assert fc.applied_acc_sp[0] == pytest.approx(G, abs=1e-6)
    assert fc.status().tilt_rad == pytest.approx(math.radians(45.0), abs=1e-9)
    fc = FlightController(hb_params())
    _stream(fc, lambda t: Setpoint.vel(30.0, 40.0, -10.0), 100)
    st = fc.status()
    assert fc.rejected == {} and fc.mode == Mode.OFFBOARD_VELOCITY
    assert st.vel_sp.tolist() == pytest.approx([12.0 * 0.6, 12.0 * 0.8, -3.0], abs=1e-12)


# ------------------------------------------------------------------ PositionControl details

def _vel_only(v: tuple[float, float, float]) -> tuple:
    return (N3, v, N3, NAN)


def test_anti_windup_does_not_wind_up_when_the_thrust_produces_more() -> None:
    """PX4 PR 19962: hold velocity (0.5, 0, -1) from rest for 2 s (the vehicle does not move).
    The climb raises the collective, so the tilted thrust produces more horizontal
    acceleration than requested; tracking anti-windup must then do nothing and the North
    integrator is Ki e t = 0.4 x 0.5 x 2 = 0.40 (the old unconditional form gave 1.19)."""
    pc = PositionControl(hb_params(), (0.0, 0.0, 0.0))
    for _ in range(200):
        pc.update(0.01, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, _vel_only((0.5, 0.0, -1.0)))
    assert pc.vel_pid.integ[0] == pytest.approx(0.40, abs=1e-12)
    assert pc.vel_pid.integ[1] == 0.0
    assert pc.vel_pid.integ[2] == pytest.approx(2.0 * -1.0 * 2.0, abs=1e-12)  # Ki_z e_z t


def test_anti_windup_acts_when_the_tilt_limit_cuts_the_acceleration() -> None:
    """One step from rest at velocity setpoint (12, 0) (MPC_XY_VEL_MAX), altitude held at
    the current one: requested a_x = Kp e = 1.8 x 12 = 21.6 m/s^2, more than the 45 deg tilt
    limit gives. Limited: body z at 45 deg, collective = hover / cos 45, so the thrust's
    horizontal part is hover and it produces g. Tracking anti-windup: e' = 12 - (2 / 1.8)
    (21.6 - g), I_x = Ki e' dt."""
    p = hb_params()
    pc = PositionControl(p, (0.0, 0.0, -2.0))
    pc.update(0.01, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0, ((NAN, NAN, -2.0), (12.0, 0.0, NAN), N3, NAN))
    assert pc.sat.acc_produced_xy[0] == pytest.approx(G, rel=1e-12)
    e_lim = 12.0 - 2.0 / 1.8 * (21.6 - G)
    assert pc.vel_pid.integ[0] == pytest.approx(0.4 * e_lim * 0.01, rel=1e-12)
    assert pc.vel_pid.integ[0] < 0.0  # unwinding: it would otherwise be +0.048


def test_horizontal_integrators_reset_in_acceleration_offboard() -> None:
    """PX4 PR 23733 (resetIntegralXY): 1 s of velocity control loads the horizontal
    integrators; one run with acceleration only (no horizontal position or velocity) zeroes
    them and keeps the vertical one (altitude by position); back on velocity, the integrator
    starts from zero: after one run it is Ki e dt."""
    pc = PositionControl(hb_params(), (0.0, 0.0, -2.0))
    x = (0.0, 0.0, -1.9)
    for _ in range(100):
        pc.update(0.01, x, (0.0, 0.0, 0.0), 0.0, ((NAN, NAN, -2.0), (0.5, -0.3, NAN), N3, NAN))
    i_z = pc.vel_pid.integ[2]
    assert pc.vel_pid.integ[0] > 0.1 and pc.vel_pid.integ[1] < -0.05
    pc.update(0.01, x, (0.0, 0.0, 0.0), 0.0, ((NAN, NAN, -2.0), N3, (1.0, 0.0, NAN), NAN))
    assert pc.vel_pid.integ[:2] == [0.0, 0.0]
    assert pc.vel_pid.integ[2] == pytest.approx(i_z + 2.0 * -0.1 * 0.01, rel=1e-9)  # still integrating
    pc.update(0.01, x, (0.0, 0.0, 0.0), 0.0, ((NAN, NAN, -2.0), (0.5, -0.3, NAN), N3, NAN))
    assert pc.vel_pid.integ[0] == pytest.approx(0.4 * 0.5 * 0.01, rel=1e-12)
    assert pc.vel_pid.integ[1] == pytest.approx(0.4 * -0.3 * 0.01, rel=1e-12)


def test_position_hold_and_velocity_keep_their_integrators() -> None:
    """Position (hold) or velocity in the setpoint: no reset."""
    pc = PositionControl(hb_params(), (0.0, 0.0, -2.0))
    for _ in range(10):
        pc.update(0.01, (0.1, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0, None)
    assert pc.vel_pid.integ[0] == pytest.approx(10 * 0.4 * (0.95 * -0.1) * 0.01, rel=1e-9)


def test_velocity_loop_runs_at_100_hz_by_default_and_50_hz_as_the_variant() -> None:
    """PX4 runs the position/velocity loop on every EKF2 update (EKF2_PREDICT_US 10 ms): on the
    rig's 4 ms state samples every third one (12 ms), as PX4's IMU down-sampler takes
    round(10 / 4) = 3 samples; nodes.fc.velocity_hz 50 (the thesis seed) every fifth."""
    assert FcParams().velocity_dt_s == 0.01
    prof = load_profile(PROFILES / "step_mpc.yaml", [])
    assert prof.nodes.fc.velocity_hz == 100.0 and fc_params(prof).velocity_dt_s == 0.01
    for hz, period_ms in ((100.0, 12), (50.0, 20)):
        prof = load_profile(PROFILES / "step_mpc.yaml", [f"nodes.fc.velocity_hz={hz:g}"])
        fc = FlightController(fc_params(prof))
        ran = []
        for t_ms in range(0, 100, 4):
            fc.update(t_ms * MS, hover_est())
            if fc.velocity_loop_ran:
                ran.append(t_ms)
        assert ran == list(range(0, 100, period_ms))


def test_gravity_is_px4s_standard_gravity_in_the_fc_and_the_plant() -> None:
    """CONSTANTS_ONE_G = 9.80665 in the fc's thrust model, and the same in MuJoCo's world, so
    the hover thrust (m g / 4 T_max) holds the vehicle exactly: level and at hover thrust for
    a zero acceleration setpoint, and the plant's vertical acceleration at that command is 0."""
    from rig.physics import GRAVITY_MPS2, VEHICLES, Payload, hover_thrust

    assert G == GRAVITY_MPS2 == 9.80665
    prof = load_profile(PROFILES / "step_mpc.yaml", [])
    plant = build_plant(prof)
    assert plant.model.opt.gravity.tolist() == [0.0, 0.0, -9.80665]
    assert hover_thrust(VEHICLES["honeybee"], Payload("single")) == 0.86 * 9.80665 / (4 * 6.85)


# ------------------------------------------------------------------ mixer (allocator, airmode off)

@pytest.mark.parametrize("thrust, torque, motors, collective, achieved, sat_pos", [
    # yaw at high thrust: yaw cut to the 15 % overshoot allowance (1.4 -> 1.15 on motors 1, 2),
    # then the thrust lowered by 0.15 so that no motor exceeds 1: yaw 0.25 of 0.5, thrust 0.75
    (0.9, (0.0, 0.0, 0.5), (1.0, 1.0, 0.5, 0.5), 0.75, (0.0, 0.0, 0.25), (False, False, True)),
    # roll at high thrust: the thrust goes down first (0.9 -> 0.646), roll kept in full
    (0.9, (0.5, 0.0, 0.0), (1 - S2, 1.0, 1.0, 1 - S2), 1 - S2 / 2, (0.5, 0.0, 0.0), (False, False, False)),
    # roll at low thrust: the thrust is never raised (airmode off), roll cut to T sqrt(2)
    (0.1, (0.5, 0.0, 0.0), (0.0, 0.2, 0.2, 0.0), 0.1, (0.1 * math.sqrt(2), 0.0, 0.0), (True, False, False)),
    # roll saturating both ends at mid thrust: thrust kept (the two ends cancel), roll to 0.707
    (0.5, (1.0, 0.0, 0.0), (0.0, 1.0, 1.0, 0.0), 0.5, (S2, 0.0, 0.0), (True, False, False)),
    # pitch (nose down) at low thrust: the rear motors 2, 4 carry it, cut to T sqrt(2)
    (0.1, (0.0, -0.5, 0.0), (0.0, 0.2, 0.0, 0.2), 0.1, (0.0, -0.1 * math.sqrt(2), 0.0), (False, False, False)),
    # inside the envelope: untouched
    (0.5, (0.1, 0.05, 0.02), (0.5 + (-0.1 + 0.05) * S2 + 0.02, 0.5 + (0.1 - 0.05) * S2 + 0.02,
                             0.5 + (0.1 + 0.05) * S2 - 0.02, 0.5 - (0.1 + 0.05) * S2 - 0.02),
     0.5, (0.1, 0.05, 0.02), (False, False, False)),
])
def test_mixer_sequential_desaturation(thrust, torque, motors, collective, achieved, sat_pos) -> None:
    r = mix_quad_x_detail(thrust, torque)
    assert r.motors.tolist() == pytest.approx(list(motors), abs=1e-9)
    assert r.thrust == pytest.approx(collective, abs=1e-9)
    assert list(r.achieved) == pytest.approx(list(achieved), abs=1e-9)
    assert r.sat_pos == sat_pos


def test_mixer_negative_saturation_flags() -> None:
    r = mix_quad_x_detail(0.1, (0.0, -0.5, 0.0))
    assert r.sat_neg == (False, True, False) and r.sat_pos == (False, False, False)
    r = mix_quad_x_detail(0.9, (0.0, 0.0, -0.5))
    assert r.sat_neg == (False, False, True)


def test_mixer_full_thrust_keeps_attitude_authority() -> None:
    """What a stalled fc asks for on resumption: thrust 1.0 and a large roll. The old mixer
    kept the thrust and scaled roll to nothing (all motors 1.0); PX4 lowers the thrust."""
    r = mix_quad_x_detail(1.0, (0.3, 0.0, 0.0))
    assert r.achieved[0] == pytest.approx(0.3, abs=1e-9) and r.thrust == pytest.approx(1 - 0.3 * S2, abs=1e-9)
    assert r.motors.min() < 0.6


def _mix_reference(thrust: float, ur: float, up: float, uy: float) -> list[float]:
    """PX4's sequential desaturation written plainly (every step's gain computed, as in
    ControlAllocationSequentialDesaturation), the reference for the mixer's shortcuts."""
    r, p, y, t_ = ([m * S2 for m in MIX_ROLL], [m * S2 for m in MIX_PITCH], list(MIX_YAW), [-1.0] * 4)

    def gain(d: list[float], a: list[float], hi: float) -> float:
        k_min = k_max = 0.0
        for i in range(4):
            if abs(d[i]) < 0.2:
                continue
            if a[i] < 0.0:
                k = -a[i] / d[i]
                k_min, k_max = min(k_min, k), max(k_max, k)
            if a[i] > hi:
                k = (hi - a[i]) / d[i]
                k_min, k_max = min(k_min, k), max(k_max, k)
        return k_min + k_max

    def desaturate(a: list[float], d: list[float], increase_only: bool = False, hi: float = 1.0) -> None:
        g = gain(d, a, hi)
        if increase_only and g < 0.0:
            return
        for i in range(4):
            a[i] += g * d[i]
        g = 0.5 * gain(d, a, hi)
        for i in range(4):
            a[i] += g * d[i]

    t = min(max(thrust, 0.0), 1.0)
    a = [t + r[i] * ur + p[i] * up for i in range(4)]
    desaturate(a, t_, increase_only=True)
    desaturate(a, r)
    desaturate(a, p)
    for i in range(4):
        a[i] += y[i] * uy
    desaturate(a, y, hi=1.15)
    desaturate(a, t_, increase_only=True)
    return [min(max(v, 0.0), 1.0) for v in a]


def test_mixer_shortcuts_give_the_reference_bits() -> None:
    """The mixer answers "every motor already in range" without computing PX4's gains (the
    usual case in flight); on random and edge inputs its motors equal the plain algorithm's
    to the bit, signed zeros included (a recording's hash would see any difference)."""
    rng = np.random.default_rng(5)
    cases = [(float(rng.uniform(-0.2, 1.2)), *(float(v) for v in rng.normal(0.0, s, 3)))
             for s in (0.01, 0.1, 0.5, 2.0) for _ in range(1500)]
    cases += [(t, r, p, y) for t in (0.0, -0.0, 0.5, 1.0) for r in (0.0, -0.0) for p in (0.0, -0.0)
              for y in (0.0, -0.0)]
    cases += [(NAN, 0.1, 0.0, 0.0), (0.5, NAN, 0.1, 0.0), (0.5, 0.0, 0.0, INF), (INF, 0.0, 0.0, 0.0)]
    for c in cases:
        got = mix_quad_x_detail(c[0], c[1:]).motors.tolist()
        want = _mix_reference(*c)
        assert [math.copysign(1.0, v) for v in got] == [math.copysign(1.0, v) for v in want], c
        assert np.array_equal(got, want, equal_nan=True), c


# ------------------------------------------------------------------ filters

@pytest.mark.parametrize("fs, fc", [(250.0, 40.0), (250.0, 20.0), (1000.0, 40.0)])
def test_lowpass2p_is_scipy_butterworth(fs: float, fc: float) -> None:
    b, a = scipy.signal.butter(2, fc, fs=fs)
    f = LowPassFilter2p(fs, fc)
    assert list(f.b) == pytest.approx(list(b), rel=1e-12)
    assert [1.0, *f.a] == pytest.approx(list(a), rel=1e-12)
    x = np.sin(2 * np.pi * 7.0 * np.arange(200) / fs)
    y = [f.apply((v, 0.0, 0.0))[0] for v in x]
    zi = scipy.signal.lfilter_zi(b, a) * x[0]  # PX4 starts in steady state at the first sample
    ref, _ = scipy.signal.lfilter(b, a, x, zi=zi)
    assert np.allclose(y, ref, atol=1e-12)


def test_fc_defaults_are_px4_filters() -> None:
    p = FcParams()
    assert (p.gyro_lp_hz, p.dgyro_lp_hz) == (40.0, 20.0)  # IMU_GYRO_CUTOFF, IMU_DGYRO_CUTOFF


# ------------------------------------------------------------------ fc stall on the real plant

def _tilt(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.acos(max(-1.0, min(1.0, w * w - x * x - y * y + z * z)))


@pytest.mark.parametrize("start_ms, recover_s, alt_band_m", [
    (2100, 1.0, 0.1),   # 0.1 s into the velocity step: tipped to ~15 deg during the stall
    (2008, 6.0, None),  # just after the step (the velocity loop saw it at 2.004 s): held, ~180 deg
])
def test_fc_stall_then_resumption_recovers_attitude(start_ms: int, recover_s: float,
                                                    alt_band_m: float | None) -> None:
    """MuJoCo plant at 1 kHz with the default payload, the fc on every 4 ms state, the PID
    pass-through's setpoints at 50 Hz, a 1 m/s North velocity step at 2 s; at start_ms the fc
    stalls for 0.5 s (the plant keeps the last motor command and no setpoint is delivered:
    the fc's own recovery, with ESCs that hold on; the sim node's ESCs model AM32, which holds
    a command for 0.5 s and then cuts, rig/physics/esc.py, so in a whole rig a frozen fc's
    0.5 s is the limit; docs/faults.md). After resumption the attitude recovers (tilt < 5 deg for good
    within recover_s) and no motor is pinned at 1.0. Measured (the default cable payload, seed 1,
    velocity loop every 12 ms): at 2.1 s the tilt peaks at ~17 deg and is back below 5 deg in
    0.20 s, altitude within 2 cm; a stall two rate ticks after the velocity loop first flew the
    step (2.008 s) holds that pitching command: the vehicle tips to ~180 deg and is level again
    5.25 s after resuming but ~30 m lower (it would have hit the ground from 2 m; with the 50 Hz
    loop and the stall at 2.004 s, one tick after the step: ~150 deg, 4.5 s, 17 m). The earlier mixer (thrust
    kept, roll/pitch scaled to the headroom) held all motors at 1.0 for 6.5 s and flipped."""
    prof = load_profile(PROFILES / "step_pid.yaml", [])
    plant = build_plant(prof)
    fc = FlightController(fc_params(prof), initial_pos_ned=(0.0, 0.0, -prof.scenario.hover_alt_m))
    cmd = np.full(4, plant.hover_cmd)
    stall = (start_ms, start_ms + 500)
    tilt, alt, pinned = [], [], 0
    for t_ms in range(stall[1] + round(recover_s * 1000) + 1000):  # plant steps of 1 ms
        s = plant.state()
        if t_ms % 4 == 0 and not stall[0] <= t_ms < stall[1]:
            if t_ms % 20 == 0:
                fc.submit_setpoint(t_ms * MS, Setpoint.vel(1.0 if t_ms >= 2000 else 0.0, 0.0, z=-2.0))
            cmd = fc.update(t_ms * MS, Estimate(s.pos_ned, s.vel_ned, s.quat, s.omega_frd))
            pinned = pinned + 4 if cmd.min() >= 1.0 else 0
            assert pinned < 100, f"all motors at 1.0 for 0.1 s at t = {t_ms} ms"
        tilt.append(_tilt(s.quat))
        alt.append(-s.pos_ned[2])
        plant.step(cmd)
    tilt_deg, alt = np.degrees(tilt), np.array(alt)
    resume = stall[1]
    assert tilt_deg[stall[0]:resume].max() > 15.0  # the stall did tip it (the test means something)
    assert tilt_deg[resume + round(recover_s * 1000):].max() < 5.0
    if alt_band_m is not None:
        assert np.all(np.abs(alt - 2.0) < alt_band_m)
    assert fc.mode == Mode.OFFBOARD_VELOCITY and not fc.failsafe  # 0.5 s < COM_OF_LOSS_T


# ------------------------------------------------------------------ `rig params`

def test_rig_params_prints_px4_names(capsys) -> None:
    from rig.cli import main

    with pytest.raises(SystemExit) as ex:
        main(["params", "honeybee"])
    assert ex.value.code == 0
    lines = {ln.split()[2]: float(ln.split()[3]) for ln in capsys.readouterr().out.splitlines()
             if ln.startswith("param set-default")}
    p = hb_params()
    assert lines["MC_ROLLRATE_P"] == 0.15 and lines["MPC_XY_VEL_P_ACC"] == 1.8
    assert lines["MC_ROLLRATE_K"] == pytest.approx(p.torque_scale[0], rel=1e-5)
    assert lines["MC_RR_INT_LIM"] == pytest.approx(0.3 * p.torque_scale[0], rel=1e-5)
    assert lines["IMU_GYRO_CUTOFF"] == 40 and lines["IMU_DGYRO_CUTOFF"] == 20 and lines["MC_AIRMODE"] == 0
    with pytest.raises(SystemExit) as ex:
        main(["params", "no_such_vehicle"])
    err = capsys.readouterr().err
    assert ex.value.code == 2 and err.count("\n") == 1 and "no_such_vehicle" in err
