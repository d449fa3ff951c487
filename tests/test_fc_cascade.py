"""Tests for the PX4-like fc core (rig/control/px4/): hand-computed cases and closed loops.

Tolerances: the pure-math pieces (tilt, thrust, mixer, PID steps) are closed-form float
computations, checked to 1e-9 (float rounding only). The attitude P is checked against the
small-angle law within 2 % (the quaternion error is 2 sin(e/2), 0.13 % below e at 10 deg).
Closed loops run a 6-DOF rigid body written here (honeybee, thesis-rig.md) at 1 kHz with
the fc at 250 Hz; their bounds are stated at each test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig.control.px4 import (
    AttitudeP,
    Estimate,
    FcParams,
    FlightController,
    G,
    Mode,
    RatePid,
    Setpoint,
    VelocityPid,
    VelSaturation,
    accel_to_attitude,
    mix_quad_x,
    position_p,
    yaw_from_quat,
)

NAN = float("nan")
MS = 1_000_000  # ns
HB_J = (9.305e-4, 1.326e-3, 1.95e-3)  # honeybee inertia, kg m^2
HB_M, HB_L, HB_TMAX, HB_TAU, HB_KYAW = 0.66, 0.11, 6.85, 0.015, 0.016
HB_DRAG = (0.064, 0.067, 0.089)
HB_HOVER = HB_M * G / (4 * HB_TMAX)


def VEL(n: float) -> Setpoint:
    """North velocity as PX4 needs it: East velocity 0, altitude 2 m by position."""
    return Setpoint.vel(n, 0.0, z=-2.0)


def ACC(n: float, **kw: float) -> Setpoint:
    """North acceleration as PX4 needs it: East acceleration 0, altitude 2 m by position."""
    return Setpoint.accel(n, 0.0, z=-2.0, **kw)


def hb_params(**kw: object) -> FcParams:
    return FcParams.for_vehicle(HB_HOVER, HB_J, HB_L, HB_TMAX, HB_KYAW, **kw)


def quat_axis(axis: int, angle: float) -> tuple[float, float, float, float]:
    q = [math.cos(angle / 2), 0.0, 0.0, 0.0]
    q[1 + axis] = math.sin(angle / 2)
    return (q[0], q[1], q[2], q[3])


def tilt_of(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.acos(max(-1.0, min(1.0, w * w - x * x - y * y + z * z)))


# ------------------------------------------------------------------ a 6-DOF rigid body


class Quad:
    """Rigid-body quad X per docs/conventions.md: thrust along body -z (FRD), roll moment
    -y_i T_i, pitch x_i T_i, yaw k_yaw T_i (+ for CCW motors 1, 2), first-order motor lag,
    linear body-frame drag; semi-implicit Euler."""

    def __init__(self, pos=(0.0, 0.0, -2.0), q=(1.0, 0.0, 0.0, 0.0)) -> None:
        a = HB_L / math.sqrt(2)
        self.x = np.array([a, -a, a, -a])
        self.y = np.array([a, -a, -a, a])
        self.ys = np.array([1.0, 1.0, -1.0, -1.0])
        self.J = np.array(HB_J)
        self.drag = np.array(HB_DRAG)
        self.p = np.array(pos, float)
        self.v = np.zeros(3)
        self.q = np.array(q, float)
        self.w = np.zeros(3)
        self.T = np.full(4, HB_HOVER * HB_TMAX)
        self.dist = np.zeros(3)  # body torque disturbance, N m

    def R(self) -> np.ndarray:
        w, x, y, z = self.q
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])

    def step(self, dt: float, u: np.ndarray) -> None:
        self.T += (np.clip(u, 0, 1) * HB_TMAX - self.T) * (1 - math.exp(-dt / HB_TAU))
        R = self.R()
        F = R @ (np.array([0.0, 0.0, -self.T.sum()]) - self.drag * (R.T @ self.v)) + np.array([0, 0, HB_M * G])
        M = np.array([np.sum(-self.y * self.T), np.sum(self.x * self.T), HB_KYAW * np.sum(self.ys * self.T)])
        M = M + self.dist
        self.v = self.v + F / HB_M * dt
        self.p = self.p + self.v * dt
        self.w = self.w + (M - np.cross(self.w, self.J * self.w)) / self.J * dt
        w, x, y, z = self.q
        p, q_, r = self.w
        qd = 0.5 * np.array([-x * p - y * q_ - z * r, w * p + y * r - z * q_,
                             w * q_ - x * r + z * p, w * r + x * q_ - y * p])
        self.q = self.q + qd * dt
        self.q /= np.linalg.norm(self.q)

    def est(self) -> Estimate:
        return Estimate(self.p.copy(), self.v.copy(), self.q.copy(), self.w.copy())


def fly(seconds: float, quad: Quad | None = None, params: FcParams | None = None,
        sp_fn=None, dist_fn=None):
    """1 kHz plant, fc at 250 Hz, setpoints (sp_fn(t) -> Setpoint | None) at 50 Hz.
    Returns (fc, quad, log) with log rows t, pos(3), vel(3), yaw, tilt, mode."""
    quad = quad or Quad()
    fc = FlightController(params or hb_params(), initial_pos_ned=quad.p.copy())
    u = np.full(4, HB_HOVER)
    log = []
    for k in range(int(round(seconds * 1000))):
        t = k / 1000.0
        if k % 4 == 0:
            if sp_fn is not None and k % 20 == 0:
                sp = sp_fn(t)
                if sp is not None:
                    fc.submit_setpoint(k * MS, sp)
            u = fc.update(k * MS, quad.est())
            log.append((t, *quad.p, *quad.v, yaw_from_quat(quad.q), tilt_of(quad.q), fc.mode))
        if dist_fn is not None:
            quad.dist = dist_fn(t)
        quad.step(0.001, u)
    return fc, quad, log


def col(log, i: int) -> np.ndarray:
    return np.array([r[i] for r in log], dtype=float)


# ------------------------------------------------------------------ thrust / attitude map


def test_tilt_limit_20mps2_gives_exactly_45deg():
    p = FcParams(hover_thrust=0.5)
    ta = accel_to_attitude((20.0, 0.0, 0.0), 0.0, p)
    assert ta.tilt_limited and ta.saturated
    assert ta.tilt_rad == pytest.approx(math.radians(45.0), abs=1e-9)
    assert tilt_of(ta.q_sp) == pytest.approx(math.radians(45.0), abs=1e-9)
    # vertical thrust kept at hover: collective = hover / cos 45
    assert ta.thrust == pytest.approx(0.5 / math.cos(math.radians(45.0)), abs=1e-9)
    # nose stays North (yaw 0) and the thrust points North: pitch down = body z tilts South
    R_z = (2 * (ta.q_sp[1] * ta.q_sp[3] + ta.q_sp[0] * ta.q_sp[2]),)
    assert R_z[0] < 0.0  # body z (down) has a negative North component
    assert yaw_from_quat(ta.q_sp) == pytest.approx(0.0, abs=1e-9)
    # produced horizontal acceleration = g tan 45 = g
    assert ta.acc_produced[0] == pytest.approx(G, abs=1e-9)


def test_thrust_at_hover_is_hover_and_level():
    p = FcParams(hover_thrust=0.5)
    ta = accel_to_attitude((0.0, 0.0, 0.0), 0.3, p)
    assert ta.thrust == pytest.approx(0.5, abs=1e-12)
    assert ta.tilt_rad == pytest.approx(0.0, abs=1e-12)
    assert not ta.saturated
    assert yaw_from_quat(ta.q_sp) == pytest.approx(0.3, abs=1e-9)
    # NaN components count as 0
    ta2 = accel_to_attitude((NAN, NAN, NAN), 0.3, p)
    assert ta2.thrust == pytest.approx(0.5, abs=1e-12)


def test_thrust_for_upward_half_g():
    # NED: az = -g/2 is upwards. thr_z = az*h/g - h = -1.5 h -> 0.75 for h = 0.5, level.
    p = FcParams(hover_thrust=0.5)
    ta = accel_to_attitude((0.0, 0.0, -G / 2), 0.0, p)
    assert ta.thrust == pytest.approx(0.75, abs=1e-12)
    assert ta.tilt_rad == pytest.approx(0.0, abs=1e-12)
    # with a horizontal part (decoupled): thrust = 0.75 / cos(tilt), tilt = atan(ax/g)
    ta = accel_to_attitude((3.0, 0.0, -G / 2), 0.0, p)
    tilt = math.atan2(3.0, G)
    assert ta.tilt_rad == pytest.approx(tilt, abs=1e-9)
    assert ta.thrust == pytest.approx(0.75 / math.cos(tilt), abs=1e-9)


def test_thrust_min_max_clamp_and_flags():
    p = FcParams(hover_thrust=0.5)
    low = accel_to_attitude((0.0, 0.0, 0.95 * G), 0.0, p)  # nearly free fall requested
    assert low.thrust == pytest.approx(p.thr_min, abs=1e-12) and low.sat.thrust_at_min
    high = accel_to_attitude((0.0, 0.0, -2.0 * G), 0.0, p)  # thr_z = -3 hover = -1.5 -> 1.0
    assert high.thrust == pytest.approx(p.thr_max, abs=1e-12) and high.sat.thrust_at_max


# ------------------------------------------------------------------ mixer


def test_mixer_roll_pitch_yaw_signs():
    base = mix_quad_x(0.5, (0.0, 0.0, 0.0))
    assert np.allclose(base, 0.5)
    m = mix_quad_x(0.5, (0.1, 0.0, 0.0)) - base  # roll +: motors 2, 3 (left) up
    assert m[1] > 0 and m[2] > 0 and m[0] < 0 and m[3] < 0
    assert m[1] == pytest.approx(0.1 / math.sqrt(2), abs=1e-12)
    m = mix_quad_x(0.5, (0.0, 0.1, 0.0)) - base  # pitch +: motors 1, 3 (front) up
    assert m[0] > 0 and m[2] > 0 and m[1] < 0 and m[3] < 0
    m = mix_quad_x(0.5, (0.0, 0.0, 0.1)) - base  # yaw +: motors 1, 2 (CCW) up
    assert m[0] > 0 and m[1] > 0 and m[2] < 0 and m[3] < 0
    assert m[0] == pytest.approx(0.1, abs=1e-12)


def test_mixer_moments_match_conventions():
    # torque from the mixer output, through the conventions' moment formulas, has the sign
    a = 1 / math.sqrt(2)
    x = np.array([a, -a, a, -a])
    y = np.array([a, -a, -a, a])
    ys = np.array([1, 1, -1, -1])
    for axis in range(3):
        tq = [0.0, 0.0, 0.0]
        tq[axis] = 0.1
        dm = mix_quad_x(0.5, tq) - 0.5
        mom = (np.sum(-y * dm), np.sum(x * dm), np.sum(ys * dm))
        assert mom[axis] > 0 and all(abs(mom[j]) < 1e-12 for j in range(3) if j != axis)


# the allocator's sequential desaturation: tests/test_fc_px4_rules.py


# ------------------------------------------------------------------ velocity / position


def test_velocity_pid_p_only_step():
    p = FcParams(xy_vel_i=0.0, xy_vel_d=0.0, z_vel_i=0.0)
    pid = VelocityPid(p)
    acc = pid.update(0.02, (1.0, -0.5, 0.2), (0.0, 0.0, 0.0))
    assert np.allclose(acc, (1.8 * 1.0, 1.8 * -0.5, 4.0 * 0.2), atol=1e-12)


def test_velocity_setpoint_limits_and_position_p():
    p = FcParams()
    pid = VelocityPid(FcParams(xy_vel_i=0.0, xy_vel_d=0.0, z_vel_i=0.0))
    acc = pid.update(0.02, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0))  # 10 m/s up -> MPC_Z_VEL_MAX_UP
    assert acc[2] == pytest.approx(4.0 * -3.0, abs=1e-12)
    v = position_p((10.0, 0.0, -2.0), (0.0, 0.0, 0.0), p)
    assert v[0] == pytest.approx(9.5, abs=1e-12) and v[2] == pytest.approx(-2.0, abs=1e-12)
    v = position_p((100.0, 0.0, 5.0), (0.0, 0.0, 0.0), p)
    assert v[0] == pytest.approx(12.0, abs=1e-12) and v[2] == pytest.approx(1.5, abs=1e-12)


def test_velocity_d_on_measurement_not_setpoint():
    p = FcParams()
    pid = VelocityPid(p)
    pid.update(0.02, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    acc = pid.update(0.02, (2.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # setpoint step, vel constant
    # P only: the integrator is updated after the output (it was 0) and D sees no change
    assert acc[0] == pytest.approx(1.8 * 2.0, abs=1e-12)
    # a measured velocity change does produce a D term (opposing the change)
    pid2 = VelocityPid(FcParams(xy_vel_i=0.0))
    pid2.update(0.02, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    acc = pid2.update(0.02, (0.0, 0.0, 0.0), (0.1, 0.0, 0.0))
    alpha = 0.02 / (0.02 + 1 / (2 * math.pi * 5.0))
    assert acc[0] == pytest.approx(-1.8 * 0.1 - 0.2 * alpha * 0.1 / 0.02, abs=1e-12)


def test_vertical_integrator_clamped_to_g_and_frozen_at_saturation():
    pid = VelocityPid(FcParams())
    for _ in range(1000):
        pid.update(0.02, (0.0, 0.0, -3.0), (0.0, 0.0, 0.0))  # wants up for 20 s
    assert pid.integ[2] == pytest.approx(-G, abs=1e-12)
    # frozen while the thrust is at max and the error asks for more thrust (e_z < 0)
    pid = VelocityPid(FcParams())
    sat = VelSaturation(thrust_at_max=True)
    for _ in range(50):
        pid.update(0.02, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), sat=sat)
    assert pid.integ[2] == 0.0
    # ... and still integrates the other way
    pid.update(0.02, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), sat=sat)
    assert pid.integ[2] == pytest.approx(2.0 * 1.0 * 0.02, abs=1e-12)


def test_horizontal_tracking_anti_windup():
    # requested 8 m/s^2 but only 5 produced: e_xy -= (2/Kp)(8 - 5) -> integrator unwinds
    p = FcParams()
    pid = VelocityPid(p)
    sat = VelSaturation(thrust_at_max=True, acc_sp_xy=(8.0, 0.0), acc_produced_xy=(5.0, 0.0))
    pid.update(0.02, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), sat=sat)
    expected = 0.4 * (1.0 - 2.0 / 1.8 * 3.0) * 0.02
    assert pid.integ[0] == pytest.approx(expected, abs=1e-12)
    assert pid.integ[0] < 0.0
    # not saturated (produced >= requested): plain integration
    pid = VelocityPid(p)
    pid.update(0.02, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0),
               sat=VelSaturation(acc_sp_xy=(1.0, 0.0), acc_produced_xy=(1.0, 0.0)))
    assert pid.integ[0] == pytest.approx(0.4 * 1.0 * 0.02, abs=1e-12)


# ------------------------------------------------------------------ attitude / rate


def test_attitude_p_roll_10deg_small_angle():
    att = AttitudeP(FcParams())
    err = math.radians(10.0)
    rate = att.update((1.0, 0.0, 0.0, 0.0), quat_axis(0, err), 0.4)
    assert rate[0] == pytest.approx(4.0 * err, rel=0.02)
    assert abs(rate[1]) < 1e-9 and abs(rate[2]) < 1e-9
    # pitch and yaw likewise (yaw: effective gain MC_YAW_P after the yaw-weight compensation)
    rate = att.update((1.0, 0.0, 0.0, 0.0), quat_axis(1, -err), 0.4)
    assert rate[1] == pytest.approx(-4.0 * err, rel=0.02)
    rate = att.update((1.0, 0.0, 0.0, 0.0), quat_axis(2, err), 0.4)
    assert rate[2] == pytest.approx(2.8 * err, rel=0.02)


def test_attitude_rate_limits():
    att = AttitudeP(FcParams())
    rate = att.update((1.0, 0.0, 0.0, 0.0), quat_axis(0, math.radians(90)), 0.4)
    assert rate[0] == pytest.approx(math.radians(220.0), abs=1e-12)
    rate = att.update((1.0, 0.0, 0.0, 0.0), quat_axis(2, math.radians(-150)), 0.4)
    assert rate[2] == pytest.approx(-math.radians(200.0), abs=1e-12)


def test_rate_pid_p_i_d():
    p = FcParams()
    pid = RatePid(p)
    tq = pid.update(0.004, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert tq[0] == pytest.approx(0.15, abs=1e-12)
    for _ in range(5000):  # integrator limit
        pid.update(0.004, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert pid.integ[0] == pytest.approx(0.3, abs=1e-12)
    # D on measured angular acceleration: a setpoint step gives no D kick
    pid = RatePid(p)
    pid.update(0.004, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    tq = pid.update(0.004, (2.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert tq[0] == pytest.approx(0.15 * 2.0, abs=1e-12)


# ------------------------------------------------------------------ fc: modes, failsafe


def hover_est(pos=(0.0, 0.0, -2.0)) -> Estimate:
    return Estimate(np.array(pos), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))


def test_failsafe_timing_and_events():
    fc = FlightController(hb_params())
    est = hover_est()
    t = 0
    while t <= 4_100 * MS:
        if t % (20 * MS) == 0 and t <= 3_000 * MS:
            assert fc.submit_setpoint(t, VEL(0.5))
        fc.update(t, est)
        if t == 3_990 * MS:
            assert fc.mode == Mode.OFFBOARD_VELOCITY and not fc.failsafe
        if t == 4_012 * MS:
            assert fc.mode == Mode.FAILSAFE_HOLD and fc.failsafe
        t += 4 * MS
    kinds = [(e.kind, e.t_ns) for e in fc.pop_events()]
    assert kinds[0][0] == "offboard_engaged"
    lost = [tt for k, tt in kinds if k == "offboard_lost"]
    hold = [tt for k, tt in kinds if k == "failsafe_hold"]
    assert len(lost) == 1 and len(hold) == 1 and 4_000 * MS < lost[0] <= 4_004 * MS
    st = fc.status()
    assert st.failsafe and st.mode == Mode.FAILSAFE_HOLD
    assert fc.pop_events() == []


def test_offboard_refused_without_stream():
    fc = FlightController(hb_params(), auto_offboard=False)
    est = hover_est()
    fc.update(0, est)
    ok, reason = fc.request_mode(0, Mode.OFFBOARD_ACCEL)
    assert not ok and "stream" in reason
    assert [e.kind for e in fc.pop_events()] == ["mode_refused"]
    fc.submit_setpoint(10 * MS, ACC(0.5))
    assert not fc.request_mode(12 * MS, Mode.OFFBOARD_ACCEL)[0]  # one setpoint is no stream
    fc.submit_setpoint(30 * MS, ACC(0.5))
    fc.update(32 * MS, est)
    assert fc.mode == Mode.HOLD  # no auto engagement
    assert fc.request_mode(32 * MS, Mode.OFFBOARD_ACCEL) == (True, "ok")
    assert fc.mode == Mode.OFFBOARD_ACCEL
    # a stale stream (older than 0.5 s) is refused too
    fc2 = FlightController(hb_params(), auto_offboard=False)
    fc2.submit_setpoint(0, VEL(0.1))
    fc2.submit_setpoint(20 * MS, VEL(0.1))
    assert not fc2.request_mode(600 * MS, Mode.OFFBOARD_VELOCITY)[0]


def test_auto_offboard_engages_and_hold_request_suspends_it():
    fc = FlightController(hb_params())
    est = hover_est()
    fc.submit_setpoint(0, ACC(0.5))
    fc.update(0, est)
    assert fc.mode == Mode.HOLD  # one setpoint only
    fc.submit_setpoint(20 * MS, ACC(0.5))
    fc.update(20 * MS, est)
    assert fc.mode == Mode.OFFBOARD_ACCEL
    assert fc.request_mode(24 * MS, Mode.HOLD) == (True, "ok")
    fc.submit_setpoint(40 * MS, ACC(0.5))
    fc.update(40 * MS, est)
    assert fc.mode == Mode.HOLD


GARBAGE = [  # PX4's validity rules (tests/test_fc_px4_rules.py); out-of-range values are valid
    (Setpoint(), "axis_uncontrolled"),
    (Setpoint.vel(float("inf"), 0.0, z=-2.0), "non_finite"),
    (Setpoint.accel(NAN, NAN, float("-inf")), "non_finite"),
    (Setpoint.accel(1.0), "xy_unpaired"),
    (Setpoint.vel(1.0, 0.0), "axis_uncontrolled"),
    (Setpoint(velocity=(1.0, 2.0)), "malformed"),
]


def test_rejected_setpoints_counted_and_never_change_motors():
    p = hb_params()
    clean = FlightController(p)
    dirty = FlightController(p)
    rng = np.random.default_rng(1)
    est = hover_est()
    expected: dict[str, int] = {}
    t = 0
    for k in range(500):  # 2 s at 250 Hz
        t = k * 4 * MS
        if k % 5 == 0:
            sp = ACC(0.5 * math.sin(k / 50), yaw=0.1)
            assert clean.submit_setpoint(t, sp) and dirty.submit_setpoint(t, sp)
        if k % 5 == 2:
            g, reason = GARBAGE[(k // 5) % len(GARBAGE)]
            assert not dirty.submit_setpoint(t + 1, g)
            expected[reason] = expected.get(reason, 0) + 1
        est = Estimate(np.array([0.0, 0.0, -2.0]) + 0.01 * rng.standard_normal(3),
                       0.05 * rng.standard_normal(3), np.array([1.0, 0.0, 0.0, 0.0]),
                       0.02 * rng.standard_normal(3))
        assert np.array_equal(clean.update(t, est), dirty.update(t, est))
    assert dirty.rejected == expected and clean.rejected == {}
    # an invalid setpoint is flown as PX4's failsafe setpoint until the next valid one (20 ms
    # later, before the next velocity-loop run): the mode follows it, the motors do not
    assert dirty.mode in (Mode.OFFBOARD_ACCEL, Mode.OFFBOARD_VELOCITY) and not dirty.failsafe
    rej = [e for e in dirty.pop_events() if e.kind == "setpoint_rejected"]
    assert 1 <= len(rej) <= 3  # rate limited: first one, then one report per second


# an invalid setpoint flies PX4's failsafe setpoint: tests/test_fc_px4_rules.py


def test_failsafe_then_new_stream_reengages():
    fc = FlightController(hb_params())
    est = hover_est()
    for k in range(0, 500):
        t = k * 4 * MS
        if k % 5 == 0 and (t <= 200 * MS or t >= 1_500 * MS):
            fc.submit_setpoint(t, VEL(0.2))
        fc.update(t, est)
        if t == 1_400 * MS:
            assert fc.mode == Mode.FAILSAFE_HOLD
    assert fc.mode == Mode.OFFBOARD_VELOCITY and not fc.failsafe


def test_applied_acc_sp_and_uncontrolled_fields():
    fc = FlightController(hb_params())
    est = hover_est()
    for k in range(0, 50):
        t = k * 4 * MS
        if k % 5 == 0:
            fc.submit_setpoint(t, ACC(2.0))
        fc.update(t, est)
    a = fc.applied_acc_sp
    assert a[0] == pytest.approx(2.0, abs=1e-12)  # companion's North acceleration
    assert a[1] == 0.0  # East: the companion's 0
    st = fc.status()
    # no velocity setpoint North or East (acceleration only); Down from the altitude P (at rest)
    assert np.isnan(st.vel_sp[0]) and np.isnan(st.vel_sp[1]) and st.vel_sp[2] == pytest.approx(0.0, abs=1e-9)
    assert st.tilt_rad == pytest.approx(math.atan2(2.0, G), abs=1e-3)
    # tilt-limited request: applied = what 45 deg produces (g tan 45 = g < 9.9)
    fc.submit_setpoint(200 * MS, ACC(9.9))
    fc.submit_setpoint(220 * MS, ACC(9.9))
    fc.update(224 * MS, est)
    assert fc.applied_acc_sp[0] == pytest.approx(G, abs=1e-6)


# ------------------------------------------------------------------ gain scaling, closed loop


def test_for_vehicle_torque_scale():
    p = hb_params()
    assert p.hover_thrust == pytest.approx(HB_HOVER)
    assert p.torque_scale[0] == pytest.approx(200.0 * HB_J[0] / (2 * HB_L * HB_TMAX))
    assert p.torque_scale[2] == pytest.approx(100.0 * HB_J[2] / (4 * HB_KYAW * HB_TMAX))
    assert p.rate_p == (0.15, 0.15, 0.2)  # PX4 gains untouched


def _axis_linear(torque_scale: float, axis: int, extra_delay_ms: int, gain: float) -> float:
    """Single-axis linear plant angle'' = gain * alpha_unit * lag(u * torque_scale) with the
    real AttitudeP/RatePid at 250 Hz, plant at 1 kHz, state seen extra_delay_ms late.
    Returns max |angle| over the last 0.5 s of 3 s after a 5 deg initial error."""
    p = hb_params()
    alpha = (2 * HB_L * HB_TMAX / HB_J[0], 2 * HB_L * HB_TMAX / HB_J[1], 4 * HB_KYAW * HB_TMAX / HB_J[2])[axis]
    att, rate = AttitudeP(p), RatePid(p)
    ang, w, tau, u = math.radians(5.0), 0.0, 0.0, 0.0
    hist = []
    worst = 0.0
    for k in range(3000):
        hist.append((ang, w))
        if k % 4 == 0:
            a_, w_ = hist[max(0, len(hist) - 1 - extra_delay_ms)]
            om = [0.0, 0.0, 0.0]
            om[axis] = w_
            u = rate.update(0.004, att.update(quat_axis(axis, a_), (1, 0, 0, 0)), om)[axis] * torque_scale
        tau += (u - tau) * (1 - math.exp(-0.001 / HB_TAU))
        w += gain * alpha * tau * 0.001
        ang += w * 0.001
        if k >= 2500:
            worst = max(worst, abs(ang))
    return worst


def test_linear_model_gain_margin_with_scaling():
    """Roll, pitch, yaw stay stable at 2x loop gain with 4 ms extra latency (a HITL bus) when
    scaled; the unscaled PX4 defaults are unstable on the honeybee with that latency. With
    PX4's gyro (40 Hz) and D-term (20 Hz) filters at the 250 Hz rate loop the roll/pitch gain
    margin is 2.2x with 4 ms extra latency and 3.0x without (it was 4.7x and > 8x before the
    filters; yaw now 4.7x / > 6x, was > 8x); bisected on this model."""
    p = hb_params()
    for axis in range(3):
        assert _axis_linear(p.torque_scale[axis], axis, 4, 2.0) < 1e-3
        assert _axis_linear(p.torque_scale[axis], axis, 0, 1.0) < 1e-3
    assert _axis_linear(1.0, 0, 4, 1.0) > 1e-2  # unscaled roll: diverges


def test_closed_loop_hover_holds_altitude():
    # start 5 deg rolled, 10 deg yawed, with a 3 % hover-thrust error in the fc
    quad = Quad(q=(math.cos(math.radians(2.5)), math.sin(math.radians(2.5)), 0.0, 0.0))
    p = FcParams.for_vehicle(HB_HOVER * 1.03, HB_J, HB_L, HB_TMAX, HB_KYAW)
    fc, quad, log = fly(8.0, quad=quad, params=p)
    z = col(log, 3)
    assert np.max(np.abs(z + 2.0)) < 0.05
    assert np.max(np.abs(col(log, 1))) < 0.2 and np.max(np.abs(col(log, 2))) < 0.2
    assert tilt_of(quad.q) < math.radians(0.5) and fc.mode == Mode.HOLD


def _linear_velocity_step(p: FcParams, t_end: float, dt: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """North velocity step on the point-mass model: (1 + Kd) v' = Kp e + I - (c/m) v."""
    c = HB_DRAG[0] / HB_M
    v, i_, ts, vs = 0.0, 0.0, [], []
    for k in range(int(t_end / dt)):
        e = 1.0 - v
        a = (p.xy_vel_p * e + i_ - c * v) / (1 + p.xy_vel_d)
        i_ += p.xy_vel_i * e * dt
        v += a * dt
        ts.append(k * dt)
        vs.append(v)
    return np.array(ts), np.array(vs)


