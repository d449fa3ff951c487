"""rig.sysid: delay embedding, DMDc, HAVOKc, model files, metrics, Pareto, cable length.

All data is synthetic and seeded, so every tolerance below is a property of the method, not
of luck; each states why it is what it is. The whole file runs in a few seconds.
"""

from __future__ import annotations

import json
import math
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose, assert_array_equal

from rig.errors import ModelFileError, RigError
from rig.sysid import (
    LinearModel,
    ParetoPoint,
    convergence,
    delay_embed,
    delay_form,
    double_pendulum_modes,
    estimate_length,
    evaluate,
    fit_dmdc,
    fit_havokc,
    free_floating_omega,
    knee,
    nmae,
    open_loop,
    pareto_front,
    pareto_search,
    plot_pareto,
    plot_prediction,
    snapshots,
    stabilise_delay_form,
)
from rig.sysid.length import AttitudeLoop, hooked_swing_mode, length_from_frequency_hooked

TS = 0.03  # s, the thesis's MPC sample time
M_VEH, M_PAY = 0.66, 0.2  # kg, the thesis vehicle and single payload


# --------------------------------------------------------------------------- fixtures
def _arx_system(seed: int = 0, rho: float = 0.9):
    """A stable 2-output, 1-input ARX of order 3.

    y_{k+1} = A1 y_k + A2 y_{k-1} + A3 y_{k-2} + B u_k, spectral radius rho."""
    rng = np.random.default_rng(seed)
    A_y = rng.standard_normal((2, 6)) * 0.5
    B_y = rng.standard_normal((2, 1))
    A, _ = delay_form(A_y, B_y, 3)
    r = rho / np.max(np.abs(np.linalg.eigvals(A)))
    for i in range(3):  # scaling block i by r^(i+1) scales every eigenvalue by r
        A_y[:, 2 * i : 2 * i + 2] *= r ** (i + 1)
    return A_y, B_y


def _simulate_arx(A_y, B_y, n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 1))
    y = np.zeros((n, 2))
    for k in range(2, n - 1):
        x = np.concatenate([y[k], y[k - 1], y[k - 2]])
        y[k + 1] = A_y @ x + B_y @ u[k]
    return y, u


def _swing_plant(n: int, seed: int, noise: float = 0.0, f_hz: float = 0.805, zeta: float = 0.05):
    """Velocity (first-order drag, tau 2 s) and a damped swing at f_hz driven by acceleration.

    Continuous model, discretised exactly (zero-order hold) at TS. Input: random steps held
    1-4 s (like velocity-step flights) plus white dither. Returns y (n, 2), u (n, 1), the
    true discrete eigenvalues. Noise is white, `noise` times each output's std.
    """
    rng = np.random.default_rng(seed)
    w0 = 2 * np.pi * f_hz / np.sqrt(1 - zeta**2)  # so the damped frequency is f_hz
    Ac = np.array([[-0.5, 0, 0], [0, 0, 1], [0, -(w0**2), -2 * zeta * w0]])
    Bc = np.array([[1.0], [0.0], [-0.5]])
    big = np.zeros((4, 4))
    big[:3, :3], big[:3, 3:] = Ac * TS, Bc * TS
    E = scipy.linalg.expm(big)
    Ad, Bd = E[:3, :3], E[:3, 3]
    u = np.zeros(n)
    k = 0
    while k < n:
        hold = int(rng.uniform(1, 4) / TS)
        u[k : k + hold] = rng.uniform(-2, 2)
        k += hold
    u += 0.2 * rng.standard_normal(n)
    x = np.zeros(3)
    y = np.zeros((n, 2))
    for k in range(n):
        y[k] = x[:2]
        x = Ad @ x + Bd * u[k]
    y += noise * rng.standard_normal(y.shape) * y.std(axis=0)
    return y, u[:, None], np.linalg.eigvals(Ad)


@pytest.fixture(scope="module")
def swing_data():
    """170 s at TS: 120 s training, 50 s test (the thesis's held-out window), 1 % noise."""
    y, u, eig = _swing_plant(5667, seed=7, noise=0.01)
    split = 4000
    return y[:split], u[:split], y[split:], u[split:], eig


