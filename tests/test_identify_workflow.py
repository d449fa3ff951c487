"""Identification on the rig's own recordings: training flight -> DMDc/HAVOKc -> model file;
cable length from a free swing; the CLI's errors on bad input.

Recordings are made with the lockstep runner (the same cores as the processes, on sim time,
a few seconds each), so these tests are deterministic and fast.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rig.analysis.metrics import growth_rate
from rig.fly import fly
from rig.models import training_recording
from rig.profile import load_profile
from rig.sysid.data import load_id_data
from rig.sysid.length import free_floating_omega
from rig.sysid.model import LinearModel
from rig.sysid.workflow import estimate_length_from_recording, identify, pareto

REPO = Path(__file__).resolve().parents[1]
PROFILES = REPO / "profiles"


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rig.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def training() -> Path:
    """The shipped training flight (120 s of sim time), flown in lockstep: the rig's cached one
    of train_pid.yaml's own plant (rig/models.py, flown once if absent; the MPC's default model
    is identified from it). Bit for bit the flight this module used to fly into a tmp dir (the
    same payload hash: lockstep is deterministic). The tests only read it."""
    return training_recording(load_profile(PROFILES / "train_pid.yaml"), fly, say=lambda _m: None).parent


def test_training_data_resampled_to_ts(training: Path) -> None:
    data = load_id_data([training], ts_s=0.03)
    assert data.y.shape[1] == 2 and data.u.shape[1] == 1
    assert np.allclose(np.diff(data.t), 0.03)
    # 120 s flight minus the first second of take-over, at 30 ms
    assert abs(len(data.t) * 0.03 - 119.0) < 0.1
    train, test = data.split(50.0)
    assert abs(len(test.t) * 0.03 - 50.0) < 0.031


def test_dmdc_q50_meets_5_percent_on_the_default_plant(training: Path, tmp_path: Path) -> None:
    """The identification bar on the default plant (the cable, damped by air drag on the mass; seed 7):
    both outputs under 5 % NMAE over the held-out 50 s, open loop from the initial condition
    with the input only (the thesis's metric; measured v 3.8 %, swing 2.7 %; training seeds
    8-10: benchmarks/sysid_noise.py), and the model's swing mode within 2 % of the
    free-floating pendulum (measured +0.7 %), decaying (measured -0.085 1/s)."""
    res = identify([training], method="dmdc", q=50, p=None, ts_s=0.03, out=tmp_path / "m.npz")
    model = LinearModel.load(tmp_path / "m.npz")
    assert model.q == 50 and model.A.shape == (100, 100)
    assert model.sources and len(model.sources[0]["sha256"]) == 64
    nm = res.model.fit["test"]["nmae"]
    assert nm["v_n"] < 0.05 and nm["swing_n"] < 0.05, nm
    f_true = free_floating_omega(0.5, 0.66, 0.2) / (2 * np.pi)
    assert res.swing_freq_hz is not None
    assert abs(res.swing_freq_hz / f_true - 1) < 0.02, (res.swing_freq_hz, f_true)
    assert (tmp_path / "m.png").stat().st_size > 1000
    assert res.swing_growth_per_s is not None and res.swing_growth_per_s < -0.02
    assert LinearModel.load(tmp_path / "m.npz").fit["swing_growth_per_s"] == res.swing_growth_per_s


def test_havokc_within_1_5x_of_dmdc(training: Path, tmp_path: Path) -> None:
    d = identify([training], method="dmdc", q=50, p=None, ts_s=0.03, out=tmp_path / "d.npz", plot=False)
    h = identify([training], method="havokc", q=50, p=60, ts_s=0.03, out=tmp_path / "h.npz", plot=False)
    ed = d.model.fit["test"]["nmae_mean"]
    eh = h.model.fit["test"]["nmae_mean"]
    assert eh <= 1.5 * ed, (eh, ed)
    assert np.max(np.abs(h.model.eigvals())) < 1.0


def test_pareto_grid(training: Path, tmp_path: Path) -> None:
    res = pareto([training], method="dmdc", qs=[5, 10, 20], ps=None, ts_s=0.03, out_dir=tmp_path)
    assert res.front and res.knee in res.front
    assert res.csv.read_text().count("\n") == len(res.points) + 1
    assert res.png.stat().st_size > 1000


@pytest.mark.parametrize("length_m", [0.3, 0.6, 1.0])
def test_cable_length_from_free_swing(tmp_path: Path, length_m: float) -> None:
    prof = load_profile(PROFILES / "length_probe.yaml", [f"payload.length_m={length_m}", "duration_s=45"])
    fly(prof, tmp_path, "lockstep", analyze=False, compute_delay=False)
    rep = estimate_length_from_recording(tmp_path / "run.mcap")
    # within 5 % (the bar); measured ~0.2 %: 0.01 Hz FFT bins, interpolated peak
    assert abs(rep.estimate.length_m / length_m - 1) < 0.05, rep.estimate
    # the naive fixed-pivot formula g / omega^2 is off by the mass ratio M / (M + m)
    assert rep.estimate.naive_length_m < 0.85 * length_m


def _swing_growth_rate(run: Path) -> float:
    """sigma (1/s) of the swing envelope exp(sigma t), after the pulse and its transient."""
    data = load_id_data([run], ts_s=0.03)
    keep = data.t > data.t[0] + 6.0
    return growth_rate(data.t[keep], data.y[keep, 1])


JOINT_DAMPED = ["payload.damping_nms=0.003", "payload.drag_ns_m=0"]


@pytest.mark.parametrize(("payload", "sign"), [([], -1), (JOINT_DAMPED, +1)], ids=["cable", "joint"])
def test_hovering_swing_decays_on_the_cable_joint_damping_pumps_it(tmp_path: Path, payload: list[str],
                                                                  sign: int) -> None:
    """Why the default payload is damped by air drag, not by cable-joint friction.

    A kick (1 m/s^2 for 0.5 s), then hover on a zero acceleration setpoint (fc in closed loop,
    40 s; length_probe). On the default plant, the cable with air drag on the mass, the swing
    decays (measured sigma -0.034 1/s from 6 to 60 s in benchmarks/payload_damping.py; the
    fixed-pivot -b/2m is -0.030). The same damping as
    joint friction puts its reaction torque on the frame; the attitude loop answers with a tilt
    in phase with the swing rate, and that tilt's thrust pumps the swing: it grows (measured
    +0.071 1/s at 2-5 deg, towards a ~63 deg limit cycle; docs/thesis.md, "The payload").
    Bounds: half the measured rates, of the right sign.
    """
    prof = load_profile(PROFILES / "length_probe.yaml", [*payload, "noise.swing_rad=0", "duration_s=40"])
    fly(prof, tmp_path, "lockstep", analyze=False, compute_delay=False)
    sigma = _swing_growth_rate(tmp_path / "run.mcap")
    if sign > 0:
        assert sigma > 0.012, sigma
    else:
        assert sigma < -0.018, sigma


def test_hook_offset_lengthens_the_estimate_and_the_correction_recovers_it(tmp_path: Path) -> None:
    """A hook 2 cm below the CoM: the free-floating formula reads the 0.5 m cable 16 % long
    (measured 0.582 m); corrected for the hook through the attitude loop's compliance
    (rig/sysid/length.py: hooked_swing_mode) it reads 0.501 m. Bounds: > 10 % long
    uncorrected, within 1 % corrected."""
    prof = load_profile(PROFILES / "length_probe.yaml", ["payload.hook_below_m=0.02", "duration_s=45"])
    fly(prof, tmp_path, "lockstep", analyze=False, compute_delay=False)
    rep = estimate_length_from_recording(tmp_path / "run.mcap", hook_below_m=0.02)
    assert rep.true_hook_m == 0.02
    assert rep.estimate.length_m > 0.55, rep.estimate
    assert rep.hooked_length_m is not None and abs(rep.hooked_length_m / 0.5 - 1) < 0.01, rep
    r = cli("estimate-length", str(tmp_path), "--hook-below-m", "0.02")
    assert r.returncode == 0 and "corrected for a hook 0.020 m below the CoM: 0.50" in r.stdout, r.stdout
    r = cli("estimate-length", str(tmp_path), "--hook-below-m", "-1")
    assert r.returncode == 2 and "--hook-below-m" in r.stderr and "Traceback" not in r.stderr


def test_double_pendulum_reports_dominant_mode(tmp_path: Path) -> None:
    prof = load_profile(PROFILES / "length_probe.yaml",
                        ["payload.kind=double", "payload.mass_kg=0.2", "payload.length_m=0.5",
                         "payload.mass2_kg=0.1", "payload.length2_m=0.6", "duration_s=45"])
    fly(prof, tmp_path, "lockstep", analyze=False, compute_delay=False)
    rep = estimate_length_from_recording(tmp_path / "run.mcap")
    assert "dominant mode" in rep.mode_note
    assert 0.2 <= rep.estimate.length_m <= 3.0


def test_cli_identify_and_errors(training: Path, tmp_path: Path) -> None:
    out = tmp_path / "cli.npz"
    r = cli("identify", str(training), "--q", "20", "--ts", "0.03", "-o", str(out), "--no-plot")
    assert r.returncode == 0, r.stderr
    assert "NMAE" in r.stdout and out.is_file()
    assert "decaying at -" in r.stdout, r.stdout  # the default plant's swing mode decays (q = 20: -0.088 1/s)
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap at all")
    for args in (["identify", str(tmp_path / "missing.mcap")],
                 ["identify", str(garbage)],
                 ["identify", str(training), "--q", "abc"],
                 ["identify", str(training), "--ts", "-1"],
                 ["estimate-length", str(garbage)]):
        r = cli(*args)
        assert r.returncode == 2, (args, r.returncode, r.stderr)
        assert "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_mpc_refuses_mismatched_model(training: Path, tmp_path: Path) -> None:
    """A model identified at another Ts is refused before anything flies."""
    wrong = tmp_path / "ts20.npz"
    identify([training], method="dmdc", q=20, p=None, ts_s=0.02, out=wrong, plot=False)
    r = cli("up", str(PROFILES / "step_mpc.yaml"), "--set", f"nodes.companion.mpc.model={wrong}",
            "--out", str(tmp_path / "rec"), "--quiet")
    assert r.returncode == 2, r.stderr
    assert "Ts" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "rec").exists() or not any((tmp_path / "rec").iterdir())
