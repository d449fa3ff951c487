"""The fc cascade as compiled kernels (numba, through rig.jit): one call per fc tick.

    P = pack_params(params)                # (N_P,) float64, PX4 parameters by index
    S = new_state(params)                  # (N_S,) float64: every loop's state, the estimate, setpoints
    T = new_timing(params)                 # (N_T,) int64, loop times (ns)
    S[EST:EST + 13] = estimate             # pos, vel, quat, rates
    ran = fc_tick(P, S, T, t_ns, F_OFFBOARD | F_VALID)   # motors: S[MOTORS:MOTORS + 4]

``fc_tick`` is the whole cascade on one state sample: the position/velocity loop when its
period has passed (PX4 PositionControl with MulticopterPositionControl's integrator reset,
fallback and failsafe passes), the attitude P, the gyro and D-term filters, the rate PID and the
mixer, all updating S in place (motors at ``S[MOTORS:MOTORS + 4]``). The stage kernels below
are the same code the readable classes call (position_control.py, attitude_control.py,
rate_control.py, filters.py, mixer.py): there is one implementation, this one.

Every kernel keeps CPython's float64 operation order, so a flight gives the bits the plain
Python cascade gave: ``_max``/``_min`` are Python's ``max(a, b)``/``min(a, b)`` (which
argument wins on ties, signed zeros and NaN), and no fastmath. ``NUMBA_DISABLE_JIT=1`` runs
this same source as Python.
"""

from __future__ import annotations

import math

import numpy as np

from rig.control.px4.params import FcParams, G
from rig.jit import njit, warmer

NAN = math.nan

# ---------------------------------------------------------------- P: parameters
(KP, KI, KD) = (0, 3, 6)  # velocity PID gains per axis (xy, xy, z)
VELD_LP, XY_P, Z_P, TILT_MAX, THR_MIN, THR_MAX, THR_XY_MARG, HOVER = range(9, 17)
XY_VEL_MAX, Z_VEL_UP, Z_VEL_DN, ROLL_P, PITCH_P, YAW_P, YAW_W = range(17, 24)
RATE_MAX = 24  # (3)
RATE_P, RATE_I, RATE_D, RATE_LIM, TSCALE = 27, 30, 33, 36, 39  # (3) each
SAMPLE_HZ, VEL_DT = 42, 43
GYRO_C, DGYRO_C = 44, 50  # low-pass coefficients (6): enabled, b0, b1, b2, a1, a2
N_P = 56

# ---------------------------------------------------------------- S: state and outputs
VINT, VDOT, VPREV, VPREV_OK = 0, 3, 6, 9  # velocity PID: integrator, dv/dt, last v, has last
HOLD, YAW_SP, YAW_OK = 10, 13, 14  # hold position, yaw setpoint, has one
QSP, THRUST, TILT, ACC, VSP = 15, 19, 20, 21, 24  # position-control outputs
SAT = 27  # (6): thrust at min, at max, requested a_xy (2), produced a_xy (2)
OUTCOME = 33  # 0 ok, 1 fallback, 2 failsafe
RINT, RSATP, RSATN, RATEF, ANGACC = 34, 37, 40, 43, 46  # rate PID
GYRO_D, DGYRO_D = 49, 56  # filter delay elements (7 each): d1 (3), d2 (3), started
W_PREV, W_PREV_OK = 63, 66  # the last rate sample (angular acceleration)
RATE_SP, TORQUE, MOTORS = 67, 70, 73
A2A = 77  # accel_to_attitude's result (16), see ``accel_to_attitude``
MIXOUT = 93  # mixer's result (10): motors (4), sat_pos (3), sat_neg (3)
EST = 103  # the estimate (13): position (3), velocity (3), quat (4), body rates (3)
SPB = 116  # setpoint rows (4 x 10): active, last valid, scratch, failsafe (see SP_*)
N_S = 156

# ---------------------------------------------------------------- T: times (int64 ns)
LV_OK, LV, LF_OK, LF, VEL_DT_NS, LAST_VALID_NS, FALLBACK_NS = range(7)
N_T = 7

# setpoint rows at S[SPB + 10 r]: position (3), velocity (3), acceleration (3), yaw
SP_ACTIVE, SP_VALID, SP_SCRATCH, SP_FAILSAFE = 0, 1, 2, 3
# fc_tick's flags
F_OFFBOARD, F_VALID, F_HOLD_ALL = 1, 2, 4

_INV_SQRT2 = 1.0 / math.sqrt(2.0)
MIX_ROLL = (-1.0, 1.0, 1.0, -1.0)
MIX_PITCH = (1.0, -1.0, 1.0, -1.0)
MIX_YAW = (1.0, 1.0, -1.0, -1.0)
_MR = (MIX_ROLL[0] * _INV_SQRT2, MIX_ROLL[1] * _INV_SQRT2, MIX_ROLL[2] * _INV_SQRT2, MIX_ROLL[3] * _INV_SQRT2)
_MP = (MIX_PITCH[0] * _INV_SQRT2, MIX_PITCH[1] * _INV_SQRT2, MIX_PITCH[2] * _INV_SQRT2,
       MIX_PITCH[3] * _INV_SQRT2)
_MY = MIX_YAW
_MT = (-1.0, -1.0, -1.0, -1.0)
_UNALLOCATED_EPS = 1.2e-7
_ZR = (0.0 * _MR[0], 0.0 * _MR[1], 0.0 * _MR[2], 0.0 * _MR[3])
_ZP = (0.0 * _MP[0], 0.0 * _MP[1], 0.0 * _MP[2], 0.0 * _MP[3])
_ZY = (0.0 * _MY[0], 0.0 * _MY[1], 0.0 * _MY[2], 0.0 * _MY[3])
_ZT = (0.0 * _MT[0], 0.0 * _MT[1], 0.0 * _MT[2], 0.0 * _MT[3])
_Z_RP = ((_ZT[0] + _ZR[0]) + _ZP[0], (_ZT[1] + _ZR[1]) + _ZP[1], (_ZT[2] + _ZR[2]) + _ZP[2],
         (_ZT[3] + _ZR[3]) + _ZP[3])
