"""Bring your own: a controller plug-in (examples/lqr_companion.py) and a program as the companion
(examples/mavsdk_offboard.py).

The plug-in is flown in lockstep, where its verdict and step metric are deterministic, with
its compute from each kind of model; once in real time (its compute measured, then fitted by
`rig calibrate`). The program companion needs real processes: MAVSDK over MAVLink, started,
supervised and measured by the rig. Bad input: one line, exit 2, no run folder; a failure while
flying: exit 3 naming it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import run_cli_in_process

from rig.control.companion import VelocityPassThrough
from rig.control.compute import ComputeModel
from rig.control.mpc_companion import MpcCompanion
from rig.control.protocol import CompanionController
from rig.fly import fly
from rig.models import ensure_model
from rig.profile import load_profile
from rig.record import load_recording, payload_hash

REPO = Path(__file__).resolve().parent.parent
LQR = REPO / "profiles" / "step_lqr.yaml"
PLUGIN = "examples.lqr_companion:LqrCompanion"


def _one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_the_rigs_controllers_and_the_example_satisfy_the_protocol(tmp_path: Path) -> None:
    from examples.lqr_companion import LqrCompanion

    prof = load_profile(LQR)
    model = ensure_model(prof, fly, say=lambda m: None)
    assert isinstance(VelocityPassThrough(load_profile(REPO / "profiles" / "step_pid.yaml")), CompanionController)
    mpc_prof = load_profile(REPO / "profiles" / "step_mpc.yaml")
    mpc = MpcCompanion(mpc_prof, ensure_model(mpc_prof, fly, say=lambda m: None),
                       ComputeModel.from_profile(mpc_prof, lockstep=True))
    assert isinstance(mpc, CompanionController)
    assert isinstance(LqrCompanion(prof, model), CompanionController)


def test_lqr_plugin_in_lockstep_verdict_step_and_compute_model(tmp_path: Path) -> None:
    """The LQR flies the step: stable, rising in 1.2-1.5 s (the MPC's 1.49 s, the PID's 1.02 s)
    with less swing than the PID; its compute time is the profile's model, tick by tick."""
    prof = load_profile(LQR, ["nodes.companion.compute={model: fixed, fixed_s: 0.004}"])
    res = fly(prof, tmp_path / "fixed", "lockstep", say=lambda m: None)
    s = res.summary
    assert s["verdict"] == "stable", s["verdict_reasons"]
    assert s["controller"] == PLUGIN
    assert 1.2 <= s["step"]["rise_time_s"] <= 1.5, s["step"]
    assert s["swing"]["peak_deg"] < 8.0, s["swing"]  # the PID: 12.7 deg on this plant
    stats = load_recording(tmp_path / "fixed", topics=["companion/stats"]).get("companion/stats")
    assert {m.solve_wall_s for m in stats} == {0.004}  # fixed: every update 4 ms
    assert {m.status for m in stats} == {"ok"} and all(len(m.u) == 1 for m in stats)
    # measured: the plug-in's own update timed in this process (positive, not all equal)
    prof = load_profile(LQR, ["nodes.companion.compute={model: measured}", "duration_s=3"])
    fly(prof, tmp_path / "measured", "lockstep", say=lambda m: None, analyze=False)
    t = np.array([m.solve_wall_s for m in load_recording(tmp_path / "measured",
                                                          topics=["companion/stats"]).get("companion/stats")])
    assert (t > 0).all() and len(set(t.tolist())) > 1


def test_lqr_plugin_rerun_is_bit_identical(tmp_path: Path) -> None:
    prof = load_profile(LQR, ["duration_s=3"])
    for name in ("a", "b"):
        fly(prof, tmp_path / name, "lockstep", say=lambda m: None, analyze=False)
    assert payload_hash(tmp_path / "a" / "run.mcap") == payload_hash(tmp_path / "b" / "run.mcap")


@pytest.fixture
def bad_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """byo_bad.py in a start directory of its own, on the plug-in path for this test only."""
    (tmp_path / "byo_bad.py").write_text(BAD_MODULE)
    monkeypatch.setenv("RIG_PLUGIN_PATH", str(tmp_path))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "byo_bad", raising=False)
    yield tmp_path
    sys.modules.pop("byo_bad", None)


BAD_MODULE = '''
class NotAController:
    def __init__(self, profile, model_file):
        pass

class Raises:
    def __init__(self, profile, model_file):
        raise ValueError("gain matrix is singular")
    def update(self, odometry, r_mps, t_s):
        return None

class FailsInFlight:
    def __init__(self, profile, model_file):
        from rig.control.companion import VelocityPassThrough
        self.pid = VelocityPassThrough(profile)
    def update(self, odometry, r_mps, t_s):
        if t_s > 1.0:
            raise ZeroDivisionError("division by zero in my filter")
        return self.pid.update(odometry, r_mps, t_s).setpoint

not_a_class = 3
'''