def _small_model(method: str = "dmdc") -> LinearModel:
    A_y, B_y = _arx_system()
    A, B = delay_form(A_y, B_y, 3)
    C = np.zeros((2, 6))
    C[:, :2] = np.eye(2)
    return LinearModel(
        A=A, B=B, C=C, ts_s=TS, q=3, p=7, ny=2, nu=1, method=method,
        y_mean=np.array([0.5, -0.1]), u_mean=np.array([0.25]),
        fit={"test": {"nmae": {"v_n": 0.01, "swing_n": 0.02}, "nmae_mean": 0.015}},
        sources=[{"path": "recordings/a/run.mcap", "sha256": "ab" * 32}],
    )  # fmt: skip


# --------------------------------------------------------------------------- embedding
def test_delay_embed_indexing_hand_example():
    # y_k = [k, 10 k] for k = 0..4, q = 3: row j = [y_{j+2}; y_{j+1}; y_j]
    y = np.array([[0, 0], [1, 10], [2, 20], [3, 30], [4, 40]], dtype=float)
    X = delay_embed(y, 3)
    expected = np.array(
        [
            [2, 20, 1, 10, 0, 0],
            [3, 30, 2, 20, 1, 10],
            [4, 40, 3, 30, 2, 20],
        ],
        dtype=float,
    )
    assert_array_equal(X, expected)


def test_snapshots_align_state_input_and_next_state():
    y = np.arange(4.0)  # ny = 1: y_k = k
    u = np.array([100.0, 101.0, 102.0, 103.0])
    s = snapshots(y, u, 2)
    # columns are k = 1, 2 (k0 = q-1 = 1 .. N-2 = 2)
    assert s.k0 == 1 and s.m == 2
    assert_array_equal(s.X, [[1, 2], [0, 1]])
    assert_array_equal(s.X_next, [[2, 3], [1, 2]])
    assert_array_equal(s.U, [[101, 102]])  # u_k, aligned with x_k
    assert_array_equal(s.Y_next, [[2, 3]])


def test_delay_embed_rejects_too_few_samples():
    with pytest.raises(ValueError, match="fewer than q"):
        delay_embed(np.zeros((2, 2)), 3)


# --------------------------------------------------------------------------- DMDc
def test_dmdc_recovers_arx_exactly_without_noise():
    A_y, B_y = _arx_system()
    y, u = _simulate_arx(A_y, B_y, 2000)
    model = fit_dmdc(y, u, q=3, ts_s=TS, y_mean=np.zeros(2), u_mean=np.zeros(1))
    assert model.p == 7  # full rank: n + nu = 6 + 1
    # exact data, least squares on a well-conditioned 7 x 1997 problem: only round-off left
    assert_allclose(model.A[:2], A_y, atol=1e-8)
    assert_allclose(model.B[:2], B_y, atol=1e-8)
    # the rest is the shift structure
    assert_array_equal(model.A[2:], np.hstack([np.eye(4), np.zeros((4, 2))]))
    assert_array_equal(model.B[2:], np.zeros((4, 1)))
    assert_array_equal(model.C, np.hstack([np.eye(2), np.zeros((2, 4))]))


def test_dmdc_recovers_arx_with_small_noise():
    A_y, B_y = _arx_system()
    y, u = _simulate_arx(A_y, B_y, 20000)
    rng = np.random.default_rng(5)
    y_noisy = y + 1e-4 * y.std(axis=0) * rng.standard_normal(y.shape)
    model = fit_dmdc(y_noisy, u, q=3, ts_s=TS)
    # 1e-4 relative output noise: the estimate scatters by ~noise/sqrt(N) (~7e-7) times the
    # conditioning of the ARX regression, and the errors-in-variables bias is ~noise^2; the
    # observed error is 1.9e-6 at this seed, so 2e-5 is a 10x margin.
    assert_allclose(model.A[:2], A_y, atol=2e-5)
    assert_allclose(model.B[:2], B_y, atol=2e-5)


def test_dmdc_rank_truncation_and_bad_p():
    A_y, B_y = _arx_system()
    y, u = _simulate_arx(A_y, B_y, 500)
    assert fit_dmdc(y, u, q=3, p=4, ts_s=TS).p == 4
    with pytest.raises(ValueError, match="outside 1 .. 7"):
        fit_dmdc(y, u, q=3, p=8, ts_s=TS)
    with pytest.raises(TypeError):
        fit_dmdc(y, u, q=3, ts_s=TS, rank=3)  # unknown keyword