_Z_YT = (_ZY[0] + _ZT[0], _ZY[1] + _ZT[1], _ZY[2] + _ZT[2], _ZY[3] + _ZT[3])
_I400 = 1.0 / math.radians(400.0)


# ---------------------------------------------------------------- scalar helpers

@njit
def _max(a: float, b: float) -> float:
    """Python's max(a, b): b only if b > a."""
    return b if b > a else a


@njit
def _min(a: float, b: float) -> float:
    """Python's min(a, b): b only if b < a."""
    return b if b < a else a


@njit
def lp_alpha(dt: float, cutoff_hz: float) -> float:
    """First-order low-pass blend factor for a step dt; 1.0 (no filtering) if cutoff <= 0."""
    if cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


@njit
def _add_if_not_nan(sp: float, add: float) -> float:
    """PX4 _addIfNotNan: sp + add if both are finite, add if sp is NaN, else sp."""
    if sp == sp:
        return sp + add if add == add else sp
    return add


@njit
def _qmul(aw: float, ax: float, ay: float, az: float, bw: float, bx: float, by: float, bz: float
          ) -> tuple[float, float, float, float]:
    """Hamilton product (rig.geometry.qmul's arithmetic)."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@njit
def _qnorm(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    return (w / n, x / n, y / n, z / n)


@njit
def _dcm_z(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z)


@njit
def _q_from_two_vectors(s0: float, s1: float, s2: float, d0: float, d1: float, d2: float
                        ) -> tuple[float, float, float, float]:
    """Shortest rotation taking s to d (rig.geometry.q_from_two_vectors's arithmetic)."""
    cx = s1 * d2 - s2 * d1
    cy = s2 * d0 - s0 * d2
    cz = s0 * d1 - s1 * d0
    dt = s0 * d0 + s1 * d1 + s2 * d2
    if math.sqrt(cx * cx + cy * cy + cz * cz) < 1e-5 and dt < 0.0:
        ax_, ay_, az_ = abs(s0), abs(s1), abs(s2)
        if ax_ < ay_:
            v0, v1, v2 = (1.0, 0.0, 0.0) if ax_ < az_ else (0.0, 0.0, 1.0)
        else:
            v0, v1, v2 = (0.0, 1.0, 0.0) if ay_ < az_ else (0.0, 0.0, 1.0)
        cx = s1 * v2 - s2 * v1
        cy = s2 * v0 - s0 * v2
        cz = s0 * v1 - s1 * v0
        w = 0.0
    else:
        w = dt + math.sqrt((s0 ** 2 + s1 ** 2 + s2 ** 2) * (d0 ** 2 + d1 ** 2 + d2 ** 2))
    return _qnorm(w, cx, cy, cz)


@njit
def _q_from_dcm(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float,
                r20: float, r21: float, r22: float) -> tuple[float, float, float, float]:
    """Rotation matrix (rows) -> unit quaternion, w >= 0 (rig.geometry.q_from_dcm's arithmetic)."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q0, q1, q2, q3 = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2.0
        q0, q1, q2, q3 = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2.0
        q0, q1, q2, q3 = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11) * 2.0
        q0, q1, q2, q3 = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if q0 < 0.0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    return _qnorm(q0, q1, q2, q3)


# ---------------------------------------------------------------- filters (filters.py)

@njit
def lp2p_apply(c: np.ndarray, ci: int, d: np.ndarray, di: int, x0: float, x1: float, x2: float
               ) -> tuple[float, float, float]:
    """PX4 LowPassFilter2p on 3 axes: coefficients c[ci:ci+6] (enabled, b0, b1, b2, a1, a2),
    state d[di:di+7] (d1 (3), d2 (3), started). The first sample starts it in steady state."""
    if c[ci] == 0.0:
        return (x0, x1, x2)
    b0, b1, b2, a1, a2 = c[ci + 1], c[ci + 2], c[ci + 3], c[ci + 4], c[ci + 5]
    if d[di + 6] == 0.0:
        s = b0 + b1 + b2
        d[di], d[di + 1], d[di + 2] = x0 / s, x1 / s, x2 / s
        d[di + 3], d[di + 4], d[di + 5] = d[di], d[di + 1], d[di + 2]
        d[di + 6] = 1.0
    d1x, d1y, d1z = d[di], d[di + 1], d[di + 2]
    d2x, d2y, d2z = d[di + 3], d[di + 4], d[di + 5]
    d0x = x0 - d1x * a1 - d2x * a2
    d0y = x1 - d1y * a1 - d2y * a2
    d0z = x2 - d1z * a1 - d2z * a2
    d[di + 3], d[di + 4], d[di + 5] = d1x, d1y, d1z
    d[di], d[di + 1], d[di + 2] = d0x, d0y, d0z
    return (d0x * b0 + d1x * b1 + d2x * b2, d0y * b0 + d1y * b1 + d2y * b2, d0z * b0 + d1z * b1 + d2z * b2)


@njit
def lp2p_reset(c: np.ndarray, ci: int, d: np.ndarray, di: int, x0: float, x1: float, x2: float) -> None:
    """Steady state at x (PX4 reset: delay elements x / (b0 + b1 + b2))."""
    s = c[ci + 1] + c[ci + 2] + c[ci + 3]
    d[di], d[di + 1], d[di + 2] = x0 / s, x1 / s, x2 / s
    d[di + 3], d[di + 4], d[di + 5] = d[di], d[di + 1], d[di + 2]
    d[di + 6] = 1.0


@njit
def angular_velocity_filter(P: np.ndarray, S: np.ndarray, w0: float, w1: float, w2: float, dt: float) -> None:
    """PX4 vehicle_angular_velocity: rates low-passed (IMU_GYRO_CUTOFF) -> S[RATEF], angular
    acceleration (difference x the nominal rate) low-passed (IMU_DGYRO_CUTOFF) -> S[ANGACC]. A gap
    over 5 nominal samples restarts both filters."""
    f = P[SAMPLE_HZ]
    if S[W_PREV_OK] == 0.0 or dt > 5.0 / f:
        if P[GYRO_C] != 0.0:
            lp2p_reset(P, GYRO_C, S, GYRO_D, w0, w1, w2)
        if P[DGYRO_C] != 0.0:
            lp2p_reset(P, DGYRO_C, S, DGYRO_D, 0.0, 0.0, 0.0)
        S[W_PREV], S[W_PREV + 1], S[W_PREV + 2] = w0, w1, w2
        S[W_PREV_OK] = 1.0
    r0, r1, r2 = (w0 - S[W_PREV]) * f, (w1 - S[W_PREV + 1]) * f, (w2 - S[W_PREV + 2]) * f
    S[W_PREV], S[W_PREV + 1], S[W_PREV + 2] = w0, w1, w2
    S[RATEF], S[RATEF + 1], S[RATEF + 2] = lp2p_apply(P, GYRO_C, S, GYRO_D, w0, w1, w2)
    S[ANGACC], S[ANGACC + 1], S[ANGACC + 2] = lp2p_apply(P, DGYRO_C, S, DGYRO_D, r0, r1, r2)


# ---------------------------------------------------------------- rate PID (rate_control.py)

@njit
def rate_pid(P: np.ndarray, S: np.ndarray, dt: float, sp0: float, sp1: float, sp2: float,
             w0: float, w1: float, w2: float) -> None:
    """PX4 RateControl on the filtered rates: torque -> S[TORQUE]; the integrator with PX4's
    i-factor, limit, and the mixer's saturation (S[RSATP], S[RSATN]) of the last tick."""
    angular_velocity_filter(P, S, w0, w1, w2, dt)
    for i in range(3):
        e = (sp0 if i == 0 else (sp1 if i == 1 else sp2)) - S[RATEF + i]
        S[TORQUE + i] = P[RATE_P + i] * e + S[RINT + i] - P[RATE_D + i] * S[ANGACC + i]
        if S[RSATP + i] != 0.0 and e > 0.0:
            e = 0.0
        if S[RSATN + i] != 0.0 and e < 0.0:
            e = 0.0
        f = e * _I400
        f = _max(0.0, 1.0 - f * f)
        v = S[RINT + i] + f * P[RATE_I + i] * e * dt
        lim = P[RATE_LIM + i]
        S[RINT + i] = _min(_max(v, -lim), lim)


# ---------------------------------------------------------------- attitude P (attitude_control.py)

@njit
def attitude_p(P: np.ndarray, S: np.ndarray, q0: float, q1: float, q2: float, q3: float, w: float) -> None:
    """PX4 AttitudeControl: attitude q and setpoint S[QSP] -> rate setpoint S[RATE_SP]."""
    d0, d1, d2, d3 = S[QSP], S[QSP + 1], S[QSP + 2], S[QSP + 3]
    ez0, ez1, ez2 = _dcm_z(q0, q1, q2, q3)
    ed0, ed1, ed2 = _dcm_z(d0, d1, d2, d3)
    r0, r1, r2, r3 = _q_from_two_vectors(ez0, ez1, ez2, ed0, ed1, ed2)
    if abs(r1) > 1.0 - 1e-5 or abs(r2) > 1.0 - 1e-5:
        r0, r1, r2, r3 = d0, d1, d2, d3
    else:
        r0, r1, r2, r3 = _qmul(r0, r1, r2, r3, q0, q1, q2, q3)
    m0, _, _, m3 = _qmul(r0, -r1, -r2, -r3, d0, d1, d2, d3)
    if m0 < 0.0:
        m0, m3 = -m0, -m3
    m0 = _min(_max(m0, -1.0), 1.0)
    m3 = _min(_max(m3, -1.0), 1.0)
    e0, e1, e2, e3 = _qmul(r0, r1, r2, r3, math.cos(w * math.acos(m0)), 0.0, 0.0, math.sin(w * math.asin(m3)))
    qe0, qe1, qe2, qe3 = _qmul(q0, -q1, -q2, -q3, e0, e1, e2, e3)
    sgn = 2.0 if qe0 >= 0.0 else -2.0
    kyaw = P[YAW_P] / w if w > 1e-4 else P[YAW_P]
    lr, lp, ly = P[RATE_MAX], P[RATE_MAX + 1], P[RATE_MAX + 2]
    S[RATE_SP] = _min(_max(sgn * qe1 * P[ROLL_P], -lr), lr)
    S[RATE_SP + 1] = _min(_max(sgn * qe2 * P[PITCH_P], -lp), lp)
    S[RATE_SP + 2] = _min(_max(sgn * qe3 * kyaw, -ly), ly)


# ---------------------------------------------------------------- mixer (mixer.py)

@njit
def _gain(d: tuple, a0: float, a1: float, a2: float, a3: float, hi: float) -> float:
    """PX4 computeDesaturationGain: k_min + k_max over the motors outside [0, hi]."""
    k_min = 0.0
    k_max = 0.0
    for i in range(4):
        ai = a0 if i == 0 else (a1 if i == 1 else (a2 if i == 2 else a3))
        di = d[i]
        if ai < 0.0:
            k = -ai / di
        elif ai > hi:
            k = (hi - ai) / di
        else:
            continue
        if k < k_min:
            k_min = k
        if k > k_max:
            k_max = k
    return k_min + k_max


@njit
def _in_range(a0: float, a1: float, a2: float, a3: float, hi: float) -> bool:
    """0 <= min(a) and max(a) <= hi, with Python's min/max over the four (NaN as CPython)."""
    lo = _min(_min(_min(a0, a1), a2), a3)
    up = _max(_max(_max(a0, a1), a2), a3)
    return 0.0 <= lo and up <= hi


@njit
def _desaturate(a0: float, a1: float, a2: float, a3: float, d: tuple, zd: tuple, increase_only: bool,
                hi: float) -> tuple[float, float, float, float]:
    """PX4 desaturateActuators: shift along d into range, then half again (signed-zero
    shortcut when already in range: see mixer.py)."""
    if _in_range(a0, a1, a2, a3, hi):
        return (a0 + zd[0], a1 + zd[1], a2 + zd[2], a3 + zd[3])
    g = _gain(d, a0, a1, a2, a3, hi)
    if increase_only and g < 0.0:
        return (a0, a1, a2, a3)
    a0, a1, a2, a3 = a0 + g * d[0], a1 + g * d[1], a2 + g * d[2], a3 + g * d[3]
    g = 0.5 * _gain(d, a0, a1, a2, a3, hi)
    return (a0 + g * d[0], a1 + g * d[1], a2 + g * d[2], a3 + g * d[3])


@njit
def mix_quad_x(thrust: float, ur: float, up: float, uy: float, out: np.ndarray, oi: int) -> None:
    """Quad-X allocation, PX4's sequential desaturation with MC_AIRMODE 0 (mixer.py's
    docstring): motors -> out[oi:oi+4], sat_pos -> out[oi+4:oi+7], sat_neg -> out[oi+7:oi+10]."""
    t = _min(_max(thrust, 0.0), 1.0)
    mr, mp = _MR, _MP
    a0, a1 = t + mr[0] * ur + mp[0] * up, t + mr[1] * ur + mp[1] * up
    a2, a3 = t + mr[2] * ur + mp[2] * up, t + mr[3] * ur + mp[3] * up
    if _in_range(a0, a1, a2, a3, 1.0):
        z = _Z_RP
        a0, a1, a2, a3 = a0 + z[0], a1 + z[1], a2 + z[2], a3 + z[3]
    else:
        a0, a1, a2, a3 = _desaturate(a0, a1, a2, a3, _MT, _ZT, True, 1.0)
        a0, a1, a2, a3 = _desaturate(a0, a1, a2, a3, _MR, _ZR, False, 1.0)
        a0, a1, a2, a3 = _desaturate(a0, a1, a2, a3, _MP, _ZP, False, 1.0)
    my = _MY
    a0, a1, a2, a3 = a0 + my[0] * uy, a1 + my[1] * uy, a2 + my[2] * uy, a3 + my[3] * uy
    if _in_range(a0, a1, a2, a3, 1.0):
        z = _Z_YT
        a0, a1, a2, a3 = a0 + z[0], a1 + z[1], a2 + z[2], a3 + z[3]
    else:
        a0, a1, a2, a3 = _desaturate(a0, a1, a2, a3, _MY, _ZY, False, 1.15)
        a0, a1, a2, a3 = _desaturate(a0, a1, a2, a3, _MT, _ZT, True, 1.0)
    m0 = _min(_max(a0, 0.0), 1.0)
    m1 = _min(_max(a1, 0.0), 1.0)
    m2 = _min(_max(a2, 0.0), 1.0)
    m3 = _min(_max(a3, 0.0), 1.0)
    ar, ap, ay = allocated(m0, m1, m2, m3)
    nr, np_, ny = ur - ar, up - ap, uy - ay
    eps = _UNALLOCATED_EPS
    out[oi], out[oi + 1], out[oi + 2], out[oi + 3] = m0, m1, m2, m3
    out[oi + 4] = 1.0 if nr > eps else 0.0
    out[oi + 5] = 1.0 if np_ > eps else 0.0
    out[oi + 6] = 1.0 if ny > eps else 0.0
    out[oi + 7] = 1.0 if nr < -eps else 0.0
    out[oi + 8] = 1.0 if np_ < -eps else 0.0
    out[oi + 9] = 1.0 if ny < -eps else 0.0


@njit
def allocated(m0: float, m1: float, m2: float, m3: float) -> tuple[float, float, float]:
    """The torque the motors produce (the allocator's getAllocatedControl)."""
    return ((_MR[0] * m0 + _MR[1] * m1 + _MR[2] * m2 + _MR[3] * m3) * 0.5,
            (_MP[0] * m0 + _MP[1] * m1 + _MP[2] * m2 + _MP[3] * m3) * 0.5,
            (_MY[0] * m0 + _MY[1] * m1 + _MY[2] * m2 + _MY[3] * m3) * 0.25)


# ---------------------------------------------------------------- velocity PID (position_control.py)

@njit
def vel_reset_xy(S: np.ndarray) -> None:
    """PX4 resetIntegralXY."""
    S[VINT] = 0.0
    S[VINT + 1] = 0.0


@njit
def vel_derivative(P: np.ndarray, S: np.ndarray, dt: float, v0: float, v1: float, v2: float) -> None:
    """The measured velocity's derivative, low-passed at MPC_VELD_LP -> S[VDOT]."""
    if S[VPREV_OK] != 0.0 and dt > 0.0:
        a = lp_alpha(dt, P[VELD_LP])
        for i in range(3):
            v = v0 if i == 0 else (v1 if i == 1 else v2)
            raw = (v - S[VPREV + i]) / dt
            S[VDOT + i] += a * (raw - S[VDOT + i])
    S[VPREV], S[VPREV + 1], S[VPREV + 2] = v0, v1, v2
    S[VPREV_OK] = 1.0


@njit
def vel_output(P: np.ndarray, S: np.ndarray, i: int, e: float) -> float:
    """Kp e + I - Kd dv/dt on axis i (NaN where e is NaN)."""
    return P[KP + i] * e + S[VINT + i] - P[KD + i] * S[VDOT + i]


@njit
def vel_integrate(P: np.ndarray, S: np.ndarray, dt: float, e0: float, e1: float, e2: float, use_sat: bool,
                  at_min: bool, at_max: bool, ax: float, ay: float, px: float, py: float) -> None:
    """The velocity integrator with PX4's anti-windup (VelocityPid's docstring)."""
    if use_sat:
        if (at_min and e2 >= 0.0) or (at_max and e2 <= 0.0):
            e2 = 0.0
        if ax * ax + ay * ay > px * px + py * py:
            arw = 2.0 / P[KP]
            e0 -= arw * (ax - px)
            e1 -= arw * (ay - py)
    if e0 == e0:
        S[VINT] += P[KI] * e0 * dt
    if e1 == e1:
        S[VINT + 1] += P[KI + 1] * e1 * dt
    if e2 == e2:
        S[VINT + 2] += P[KI + 2] * e2 * dt
    S[VINT + 2] = _max(-G, _min(G, S[VINT + 2]))


# ---------------------------------------------------------------- position control

@njit
def constrain_xy(v00: float, v01: float, v10: float, v11: float, vmax: float) -> tuple[float, float]:
    """PX4 ControlMath::constrainXY: v0 + v1 limited to |.| <= vmax, v0 first. NaN in v1: NaN."""
    sx, sy = v00 + v10, v01 + v11
    if math.hypot(sx, sy) <= vmax:
        return (sx, sy)
    if sx != sx or sy != sy:
        return (NAN, NAN)
    n0 = math.hypot(v00, v01)
    if n0 >= vmax:
        return (v00 / n0 * vmax, v01 / n0 * vmax)
    n1 = math.hypot(v10, v11)
    if n1 < 0.001:
        return (v00 / n0 * vmax, v01 / n0 * vmax)
    ux, uy = v10 / n1, v11 / n1
    m = ux * v00 + uy * v01
    c = v00 * v00 + v01 * v01 - vmax * vmax
    k = -m + math.sqrt(m * m - c)
    return (v00 + ux * k, v01 + uy * k)


@njit
def accel_to_attitude(P: np.ndarray, ax: float, ay: float, az: float, yaw: float, out: np.ndarray, oi: int) -> None:
    """PX4 _accelerationControl + thrust saturation + bodyzToAttitude (position_control.py's
    ``accel_to_attitude``). out[oi:oi+16]: q_sp (4), thrust, tilt, saturated, tilt_limited,
    xy_limited, at_min, at_max, requested a_x, a_y, produced a_x, a_y, a_z."""
    ax = ax if ax == ax else 0.0
    ay = ay if ay == ay else 0.0
    az = az if az == az else 0.0
    hover = P[HOVER]
    n = math.sqrt(ax * ax + ay * ay + G * G)
    bx, by, bz = -ax / n, -ay / n, G / n
    angle = math.acos(_max(-1.0, _min(1.0, bz)))
    tilt_limited = angle > P[TILT_MAX]
    if tilt_limited:
        angle = P[TILT_MAX]
        rn = math.hypot(bx, by)
        if rn < 1e-12:
            rx, ry = 1.0, 0.0
        else:
            rx, ry = bx / rn, by / rn
        s = math.sin(angle)
        bx, by, bz = s * rx, s * ry, math.cos(angle)
    thr_ned_z = az * hover / G - hover
    collective = _min(thr_ned_z / bz, -P[THR_MIN]) if bz > 1e-6 else -P[THR_MIN]
    tx, ty, tz = bx * collective, by * collective, bz * collective
    at_min = tz >= -P[THR_MIN]
    at_max = tz <= -P[THR_MAX]
    tmax2 = P[THR_MAX] * P[THR_MAX]
    xy_n = math.hypot(tx, ty)
    alloc = _min(xy_n, P[THR_XY_MARG])
    tz_max = math.sqrt(_max(tmax2 - alloc * alloc, 0.0))
    xy_limited = tz < -tz_max
    if xy_limited:
        tz = -tz_max
    xy_max_sq = tmax2 - tz * tz
    xy_max = math.sqrt(xy_max_sq) if xy_max_sq > 0.0 else 0.0
    if xy_n > xy_max:
        tx, ty = tx / xy_n * xy_max, ty / xy_n * xy_max
        xy_limited = True
    thrust = math.sqrt(tx * tx + ty * ty + tz * tz)
    if thrust > 1e-9:
        zx, zy, zz = -tx / thrust, -ty / thrust, -tz / thrust
    else:
        zx, zy, zz = 0.0, 0.0, 1.0
    tilt = math.acos(_max(-1.0, _min(1.0, zz)))
    if yaw != yaw:
        yaw = 0.0
    ycx, ycy = -math.sin(yaw), math.cos(yaw)
    xx = ycy * zz
    xy = -ycx * zz
    xz = ycx * zy - ycy * zx
    if zz < 0.0:
        xx, xy, xz = -xx, -xy, -xz
    if abs(zz) < 1e-6:
        xx, xy, xz = 0.0, 0.0, 1.0
    xn = math.sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / xn, xy / xn, xz / xn
    yx = zy * xz - zz * xy
    yy = zz * xx - zx * xz
    yz = zx * xy - zy * xx
    q0, q1, q2, q3 = _q_from_dcm(xx, yx, zx, xy, yy, zy, xz, yz, zz)
    g_over_h = G / hover
    out[oi], out[oi + 1], out[oi + 2], out[oi + 3] = q0, q1, q2, q3
    out[oi + 4], out[oi + 5] = thrust, tilt
    out[oi + 6] = 1.0 if (at_min or at_max or tilt_limited or xy_limited) else 0.0
    out[oi + 7] = 1.0 if tilt_limited else 0.0
    out[oi + 8] = 1.0 if xy_limited else 0.0
    out[oi + 9] = 1.0 if at_min else 0.0
    out[oi + 10] = 1.0 if at_max else 0.0
    out[oi + 11], out[oi + 12] = ax, ay
    out[oi + 13], out[oi + 14], out[oi + 15] = tx * g_over_h, ty * g_over_h, (tz + hover) * g_over_h


@njit
def xy_controlled(S: np.ndarray, r: int) -> bool:
    """Setpoint row r sets the horizontal position or velocity (else PX4 resets the
    horizontal velocity integrators)."""
    o = SPB + 10 * r
    return (S[o + 3] == S[o + 3] and S[o + 4] == S[o + 4]) or (S[o] == S[o] and S[o + 1] == S[o + 1])


@njit
def _pass(P: np.ndarray, S: np.ndarray, dt: float, r: int) -> bool:
    """PX4 PositionControl::update on setpoint row r; what the pass leaves in PX4's setpoint
    members goes to row SP_SCRATCH. True if it flies (x/y paired, every axis accelerated)."""
    o = SPB + 10 * r
    p0, p1, p2 = S[o], S[o + 1], S[o + 2]
    sv0, sv1, sv2 = S[o + 3], S[o + 4], S[o + 5]
    sa0, sa1, sa2 = S[o + 6], S[o + 7], S[o + 8]
    yaw = S[o + 9]
    E = EST
    if yaw == yaw:
        S[YAW_SP] = yaw
    paired = ((p0 == p0) == (p1 == p1)) and ((sv0 == sv0) == (sv1 == sv1)) and ((sa0 == sa0) == (sa1 == sa1))
    vpp0 = P[XY_P] * (p0 - S[E])
    vpp1 = P[XY_P] * (p1 - S[E + 1])
    vpp2 = P[Z_P] * (p2 - S[E + 2])
    vs0, vs1, vs2 = _add_if_not_nan(sv0, vpp0), _add_if_not_nan(sv1, vpp1), _add_if_not_nan(sv2, vpp2)
    z0 = vpp0 if vpp0 == vpp0 else 0.0
    z1 = vpp1 if vpp1 == vpp1 else 0.0
    vx, vy = constrain_xy(z0, z1, vs0 - z0, vs1 - z1, P[XY_VEL_MAX])
    vz = vs2
    if vz == vz:
        vz = _min(_max(vz, -P[Z_VEL_UP]), P[Z_VEL_DN])
    e0, e1, e2 = vx - S[E + 3], vy - S[E + 4], vz - S[E + 5]
    acc0 = _add_if_not_nan(sa0, vel_output(P, S, 0, e0))
    acc1 = _add_if_not_nan(sa1, vel_output(P, S, 1, e1))
    acc2 = _add_if_not_nan(sa2, vel_output(P, S, 2, e2))
    w = SPB + 10 * SP_SCRATCH
    S[w], S[w + 1], S[w + 2] = p0, p1, p2
    S[w + 3], S[w + 4], S[w + 5] = vx, vy, vz
    S[w + 6], S[w + 7], S[w + 8] = acc0, acc1, acc2
    S[w + 9] = yaw
    if not (acc0 == acc0 and acc1 == acc1 and acc2 == acc2):
        vel_integrate(P, S, dt, e0, e1, e2, False, False, False, 0.0, 0.0, 0.0, 0.0)
        return False
    o = A2A
    accel_to_attitude(P, acc0, acc1, acc2, S[YAW_SP], S, o)
    at_min, at_max = S[o + 9] != 0.0, S[o + 10] != 0.0
    ax, ay, px, py = S[o + 11], S[o + 12], S[o + 13], S[o + 14]
    vel_integrate(P, S, dt, e0, e1, e2, True, at_min, at_max, ax, ay, px, py)
    S[SAT], S[SAT + 1] = S[o + 9], S[o + 10]
    S[SAT + 2], S[SAT + 3], S[SAT + 4], S[SAT + 5] = ax, ay, px, py
    if S[o + 7] != 0.0 or S[o + 8] != 0.0:
        if ax * ax + ay * ay > px * px + py * py:
            ax, ay = px, py  # a limit acted: report what the thrust vector produces
    S[ACC], S[ACC + 1], S[ACC + 2] = ax, ay, acc2
    S[VSP], S[VSP + 1], S[VSP + 2] = vx, vy, vz
    S[QSP], S[QSP + 1], S[QSP + 2], S[QSP + 3] = S[o], S[o + 1], S[o + 2], S[o + 3]
    S[THRUST], S[TILT] = S[o + 4], S[o + 5]
    return paired


@njit
def position_control(P: np.ndarray, S: np.ndarray, dt: float, yaw_now: float, sp_mode: int,
                     use_fallback: bool, hold_all: bool) -> None:
    """One velocity-loop step on the estimate S[EST] (PositionControl.update): sp_mode 0
    holds position at S[HOLD], 1 flies row SP_ACTIVE, falling back to row SP_VALID if
    ``use_fallback``."""
    if hold_all:
        S[HOLD], S[HOLD + 1], S[HOLD + 2] = S[EST], S[EST + 1], S[EST + 2]
    if S[YAW_OK] == 0.0:
        S[YAW_SP] = yaw_now
        S[YAW_OK] = 1.0
    r = SP_ACTIVE
    if sp_mode == 0:
        r = SP_SCRATCH
        o = SPB + 10 * r
        S[o], S[o + 1], S[o + 2] = S[HOLD], S[HOLD + 1], S[HOLD + 2]
        for k in range(3, 10):
            S[o + k] = NAN
    vel_derivative(P, S, dt, S[EST + 3], S[EST + 4], S[EST + 5])
    if not xy_controlled(S, r):
        vel_reset_xy(S)
    S[OUTCOME] = 0.0
    if not _pass(P, S, dt, r):
        S[OUTCOME] = 1.0
        if not _pass(P, S, dt, SP_VALID if use_fallback else SP_SCRATCH):
            S[OUTCOME] = 2.0
            _pass(P, S, dt, SP_FAILSAFE)


# ---------------------------------------------------------------- the tick

@njit
def fc_tick(P: np.ndarray, S: np.ndarray, T: np.ndarray, t_ns: int, flags: int) -> bool:
    """One fc step at t_ns on the estimate S[EST:EST + 13] (pos (3), vel (3), quat (4), omega
    (3)): the position/velocity loop if 95 % of its period has passed (True if it ran), then
    attitude, filters, rate PID and mixer (motors -> S[MOTORS:MOTORS + 4]). ``flags``:
    F_OFFBOARD (fly setpoint row SP_ACTIVE, else hold), F_VALID (that row is valid),
    F_HOLD_ALL (latch the hold position here). Few arguments: numba's dispatch costs about
    0.1 us per argument."""
    sp_mode = 1 if flags & F_OFFBOARD else 0
    sp_valid = (flags & F_VALID) != 0
    hold_all = (flags & F_HOLD_ALL) != 0
    E = EST
    vdt = T[VEL_DT_NS]
    ran = T[LV_OK] == 0 or t_ns - T[LV] >= vdt - vdt // 20
    if ran:
        dt = P[VEL_DT] if T[LV_OK] == 0 else _min(_max((t_ns - T[LV]) * 1e-9, 1e-4), 0.1)
        w, x, y, z = S[E + 6], S[E + 7], S[E + 8], S[E + 9]
        yaw_now = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        use_fb = (sp_mode != 0 and not sp_valid and T[LAST_VALID_NS] >= 0
                  and t_ns < T[LAST_VALID_NS] + T[FALLBACK_NS])
        position_control(P, S, dt, yaw_now, sp_mode, use_fb, hold_all)
        T[LV_OK] = 1
        T[LV] = t_ns
    dtf = 0.004 if T[LF_OK] == 0 else _min(_max((t_ns - T[LF]) * 1e-9, 1e-5), 0.05)
    T[LF_OK] = 1
    T[LF] = t_ns
    attitude_p(P, S, S[E + 6], S[E + 7], S[E + 8], S[E + 9], P[YAW_W])
    rate_pid(P, S, dtf, S[RATE_SP], S[RATE_SP + 1], S[RATE_SP + 2], S[E + 10], S[E + 11], S[E + 12])
    ts = TSCALE
    mix_quad_x(S[THRUST], S[TORQUE] * P[ts], S[TORQUE + 1] * P[ts + 1], S[TORQUE + 2] * P[ts + 2], S, MIXOUT)
    for i in range(4):
        S[MOTORS + i] = S[MIXOUT + i]
    for i in range(3):
        S[RSATP + i] = S[MIXOUT + 4 + i]
        S[RSATN + i] = S[MIXOUT + 7 + i]
    return ran


# ---------------------------------------------------------------- offboard validity

@njit
def sp_validity(a: np.ndarray, o: int) -> int:
    """PX4's validity of the setpoint at a[o:o + 9] (position, velocity, acceleration;
    infinities already unset): 0 valid, 1 x/y unpaired, 2 an axis with no finite position,
    velocity or acceleration."""
    for g in range(3):
        x, y = a[o + 3 * g], a[o + 3 * g + 1]
        if (x == x) != (y == y):
            return 1
    for i in range(3):
        if a[o + i] != a[o + i] and a[o + 3 + i] != a[o + 3 + i] and a[o + 6 + i] != a[o + 6 + i]:
            return 2
    return 0


# ---------------------------------------------------------------- arrays

def _lp_coefs(sample_hz: float, cutoff_hz: float) -> tuple[float, float, float, float, float, float]:
    """LowPassFilter2p coefficients (enabled, b0, b1, b2, a1, a2): bilinear transform with the
    cutoff pre-warped, kept below 0.49 x the sample rate; disabled for cutoff <= 0."""
    if not (cutoff_hz > 0.0 and sample_hz > 0.0):
        return (0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    fc = min(cutoff_hz, 0.49 * sample_hz)
    ohm = math.tan(math.pi * fc / sample_hz)
    k = 2.0 * math.cos(math.pi / 4.0) * ohm  # sqrt(2) ohm
    c = 1.0 + k + ohm * ohm
    b0 = ohm * ohm / c
    return (1.0, b0, 2.0 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - k + ohm * ohm) / c)


def pack_params(p: object) -> np.ndarray:
    """FcParams -> the kernels' parameter array (P)."""
    a = np.zeros(N_P)
    a[KP:KP + 3] = (p.xy_vel_p, p.xy_vel_p, p.z_vel_p)  # type: ignore[attr-defined]
    a[KI:KI + 3] = (p.xy_vel_i, p.xy_vel_i, p.z_vel_i)  # type: ignore[attr-defined]
    a[KD:KD + 3] = (p.xy_vel_d, p.xy_vel_d, p.z_vel_d)  # type: ignore[attr-defined]
    for i, name in ((VELD_LP, "veld_lp_hz"), (XY_P, "xy_p"), (Z_P, "z_p"), (TILT_MAX, "tilt_max_rad"),
                    (THR_MIN, "thr_min"), (THR_MAX, "thr_max"), (THR_XY_MARG, "thr_xy_marg"),
                    (HOVER, "hover_thrust"), (XY_VEL_MAX, "xy_vel_max"), (Z_VEL_UP, "z_vel_max_up"),
                    (Z_VEL_DN, "z_vel_max_dn"), (ROLL_P, "roll_p"), (PITCH_P, "pitch_p"), (YAW_P, "yaw_p"),
                    (SAMPLE_HZ, "rate_loop_hz"), (VEL_DT, "velocity_dt_s")):
        a[i] = float(getattr(p, name))
    a[YAW_W] = min(max(float(p.yaw_weight), 0.0), 1.0)  # type: ignore[attr-defined]
    a[RATE_MAX:RATE_MAX + 3] = (p.rollrate_max_rad, p.pitchrate_max_rad, p.yawrate_max_rad)  # type: ignore[attr-defined]
    a[RATE_P:RATE_P + 3] = p.rate_p  # type: ignore[attr-defined]
    a[RATE_I:RATE_I + 3] = p.rate_i  # type: ignore[attr-defined]
    a[RATE_D:RATE_D + 3] = p.rate_d  # type: ignore[attr-defined]
    a[RATE_LIM:RATE_LIM + 3] = p.rate_int_lim  # type: ignore[attr-defined]
    a[TSCALE:TSCALE + 3] = p.torque_scale  # type: ignore[attr-defined]
    a[GYRO_C:GYRO_C + 6] = _lp_coefs(p.rate_loop_hz, p.gyro_lp_hz)  # type: ignore[attr-defined]
    a[DGYRO_C:DGYRO_C + 6] = _lp_coefs(p.rate_loop_hz, p.dgyro_lp_hz)  # type: ignore[attr-defined]
    return a


def new_state(p: object, initial_pos_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The kernels' state array (S): everything zero, attitude setpoint level, thrust and
    motors at hover, velocity setpoint unset."""
    s = np.zeros(N_S)
    s[HOLD:HOLD + 3] = initial_pos_ned
    s[QSP] = 1.0
    s[THRUST] = p.hover_thrust  # type: ignore[attr-defined]
    s[VSP:VSP + 3] = NAN
    s[MOTORS:MOTORS + 4] = p.hover_thrust  # type: ignore[attr-defined]
    s[EST + 6] = 1.0
    s[SPB:SPB + 40] = NAN
    s[SPB + 10 * SP_FAILSAFE + 3:SPB + 10 * SP_FAILSAFE + 6] = 0.0  # PX4's failsafe setpoint: stop
    return s


def setpoint_rows(S: np.ndarray) -> np.ndarray:
    """The (4, 10) view of S's setpoint rows (active, last valid, scratch, failsafe)."""
    return S[SPB:SPB + 40].reshape(4, 10)


def new_timing(p: object) -> np.ndarray:
    """The loop-time array (T, int64 ns)."""
    t = np.zeros(N_T, dtype=np.int64)
    t[VEL_DT_NS] = round(p.velocity_dt_s * 1e9)  # type: ignore[attr-defined]
    t[LAST_VALID_NS] = -1
    t[FALLBACK_NS] = round(p.fallback_timeout_s * 1e9)  # type: ignore[attr-defined]
    return t


def load() -> None:
    """Load (or compile) the kernels an fc process calls on every tick, on scratch arrays.
    numba's first call in a process costs 0.1-0.2 s on a quiet machine even with the cache
    warm (seconds on a loaded one): the fc core pays it when it is built, before its node
    announces itself, never inside its real-time loop."""
    p = FcParams()
    P, S, T = pack_params(p), new_state(p, (0.0, 0.0, -2.0)), new_timing(p)
    fc_tick(P, S, T, 0, 0)
    sp_validity(S, SPB)


@warmer
def _warm() -> None:
    """Compile (or load) the fc kernels: one tick and the stage kernels the classes call."""
    load()
    p = FcParams()
    P, S = pack_params(p), new_state(p)
    vel_integrate(P, S, 0.01, 0.0, 0.0, 0.0, True, False, False, 0.0, 0.0, 0.0, 0.0)
    vel_output(P, S, 0, 0.0)
    vel_derivative(P, S, 0.01, 0.0, 0.0, 0.0)
    vel_reset_xy(S)
    accel_to_attitude(P, 0.0, 0.0, 0.0, 0.0, S, A2A)
    constrain_xy(0.0, 0.0, 0.0, 0.0, 1.0)
    position_control(P, S, 0.01, 0.0, 0, False, False)
    attitude_p(P, S, 1.0, 0.0, 0.0, 0.0, 0.4)
    rate_pid(P, S, 0.004, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    mix_quad_x(0.5, 0.0, 0.0, 0.0, S, MIXOUT)
    lp2p_apply(P, GYRO_C, S, GYRO_D, 0.0, 0.0, 0.0)
    lp2p_reset(P, GYRO_C, S, GYRO_D, 0.0, 0.0, 0.0)
    angular_velocity_filter(P, S, 0.0, 0.0, 0.0, 0.004)
    lp_alpha(0.01, 5.0)
    allocated(0.5, 0.5, 0.5, 0.5)