def _settle(t: np.ndarray, v: np.ndarray, band: float) -> float:
    out = np.where(np.abs(v - 1.0) > band)[0]
    return float(t[out[-1]]) if out.size else 0.0


def test_closed_loop_velocity_step_north():
    """0 -> 1 m/s North at t = 1 s. With PX4's default velocity PI (P 1.8, I 0.4, D 0.2) the
    PI zero at -I/P = -0.22 rad/s leaves a slow tail: the 2 % settling time is ~8 s by the
    linear model and in the 6-DOF loop (the brief's "< 5 s" is not reachable with PX4
    defaults). Checked: matches the linear prediction within 20 %, in the 10 % band < 5 s,
    overshoot < 10 %, tilt < 45 deg, East and Down held."""
    p = hb_params()
    fc, quad, log = fly(16.0, params=p, sp_fn=lambda t: VEL(1.0 if t >= 1.0 else 0.0))
    t, vn = col(log, 0), col(log, 4)
    m = t >= 1.0
    ts, vs = t[m] - 1.0, vn[m]
    tl, vl = _linear_velocity_step(p, 15.0)
    t2, t2_lin = _settle(ts, vs, 0.02), _settle(tl, vl, 0.02)
    assert t2 == pytest.approx(t2_lin, rel=0.2)
    assert t2 < 10.0
    assert _settle(ts, vs, 0.10) < 5.0
    assert vs.max() < 1.10 and abs(vs[-1] - 1.0) < 0.02
    assert np.max(col(log, 8)) < math.radians(45.0)
    assert np.max(np.abs(col(log, 5))) < 0.05 and np.max(np.abs(col(log, 3) + 2.0)) < 0.05
    assert fc.mode == Mode.OFFBOARD_VELOCITY