def test_dmdc_swing_frequency_matches_truth(swing_data):
    y_tr, u_tr, _, _, true_eig = swing_data
    model = fit_dmdc(y_tr, u_tr, q=10, ts_s=TS)
    lam = model.eigvals()
    osc = lam[lam.imag > 1e-6]
    dominant = osc[np.argmax(np.abs(osc))]  # the swing: the least-damped oscillatory mode
    f_model = np.angle(dominant) / (2 * np.pi * TS)
    f_true = np.max(np.angle(true_eig)) / (2 * np.pi * TS)
    assert f_true == pytest.approx(0.805, rel=1e-9)
    # 1 % output noise over 120 s, q = 10: the observed error is 0.19 % (the noise biases the
    # regression); 0.5 % is the requirement
    assert abs(f_model - f_true) / f_true < 0.005


def test_havokc_close_to_dmdc_and_stable(swing_data):
    y_tr, u_tr, y_te, u_te, _ = swing_data
    dmdc = fit_dmdc(y_tr, u_tr, q=10, ts_s=TS)
    hav = fit_havokc(y_tr, u_tr, q=10, p=15, ts_s=TS)
    e_dmdc = evaluate(dmdc, y_te, u_te)["nmae_mean"]
    e_hav = evaluate(hav, y_te, u_te)["nmae_mean"]
    assert np.max(np.abs(hav.eigvals())) < 1.0
    assert e_hav <= 1.5 * e_dmdc, (e_hav, e_dmdc)
    assert hav.method == "havokc" and hav.p == 15
    assert_array_equal(hav.A[2:], np.hstack([np.eye(18), np.zeros((18, 2))]))
    assert_array_equal(hav.B[2:], 0.0)


@pytest.mark.parametrize("stabilise", ["scale", "reflect"])
def test_havokc_stabilises_a_growing_swing(stabilise: str):
    # a slightly unstable swing (zeta = -0.005, |lambda| = 1.00076): DMDc reproduces the
    # instability, HAVOKc pulls it inside the unit circle in v and again after the reset
    y, u, _ = _swing_plant(3000, seed=4, noise=0.001, zeta=-0.005)
    assert fit_dmdc(y, u, q=8, ts_s=TS).spectral_radius() > 1.0
    hav = fit_havokc(y, u, q=8, p=12, ts_s=TS, stabilise=stabilise)
    report = hav.fit["train"]
    assert report["v_moved"] == 2 and report["final_moved"] >= 1
    assert hav.spectral_radius() < 1.0
    lam = hav.eigvals()
    osc = lam[lam.imag > 1e-6]
    f = np.angle(osc[np.argmax(np.abs(osc))]) / (2 * np.pi * TS)
    # the phase is kept when pulling in; the v-space step costs ~0.4 % in frequency here
    assert f == pytest.approx(0.805, rel=0.01)


def test_havokc_at_full_rank_equals_dmdc(swing_data):
    # with p = n + nu, the v coordinates are an invertible change of basis, so the top rows
    # are the same least-squares problem (stable data: no eigenvalue is moved)
    y_tr, u_tr, _, _, _ = swing_data
    dmdc = fit_dmdc(y_tr, u_tr, q=6, ts_s=TS)
    hav = fit_havokc(y_tr, u_tr, q=6, p=13, ts_s=TS)
    assert hav.fit["train"]["v_moved"] == 0 and hav.fit["train"]["final_moved"] == 0
    # equal up to round-off through two different SVDs (observed 2e-13)
    assert_allclose(hav.A[:2], dmdc.A[:2], atol=1e-10)
    assert_allclose(hav.B[:2], dmdc.B[:2], atol=1e-10)


def test_stabilise_delay_form_moves_only_the_unstable_eigenvalues():
    rng = np.random.default_rng(0)
    q, ny = 5, 2
    A, _ = delay_form(rng.standard_normal((ny, q * ny)) * 0.5, np.zeros((ny, 1)), q)
    lam = np.linalg.eigvals(A)
    assert np.sum(np.abs(lam) >= 1) >= 2  # this seed has unstable eigenvalues
    A2, report = stabilise_delay_form(A, q, ny, radius=0.999)
    lam2 = np.linalg.eigvals(A2)
    assert report["final_scale"] is None  # the exact partial placement worked
    assert_array_equal(A2[ny:], A[ny:])  # shift structure untouched
    assert np.max(np.abs(lam2)) < 1.0
    # stable eigenvalues unchanged and unstable ones at radius with their phase: the
    # placement is exact up to eigenvalue round-off (~1e-12 for this 10 x 10)
    expected = np.where(np.abs(lam) >= 1, 0.999 * lam / np.abs(lam), lam)
    for z in expected:
        assert np.min(np.abs(lam2 - z)) < 1e-9


