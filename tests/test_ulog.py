"""`rig identify` on PX4 flight logs (ULog, read with pyulog): a rig flight written as a ULog
gives the model its MCAP gives, a real PX4 log is identified from its armed windows, and bad
logs get one line, exit 2 and no model file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli_in_process

from rig.fly import fly
from rig.models import training_recording
from rig.profile import load_profile
from rig.sysid.model import LinearModel
from rig.sysid.ulog import load_ulog_data, recording_to_ulog

HERE = Path(__file__).parent
REAL = HERE / "data" / "ulog" / "sample_px4_events.ulg"


@pytest.fixture(scope="module")
def train_mcap() -> Path:
    return training_recording(load_profile(HERE.parent / "profiles" / "train_pid.yaml"), fly,
                              say=lambda _m: None)


def test_rig_flight_as_ulog_gives_the_mcap_model(train_mcap: Path, tmp_path: Path) -> None:
    """The same flight through both readers: the same windows and grid, so the same model up
    to the ULog's float32 fields (velocity and angle rounded to ~1e-7 relative): the NMAE
    agrees to 0.05 percentage points and A to 1e-4."""
    ulg = tmp_path / "train.ulg"
    recording_to_ulog(train_mcap, ulg)
    r_mcap = run_cli_in_process(["identify", train_mcap, "--q", "20", "--ts", "0.03", "--no-plot",
                                 "-o", tmp_path / "mcap.npz"])
    r_ulog = run_cli_in_process(["identify", ulg, "--payload", "debug_vect.x", "--q", "20",
                                 "--ts", "0.03", "--no-plot", "-o", tmp_path / "ulog.npz"])
    assert r_mcap.returncode == 0 and r_ulog.returncode == 0, r_mcap.stderr + r_ulog.stderr
    assert "in OFFBOARD: 1.0-" in r_ulog.stdout  # the offboard window, after the take-over second
    m1, m2 = LinearModel.load(tmp_path / "mcap.npz"), LinearModel.load(tmp_path / "ulog.npz")
    assert m1.output_names == m2.output_names == ("v_n", "swing_n")
    for k in ("v_n", "swing_n"):
        assert m2.fit["test"]["nmae"][k] == pytest.approx(m1.fit["test"]["nmae"][k], abs=5e-4)
    np.testing.assert_allclose(m2.A, m1.A, atol=1e-4)


def test_real_px4_log_identified_from_its_armed_windows(tmp_path: Path) -> None:
    data, used = load_ulog_data(REAL, ts_s=0.1)
    assert used.modes == ("AUTO_LOITER", "AUTO_RTL", "AUTO_TAKEOFF")  # no offboard in this log
    assert len(used.windows) == 1 and 14.0 < used.windows[0][0] < 16.0  # armed at ~15 s
    assert data.output_names == ("v_n",) and data.y.shape[1] == 1 and np.all(np.isfinite(data.y))
    out = tmp_path / "real.npz"
    r = run_cli_in_process(["identify", REAL, "--q", "10", "--ts", "0.1", "--test-s", "5",
                            "--no-plot", "-o", out])
    assert r.returncode == 0, r.stderr
    assert "not offboard" in r.stdout and "NMAE v_n" in r.stdout
    m = LinearModel.load(out)
    # a hover and a return with PX4's position loop closed, 15 s at 10 Hz: little excitation,
    # and the held-out NMAE is what it is (~100 %); what is asserted is that a real log is read,
    # windowed and fitted end to end, with a finite score
    assert np.isfinite(m.fit["test"]["nmae"]["v_n"]) and m.ts_s == 0.1 and m.q == 10
    assert m.fit["ulog_windows"][0].startswith("sample_px4_events.ulg: vehicle_local_position_setpoint")


@pytest.mark.parametrize(("case", "args", "expect"), [
    ("garbage", [], "not a readable ULog"),
    ("truncated", [], "has no vehicle_local_position topic"),  # pyulog reads what is there
    ("real", ["--payload", "debug_vect"], "expected TOPIC.FIELD"),
    ("real", ["--payload", "no_such_topic.x"], "has no no_such_topic topic"),
    ("real", ["--payload", "vehicle_local_position.nope"], "has no field nope"),
    ("real", ["--ts", "0.02"], "finer than the logged vehicle_local_position (96 ms"),
    ("missing", [], "no such ULog file"),
])
def test_bad_ulog_is_one_line_exit_2_and_no_model(tmp_path: Path, case: str, args: list[str],
                                                  expect: str) -> None:
    src = {"real": REAL, "missing": tmp_path / "none.ulg"}.get(case, tmp_path / f"{case}.ulg")
    if case == "garbage":
        src.write_bytes(b"this is not a log\n" * 100)
    elif case == "truncated":
        src.write_bytes(REAL.read_bytes()[:3000])
    out = tmp_path / "m.npz"
    ts = [] if "--ts" in args else ["--ts", "0.1"]
    r = run_cli_in_process(["identify", src, "--q", "10", *ts, "--test-s", "5",
                            "--no-plot", "-o", out, *args])
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert expect in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists() and not list(tmp_path.glob("*.part"))