def test_closed_loop_accel_offboard_north():
    """Companion sends North acceleration, East acceleration 0 and the altitude (PX4's rules):
    East does not move (nothing pushes it), Down is held by the altitude setpoint."""
    sp = lambda t: ACC(1.0 if 1.0 <= t < 2.0 else (-1.0 if 2.0 <= t < 3.0 else 0.0))  # noqa: E731 - a one-line setpoint schedule reads best as a lambda
    fc, quad, log = fly(5.0, sp_fn=sp)
    vn = col(log, 4)
    t = col(log, 0)
    # after 1 s of 1 m/s^2: the tilt follows with the attitude loop's time constant
    # 1/MC_PITCH_P = 0.25 s, so v = 1 - 0.25 (1 - e^-4) = 0.755, minus ~0.04 of drag
    # (c/m = 0.097 1/s over ~0.4 m/s mean): ~0.72; +-0.05 for the rate loop and motor lag.
    assert vn[np.searchsorted(t, 2.0)] == pytest.approx(0.72, abs=0.05)
    assert abs(vn[np.searchsorted(t, 3.0)]) < 0.15
    assert np.max(np.abs(col(log, 3) + 2.0)) < 0.05 and np.max(np.abs(col(log, 2))) < 0.05
    assert fc.mode == Mode.OFFBOARD_ACCEL


def test_closed_loop_yaw_disturbance_recovers():
    """A 0.02 N m yaw torque for 0.2 s (about 10x what the rotors' yaw authority would use at
    hover) kicks the yaw by a few degrees; it returns within 1 deg in 2 s, altitude held."""
    fc, quad, log = fly(4.0, dist_fn=lambda t: np.array([0.0, 0.0, 0.02]) if 1.0 <= t < 1.2 else np.zeros(3))
    t, yaw = col(log, 0), np.degrees(col(log, 7))
    assert yaw.max() > 2.0  # the disturbance did something
    assert np.all(np.abs(yaw[t >= 3.2]) < 1.0)
    assert np.max(np.abs(col(log, 3) + 2.0)) < 0.05