# --------------------------------------------------------------------------- model
def test_predict_equals_manual_recursion():
    model = _small_model()
    rng = np.random.default_rng(2)
    y_hist = rng.standard_normal((5, 2))
    u_seq = rng.standard_normal((40, 1))
    x = model.initial_state(y_hist)
    newest_first = np.concatenate([y_hist[4], y_hist[3], y_hist[2]])
    assert_array_equal(x, newest_first - np.tile(model.y_mean, 3))
    expected = []
    for k in range(40):
        x = model.A @ x + model.B @ (u_seq[k] - model.u_mean)
        expected.append(model.C @ x + model.y_mean)
    # same operations in the same order: equal to the last bit but for BLAS summation order
    y_pred = model.predict(model.initial_state(y_hist), u_seq)
    assert_allclose(y_pred, np.array(expected), rtol=1e-12, atol=1e-12)


def test_open_loop_prediction_of_exact_model_matches_data():
    A_y, B_y = _arx_system()
    y, u = _simulate_arx(A_y, B_y, 400)
    model = fit_dmdc(y, u, q=3, ts_s=TS, y_mean=np.zeros(2), u_mean=np.zeros(1))
    pred = open_loop(model, y[100:], u[100:])
    assert_array_equal(pred.index, np.arange(3, 300))
    # exact model: the open-loop error is round-off growing over 297 steps of a rho=0.9 system
    assert_allclose(pred.y_pred, pred.y_true, atol=1e-8)
    assert evaluate(model, y[100:], u[100:])["nmae_mean"] < 1e-8


def test_nmae_hand_example():
    y_true = np.array([[0.0, 1.0], [2.0, 1.0], [4.0, 3.0]])
    y_pred = np.array([[1.0, 1.0], [2.0, 2.0], [4.0, 3.0]])
    # output 0: mean |err| 1/3 over range 4; output 1: 1/3 over range 2
    assert_allclose(nmae(y_true, y_pred), [1 / 12, 1 / 6], rtol=1e-15)
    assert nmae(y_true, np.full_like(y_true, np.inf))[0] == math.inf


def test_model_save_load_round_trip(tmp_path: Path):
    model = _small_model()
    path = model.save(tmp_path / "models" / "m.npz")
    loaded = LinearModel.load(path)
    for name in ("A", "B", "C", "y_mean", "u_mean"):
        assert_array_equal(getattr(loaded, name), getattr(model, name))
    for name in ("ts_s", "q", "p", "ny", "nu", "method", "output_names", "input_names", "fit",
                 "sources", "rig_version", "created_utc", "format_version"):  # fmt: skip
        assert getattr(loaded, name) == getattr(model, name), name
    assert loaded == model  # value equality over arrays and metadata (not file_path)
    assert loaded.file_path == str(path)
    assert not (tmp_path / "models" / "m.npz.part").exists()
    with np.load(path, allow_pickle=False) as z:  # no pickle anywhere in the file
        assert json.loads(str(z["meta"][()]))["format_version"] == 1