@pytest.mark.parametrize(("controller", "says"), [
    ("no_such_module_xyz:Cls", "cannot import 'no_such_module_xyz' (ModuleNotFoundError"),
    ("byo_bad:Missing", "module 'byo_bad' has no 'Missing'"),
    ("byo_bad:not_a_class", "is a int, not a class"),
    ("byo_bad:NotAController", "has no update(odometry, r_mps, t_s) method"),
    ("byo_bad:Raises", "raised at construction: ValueError: gain matrix is singular"),
])
def test_bad_plugin_is_one_line_exit_2_nothing_started(bad_module: Path, controller: str, says: str) -> None:
    out = bad_module / "runs"
    r = run_cli_in_process(["up", LQR, "--lockstep", "--set", f"nodes.companion.controller={controller}",
                            "--out", out])
    assert r.returncode == 2, r.stderr
    line = _one_line(r.stderr)
    assert "nodes.companion.controller" in line and says in line, line
    assert not out.exists() or not any(out.iterdir())


def test_plugin_raising_in_flight_is_exit_3_naming_it(bad_module: Path) -> None:
    r = run_cli_in_process(["up", LQR, "--lockstep", "--quiet", "--set",
                            "nodes.companion.controller=byo_bad:FailsInFlight", "--set", "duration_s=3",
                            "--out", bad_module / "runs"])
    assert r.returncode == 3, r.stderr
    line = _one_line(r.stderr)
    assert line.startswith("error: companion: controller byo_bad:FailsInFlight raised at t=1.0"), line
    assert "ZeroDivisionError: division by zero in my filter" in line


@pytest.mark.parametrize(("sets", "says", "code"), [
    (["nodes.companion.command=[no-such-program-xyz]", "link.mode=mavlink"],
     "nodes.companion.command[0]: 'no-such-program-xyz': no such program", 2),
    (["nodes.companion.command=[/bin/true]", "link.mode=mavlink", "--lockstep"],
     "lockstep cannot fly an external program", 2),
    (["nodes.companion.command=[/bin/true]", "nodes.companion.controller=mpc"],
     "a program is the whole companion", 2),
])
def test_bad_program_is_one_line_exit_2(tmp_path: Path, sets: list[str], says: str, code: int) -> None:
    args = ["up", REPO / "profiles" / "step_pid.yaml", "--out", tmp_path / "runs"]
    for s in sets:
        args += [s] if s.startswith("--") else ["--set", s]
    r = run_cli_in_process(args)
    assert r.returncode == code, r.stderr
    assert says in _one_line(r.stderr)
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


@pytest.mark.realtime
def test_program_exiting_at_once_is_exit_3_named(tmp_path: Path, cli) -> None:
    r = cli(["up", REPO / "profiles" / "step_pid.yaml", "--set", "link.mode=mavlink",
             "--set", "nodes.companion.command=[sh, -c, 'exit 7']", "--out", tmp_path], timeout=90)
    assert r.returncode == 3, r.stderr
    first = r.stderr.strip().splitlines()[0]
    assert "node companion exited with code 3 during start-up" in first, first
    assert "companion program sh" in first and "exited with code 7 at start-up" in first, first


@pytest.mark.realtime
def test_mavsdk_program_flies_the_rig_measured(tmp_path: Path, cli) -> None:
    """examples/mavsdk_offboard.py as the companion: found over $RIG_MAVSDK_URL, arms, offboard
    velocity legs; the rig records its setpoints and measures its process tree's %CPU."""
    cmd = json.dumps([sys.executable, "examples/mavsdk_offboard.py", "--leg-s", "2"])  # MAVSDK's health wait
    r = cli(["up", REPO / "profiles" / "mavsdk_offboard.yaml", "--quiet", "--set", "duration_s=16",
             "--set", f"nodes.companion.command={cmd}", "--out", tmp_path], timeout=150)
    # 0, or 1: the flight's verdict (a crash, seen on a heavily loaded host), which is not what
    # this test is about; 3 (a node or the program failed) is
    assert r.returncode in (0, 1), r.stderr
    run = next(tmp_path.iterdir())
    s = json.loads((run / "summary.json").read_text())
    assert "offboard_velocity" in s["fc"]["modes"]
    assert s["controller"] == f"program {Path(sys.executable).name}"
    assert s["companion_program"]["cause"].startswith("not available: external program")
    assert s["resources"]["companion"]["cpu_mean"] > 0.1  # MAVSDK's own threads, measured
    assert s["resources"]["companion"]["rss_max_mb"] > 10
    rec = load_recording(run, topics=["mavlink/setpoint"])
    sps = rec.get("mavlink/setpoint")
    assert any(m.accepted and m.velocity[0] is not None and m.velocity[0] > 0.9 for m in sps)
    log = (run / "logs" / "companion_program.log").read_text()
    assert "-- Global position estimate OK" in log  # the fc reports GPS and home as PX4 SITL does
    assert "-- Go North 1 m/s" in log and "-- Stopping offboard" in log
    assert "companion   program" in r.stdout and "cause/margin not available" in r.stdout


