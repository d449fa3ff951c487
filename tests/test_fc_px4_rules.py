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
    # out of range is not invalid; only non-finite is
    (N3, (30.0, -40.0, 99.0), N3, ""),
    ((NAN, NAN, -2.0), N3, (1e6, -1e6, NAN), ""),
    (N3, (INF, 0.0, 0.0), N3, "non_finite"),
    ((NAN, NAN, -INF), (1.0, 0.0, NAN), N3, "non_finite"),
])
def test_validity_rules(pos, vel, acc, why) -> None:
    assert validity(pos, vel, acc) == why


def test_invalid_yaw_is_non_finite_only_when_infinite() -> None:
    assert validity((NAN, NAN, -2.0), N3, (1.0, 0.0, NAN), yaw=INF) == "non_finite"
    assert validity((NAN, NAN, -2.0), N3, (1.0, 0.0, NAN), yaw=NAN) == ""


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


def test_invalid_setpoint_flies_the_failsafe_setpoint_and_stays_offboard() -> None:
    """From 1 s on the companion sends "North acceleration only" (invalid on PX4). The fc
    flies PX4's failsafe setpoint (velocity 0 on every axis, yaw held) at once - motor for
    motor what an fc fed that failsafe setpoint explicitly does - stays in offboard, reports
    it, counts the rejections; when the setpoints stop, offboard loss after COM_OF_LOSS_T."""
    good = Setpoint.accel(1.0, 0.0, z=-2.0)
    fc, ref = FlightController(hb_params()), FlightController(hb_params())
    pos, vel, acc, yaw = FAILSAFE_SETPOINT
    explicit = Setpoint(position=pos, velocity=vel, acceleration=acc, yaw=yaw)
    m = _stream(fc, lambda t: good if t < 1000 else (Setpoint.accel(1.0) if t <= 2000 else None), 2000)
    mr = _stream(ref, lambda t: good if t < 1000 else explicit, 2000)
    k = 1000 // 4
    assert np.array_equal(np.array(m[:k]), np.array(mr[:k]))
    assert np.array_equal(np.array(m[k:]), np.array(mr[k:]))  # the failsafe setpoint, from 1.0 s
    st = fc.status()
    assert fc.mode == Mode.OFFBOARD_ACCEL and not fc.failsafe and st.setpoint_invalid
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
    (2004, 5.0, None),  # at the step itself: the held command keeps pitching, ~150 deg
])
def test_fc_stall_then_resumption_recovers_attitude(start_ms: int, recover_s: float,
                                                    alt_band_m: float | None) -> None:
    """MuJoCo plant at 1 kHz with the default payload, the fc on every 4 ms state, the PID
    pass-through's setpoints at 50 Hz, a 1 m/s North velocity step at 2 s; at start_ms the fc
    stalls for 0.5 s (the plant keeps the last motor command and no setpoint is delivered:
    the fc's own recovery, with ESCs that hold on; the sim node's ESCs model AM32, which holds
    a command for 0.5 s and then cuts, rig/physics/esc.py, so in a whole rig a frozen fc's
    0.5 s is the limit; docs/faults.md). After resumption the attitude recovers (tilt < 5 deg for good
    within recover_s) and no motor is pinned at 1.0. Measured (the default cable payload, seed 1):
    at 2.1 s the tilt peaks at ~15 deg and is back below 5 deg in 0.19 s, altitude within 2 cm;
    a stall at the step itself tips the vehicle to ~150 deg and it is level again 4.5 s after
    resuming but ~17 m lower (it would have hit the ground from 2 m; on the joint-damped payload
    it was ~116 deg and 3.5 s). The earlier mixer (thrust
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