def _rewrite(path: Path, **changes) -> None:
    """Rewrite a saved model with some arrays/meta keys replaced (None deletes)."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"][()]))
    for key, value in changes.items():
        target = arrays if key in arrays and key != "meta" else meta
        if value is None:
            target.pop(key)
        else:
            target[key] = value
    arrays["meta"] = np.array(json.dumps(meta))
    with open(path, "wb") as f:
        np.savez(f, **arrays)


@pytest.mark.parametrize(
    "case, match",
    [
        ("missing", "file not found"),
        ("truncated", "not a valid .npz"),
        ("garbage", "not a valid .npz"),
        ("bare_npy", "not an .npz"),
        ("wrong_version", "format_version 2 is not supported"),
        ("no_version", "missing format_version"),
        ("missing_array", "missing array 'B'"),
        ("missing_meta_key", "missing metadata key 'ts_s'"),
        ("bad_shape", r"A has shape \(4, 4\)"),
        ("bad_q", r"A has shape \(6, 6\) but q=4"),
        ("not_a_model", "not a rig model file"),
    ],
)
def test_model_load_errors_are_one_line(tmp_path: Path, case: str, match: str):
    path = tmp_path / "m.npz"
    if case != "missing":
        _small_model().save(path)
    if case == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif case == "garbage":
        path.write_text("this is not a model\nat all\n")
    elif case == "bare_npy":
        with open(path, "wb") as f:
            np.save(f, np.zeros(3))
    elif case == "wrong_version":
        _rewrite(path, format_version=2)
    elif case == "no_version":
        _rewrite(path, format_version=None)
    elif case == "missing_array":
        _rewrite(path, B=None)
    elif case == "missing_meta_key":
        _rewrite(path, ts_s=None)
    elif case == "bad_shape":
        _rewrite(path, A=np.zeros((4, 4)))
    elif case == "bad_q":
        _rewrite(path, q=4)
    elif case == "not_a_model":
        _rewrite(path, format="something-else")
    with pytest.raises(ModelFileError, match=match) as info:
        LinearModel.load(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"model {path}:")
    assert isinstance(info.value, RigError)


def test_truncated_zip_is_really_a_zip_error(tmp_path: Path):
    path = _small_model().save(tmp_path / "m.npz")
    assert zipfile.is_zipfile(path)
    path.write_bytes(path.read_bytes()[:-30])  # lose the end of the central directory
    with pytest.raises(ModelFileError, match="not a valid .npz"):
        LinearModel.load(path)


def test_check_compatible_names_the_mismatch(tmp_path: Path):
    path = _small_model().save(tmp_path / "x.npz")
    model = LinearModel.load(path)
    model.check_compatible(0.03, ("v_n", "swing_n"), ("acc_sp_n",))  # fits: no error
    with pytest.raises(ModelFileError) as info:
        model.check_compatible(0.02, ("v_n", "swing_n"), ("acc_sp_n",))
    assert str(info.value) == f"model {path}: Ts 0.03 s does not match the profile's 0.02 s"
    with pytest.raises(ModelFileError, match="outputs"):
        model.check_compatible(0.03, ("v_n", "v_e"), ("acc_sp_n",))
    with pytest.raises(ModelFileError, match="inputs"):
        model.check_compatible(0.03, ("v_n", "swing_n"), ("acc_sp_e",))


def test_model_rejects_inconsistent_construction():
    with pytest.raises(ValueError, match="A has shape"):
        LinearModel(A=np.zeros((3, 3)), B=np.zeros((4, 1)), C=np.zeros((2, 4)), ts_s=TS, q=2,
                    p=3, ny=2, nu=1, method="dmdc")  # fmt: skip
    with pytest.raises(ValueError, match="method"):
        LinearModel(A=np.zeros((4, 4)), B=np.zeros((4, 1)), C=np.zeros((2, 4)), ts_s=TS, q=2,
                    p=3, ny=2, nu=1, method="arx")  # fmt: skip


# --------------------------------------------------------------------------- length
def _swing_angle(length_m: float, seed: int, fs: float = 100.0, duration_s: float = 60.0):
    w = free_floating_omega(length_m, M_VEH, M_PAY)
    zeta = 0.01
    t = np.arange(int(duration_s * fs)) / fs
    rng = np.random.default_rng(seed)
    theta = 0.2 * np.exp(-zeta * w * t) * np.cos(w * np.sqrt(1 - zeta**2) * t + 0.3)
    return theta + 0.01 + 0.005 * rng.standard_normal(t.size)  # offset, sensor noise


def test_hooked_swing_mode_without_a_hook_is_the_free_floating_swing():
    # h = 0: the tension passes through the CoM, the attitude loop never acts, and the mode is
    # the undamped free-floating pendulum (to rounding).
    for length_m in (0.3, 0.5, 1.0):
        lam = hooked_swing_mode(length_m, M_VEH, M_PAY, 0.0)
        assert lam.imag == pytest.approx(free_floating_omega(length_m, M_VEH, M_PAY), rel=1e-9)
        assert abs(lam.real) < 1e-9


def test_hooked_swing_mode_slows_with_the_hook_and_inverts():
    # A hook below the CoM: the tension's moment tilts the frame against its attitude loop; the
    # swing slows and the loop's rate damping damps it (rig's fc: 2 cm -> 0.747 Hz, sigma
    # -0.27 1/s against 0.805 Hz; the lockstep flight measured 0.746 Hz:
    # test_identify_workflow.py). The inverse recovers the length to the bisection's precision.
    f0 = free_floating_omega(0.5, M_VEH, M_PAY)
    lams = [hooked_swing_mode(0.5, M_VEH, M_PAY, h) for h in (0.0, 0.01, 0.02, 0.05)]
    assert all(a.imag > b.imag for a, b in zip(lams, lams[1:]))
    assert lams[2].imag / (2 * math.pi) == pytest.approx(0.747, abs=0.001)
    assert lams[2].real == pytest.approx(-0.27, abs=0.01)
    assert lams[2].imag < f0
    for h in (0.0, 0.02, 0.05):
        f = hooked_swing_mode(0.8, M_VEH, M_PAY, h).imag / (2 * math.pi)
        assert length_from_frequency_hooked(f, M_VEH, M_PAY, h) == pytest.approx(0.8, rel=1e-9)
    with pytest.raises(ValueError, match="outside"):
        length_from_frequency_hooked(50.0, M_VEH, M_PAY, 0.02)
    # an infinitely stiff attitude loop (here: 1000 x the P gains) removes the hook's effect
    stiff = AttitudeLoop(attitude_p=4e3, rate_p=150.0, rate_i=0.0, rate_d=0.0)
    assert hooked_swing_mode(0.5, M_VEH, M_PAY, 0.05, stiff).imag == pytest.approx(f0, rel=1e-3)


def test_free_floating_worked_check():
    # the thesis (docs/thesis.md): M 0.66, m 0.2, l 0.5 -> 5.056 rad/s free, 4.429 rad/s fixed,
    # with g = 9.81; the rig's g is PX4's standard 9.80665, which scales both by sqrt(9.80665/9.81)
    g_ratio = math.sqrt(9.80665 / 9.81)
    assert free_floating_omega(0.5, M_VEH, M_PAY) == pytest.approx(5.056 * g_ratio, abs=5e-4)
    assert free_floating_omega(0.5, M_VEH, 0.0) == pytest.approx(4.429 * g_ratio, abs=5e-4)


@pytest.mark.parametrize("length_m", [0.3, 0.5, 1.0])
def test_length_estimate_within_one_percent(length_m: float):
    est = estimate_length(_swing_angle(length_m, seed=int(length_m * 10)), 100.0, M_VEH, M_PAY)
    assert est.resolution_hz <= 0.01
    # l ~ 1/f^2, so 1 % in l is 0.5 % in f; with 60 s of data and the interpolated peak the
    # observed error is < 0.03 % (0.02 %, 0.026 %, 0.004 % for 0.3, 0.5, 1.0 m)
    assert est.length_m == pytest.approx(length_m, rel=0.01)
    # the fixed-pivot formula reads short by exactly M/(M+m) for the same peak
    assert est.naive_length_m / est.length_m == pytest.approx(M_VEH / (M_VEH + M_PAY), rel=1e-12)
    assert est.naive_length_m < 0.8 * length_m
    lo, hi = est.band_hz
    assert lo < est.freq_hz < hi


def test_length_estimate_without_refinement_is_bin_limited():
    # the thesis's plain peak bin (0.0061 Hz spacing here): observed -0.23 %, within 1 %
    est = estimate_length(_swing_angle(0.5, seed=1), 100.0, M_VEH, M_PAY, refine=False)
    assert est.length_m == pytest.approx(0.5, rel=0.01)


def test_length_convergence_over_windows():
    points = convergence(_swing_angle(0.5, seed=2), 100.0, M_VEH, M_PAY, [10, 30, 60])
    assert [p.window_s for p in points] == [10, 30, 60]
    assert all(abs(p.length_m - 0.5) / 0.5 < 0.01 for p in points)
    with pytest.raises(ValueError, match="outside"):
        convergence(_swing_angle(0.5, seed=2), 100.0, M_VEH, M_PAY, [120])


@pytest.mark.parametrize(
    "m1, l1, m2, l2", [(0.2, 0.5, 0.1, 0.6), (0.13, 0.325, 0.07, 0.5), (1.0, 1.0, 1.0, 1.0)]
)
def test_double_pendulum_modes_match_eigen_solution(m1, l1, m2, l2):
    g = 9.81
    # linearised Lagrangian of a fixed-pivot double pendulum in (theta1, theta2)
    mass = np.array([[(m1 + m2) * l1**2, m2 * l1 * l2], [m2 * l1 * l2, m2 * l2**2]])
    stiff = np.diag([(m1 + m2) * g * l1, m2 * g * l2])
    w_ref = np.sqrt(scipy.linalg.eigh(stiff, mass, eigvals_only=True))
    w = double_pendulum_modes(m1, l1, m2, l2, g)
    assert_allclose(w, w_ref, rtol=1e-9)  # closed form vs LAPACK: round-off only


# --------------------------------------------------------------------------- Pareto
def _pt(size: int, err: float, p: int = 1) -> ParetoPoint:
    return ParetoPoint(q=size // 2, p=p, n_states=size, n_params=0, nmae=(err, err),
                       nmae_mean=err, fit_time_s=0.0, method="dmdc")  # fmt: skip


def test_pareto_front_is_non_dominated_and_knee_is_the_bend():
    pts = [_pt(2, 1.0), _pt(4, 0.3), _pt(4, 0.5), _pt(6, 0.12), _pt(8, 0.1), _pt(10, 0.09),
           _pt(12, 0.2), _pt(16, 0.085), _pt(20, math.inf), _pt(6, 0.12, p=2)]  # fmt: skip
    front = pareto_front(pts)
    assert [(p.n_states, p.nmae_mean) for p in front] == [
        (2, 1.0), (4, 0.3), (6, 0.12), (8, 0.1), (10, 0.09), (16, 0.085)
    ]
    for a in front:  # nobody in the set dominates a front point
        for b in pts:
            dominates = (b.n_states <= a.n_states and b.nmae_mean <= a.nmae_mean
                         and (b.n_states < a.n_states or b.nmae_mean < a.nmae_mean))  # fmt: skip
            assert not dominates
    # normalised: ends (0, 1) and (1, 0); distance to the chord is largest at size 6
    assert knee(front).n_states == 6
    assert knee(front[:2]).n_states == 4  # < 3 points: lowest error


def test_pareto_search_skips_p_above_rank_and_plots(swing_data, tmp_path: Path):
    y_tr, u_tr, y_te, u_te, _ = swing_data
    qs = [2, 4, 8]
    points = pareto_search(y_tr, u_tr, y_te, u_te, qs, lambda q: range(2, 4 * q + 2, 3),
                           method="dmdc", ts_s=TS)  # fmt: skip
    for pt in points:
        assert pt.p <= 2 * pt.q + 1  # rank of Omega is at most n + nu
    assert {pt.q for pt in points} == set(qs)
    hav = pareto_search(y_tr, u_tr, y_te, u_te, [4], [3, 9, 50], method="havokc", ts_s=TS)
    assert [pt.p for pt in hav] == [3, 9]
    front = pareto_front(points)
    best = knee(front)
    plot_pareto(points, front, best, tmp_path / "pareto.png")
    model = fit_dmdc(y_tr, u_tr, best.q, best.p, ts_s=TS)
    pred = open_loop(model, y_te, u_te)
    plot_prediction(pred.index * TS, pred.y_true, pred.y_pred, model.output_names,
                    tmp_path / "pred.png")  # fmt: skip
    for name in ("pareto.png", "pred.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- performance
def test_identification_of_three_minutes_at_q50_is_fast():
    y, u, _ = _swing_plant(6000, seed=3, noise=0.01)
    fit_dmdc(y, u, q=50, ts_s=TS)  # warm up BLAS
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        model = fit_dmdc(y, u, q=50, ts_s=TS)
        times.append(time.perf_counter() - t0)
    assert model.n == 100
    # ~0.08 s on an idle 2-core box; the best of three because a busy machine (other test
    # runs) makes multithreaded OpenBLAS spin and a single run can take 10x longer
    assert min(times) < 2.0, f"fit_dmdc q=50 on 6000 samples took {min(times):.2f} s"