@pytest.mark.realtime
def test_lqr_plugin_in_real_time_then_calibrated(tmp_path: Path, cli) -> None:
    """The same plug-in in the companion process: its compute measured; `rig calibrate` on that
    run fits the work model lockstep then flies it with."""
    r = cli(["up", LQR, "--quiet", "--set", "duration_s=8", "--out", tmp_path], timeout=120)
    assert r.returncode in (0, 1), r.stderr  # 1: the verdict (see the MAVSDK test), not the subject
    run = next(tmp_path.iterdir())
    stats = load_recording(run, topics=["companion/stats"]).get("companion/stats")
    t = np.array([m.solve_wall_s for m in stats])
    assert len(t) > 200 and (t > 0).all() and np.median(t) < 0.03
    c = cli(["calibrate", run])
    assert c.returncode == 0, c.stderr
    frag = yaml.safe_load(c.stdout)["nodes"]["companion"]["compute"]
    assert frag["model"] == "work" and frag["base_s"] > 0 and frag["per_iter_s"] == 0.0


@pytest.mark.realtime
def test_zenoh_program_flies_with_the_companions_credentials(tmp_path: Path, cli) -> None:
    """examples/zenoh_companion.py on the run's authenticated bus: its fc/setpoint reaches the
    fc (offboard), is recorded, and its process is measured."""
    r = cli(["up", REPO / "profiles" / "step_pid.yaml", "--quiet", "--set", "duration_s=6",
             "--set", "nodes.companion.command=[python, examples/zenoh_companion.py, --at, '1']",
             "--out", tmp_path], timeout=120)
    assert r.returncode in (0, 1), r.stderr  # 1: the verdict (see the MAVSDK test), not the subject
    run = next(tmp_path.iterdir())
    s = json.loads((run / "summary.json").read_text())
    assert "offboard_velocity" in s["fc"]["modes"]
    assert s["topics"]["fc/setpoint"]["count"] > 50
    assert s["resources"]["companion"]["cpu_mean"] > 0.1
    sps = load_recording(run, topics=["fc/setpoint"]).get("fc/setpoint")
    assert any(m.velocity[0] == 0.5 for m in sps)  # the program's own setpoints, recorded


@pytest.mark.realtime
def test_program_dying_in_flight_is_exit_3_named(tmp_path: Path, cli) -> None:
    r = cli(["up", REPO / "profiles" / "step_pid.yaml", "--quiet", "--set", "duration_s=20",
             "--set", "nodes.companion.command=[sh, -c, 'sleep 3; exit 7']", "--out", tmp_path], timeout=120)
    assert r.returncode == 3, r.stderr
    first = r.stderr.strip().splitlines()[0]
    assert "node companion exited with code 3" in first, first
    assert "companion program sh" in first and "exited with code 7 while flying" in first, first


def test_program_env_hands_over_urls_and_paths_never_secrets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rig.external import companion_env

    monkeypatch.setenv("RIG_ZENOH_CREDENTIALS", str(tmp_path / "secrets" / "companion.json"))
    prof = load_profile(REPO / "profiles" / "step_pid.yaml", [
        "link.mode=mavlink", "link.fc_url=udpout:127.0.0.1:14540", "nodes.companion.command=[prog]"])
    env = companion_env(prof, tmp_path, "ns1", ["tcp/127.0.0.1:7447"])
    assert env["RIG_MAVLINK_URL"] == "udpin:127.0.0.1:14540"
    assert env["RIG_MAVSDK_URL"] == "udpin://127.0.0.1:14540"
    assert env["RIG_MAVLINK_KEY_FILE"] == str(tmp_path / "secrets" / "mavlink.key")  # a path
    assert (env["RIG_MAVLINK_SYSID"], env["RIG_MAVLINK_COMPID"]) == ("1", "191")
    assert env["RIG_ZENOH_ENDPOINT"] == "tcp/127.0.0.1:7447" and env["RIG_NS"] == "ns1"
    assert env["RIG_ZENOH_CREDENTIALS"].endswith("companion.json")
