"""The fc as PX4 SITL answers a MAVSDK / pymavlink client, and PX4 parameter files.

Pure cores first (parameter protocol, commander on the MuJoCo plant, parameter files), then
a parameter file changing the flight in lockstep (rise time), then one real-time run that
MAVSDK scripts in the form of MAVSDK-Python's examples (tests/mavsdk_scripts/, no rig code)
and pymavlink's parameter fetch fly against `rig up --except companion`."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from rig.control.px4.commander import IN_AIR, ON_GROUND
from rig.control.px4.param_names import px4_table
from rig.control.px4.params_file import ParamsFileError, read_params_file
from rig.cores.fc import FcCore, FcInputs
from rig.cores.sim import build_plant, state_msgs
from rig.fly import fly
from rig.mavlink import px4
from rig.mavlink.fc_endpoint import FcEndpoint, VehicleSample
from rig.mavlink.params_protocol import decode
from rig.mavlink.px4 import mavlink
from rig.profile import load_profile

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "tests" / "mavsdk_scripts"
SAMPLE = VehicleSample(0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _wire(msg):
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    return mav.decode(bytearray(msg.pack(mav)))


def _endpoint() -> tuple[FcCore, FcEndpoint]:
    core = FcCore(load_profile(REPO / "profiles" / "sitl_ground.yaml"), auto_offboard=False)
    return core, FcEndpoint(core.fc, commander=core.commander)


def _values(ep: FcEndpoint, t_ns: int = 0) -> list:
    out = []
    for _ in range(10):
        out += [m for m in ep.tick(t_ns, SAMPLE) if m.get_type() == "PARAM_VALUE"]
    return out


def test_parameter_protocol_list_read_set_as_px4() -> None:
    core, ep = _endpoint()
    ep.handle(0, _wire(mavlink.MAVLink_param_request_list_message(1, 1)))
    got = _values(ep)
    names = [m.param_id for m in got]
    table = px4_table(core.fc.params)
    assert names[:len(table)] == list(table) and "MIS_TAKEOFF_ALT" in names
    assert all(m.param_count == len(names) for m in got) and [m.param_index for m in got] == list(range(len(got)))
    hte = next(m for m in got if m.param_id == "MPC_USE_HTE")  # INT32, PX4's bytewise encoding
    assert hte.param_type == mavlink.MAV_PARAM_TYPE_INT32 and decode(hte.param_value, 6) == 0
    # PARAM_SET of a gain: the fc's velocity loop flies it from the next step
    ep.handle(0, _wire(mavlink.MAVLink_param_set_message(1, 1, b"MPC_XY_VEL_P_ACC", 2.5, 9)))
    (reply,) = _values(ep)
    assert reply.param_id == "MPC_XY_VEL_P_ACC" and abs(reply.param_value - 2.5) < 1e-6
    assert core.fc.pos_ctl.vel_pid.kp[:2] == (2.5, 2.5)
    # out of range: the unchanged value back and a STATUSTEXT; unknown: no PARAM_VALUE
    ep.handle(0, _wire(mavlink.MAVLink_param_set_message(1, 1, b"MPC_XY_VEL_P_ACC", 50.0, 9)))
    ep.handle(0, _wire(mavlink.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, 9)))
    out = [m for _ in range(3) for m in ep.tick(0, SAMPLE)]
    vals = [m for m in out if m.get_type() == "PARAM_VALUE"]
    texts = [m.text for m in out if m.get_type() == "STATUSTEXT"]
    assert len(vals) == 1 and abs(vals[0].param_value - 2.5) < 1e-6, vals
    assert any("out of range" in t for t in texts) and any("NO_SUCH_PARAM" in t for t in texts), texts
    ep.handle(0, _wire(mavlink.MAVLink_param_request_read_message(1, 1, b"MC_ROLL_P", -1)))
    (r,) = _values(ep)
    assert r.param_id == "MC_ROLL_P" and r.param_value == pytest.approx(table["MC_ROLL_P"].value)


def test_ground_start_arm_takeoff_land_disarm_on_the_plant() -> None:
    """The commander on the real plant (MuJoCo floor contact), commands as MAVLink: landed
    disarmed -> arm -> takeoff to MIS_TAKEOFF_ALT -> land -> landed -> auto-disarm."""
    prof = load_profile(REPO / "profiles" / "sitl_ground.yaml")
    plant = build_plant(prof)
    plant.reset()
    core = FcCore(prof, auto_offboard=False)
    ep = FcEndpoint(core.fc, commander=core.commander)
    cmd = core.commander
    seen: dict[str, float] = {}
    acks = []
    for k in range(250 * 24):
        t = k * 4_000_000
        st, _ = state_msgs(plant.state())
        if k == 250:
            ep.handle(t, _wire(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)))
        if k == 300:
            ep.handle(t, _wire(mavlink.MAVLink_command_long_message(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, float("nan"))))
        if k == 250 * 9:
            ep.handle(t, _wire(mavlink.MAVLink_command_long_message(1, 1, 21, 0, 0, 0, 0, 0, 0, 0, 0)))
        out = core.step(FcInputs(st, None, []))
        plant.step(list(out.actuators.control), n=4)
        acks += [m.result for m in ep.tick(t, SAMPLE) if m.get_type() == "COMMAND_ACK"]
        for ev in out.events:
            seen.setdefault(ev.kind, t / 1e9)
        if k == 250 * 8:
            z_hover, landed_hover, mode_hover = st.position[2], cmd.landed, ep.custom_mode()
    assert acks == [0, 0, 0], acks  # arm, takeoff, land: ACCEPTED
    assert abs(z_hover + 2.5) < 0.15 and landed_hover == IN_AIR and mode_hover == px4.CUSTOM_HOLD
    assert seen["takeoff"] < seen["in_air"] < seen["land"] < seen["landed"] < seen["disarmed"], seen
    assert cmd.landed == ON_GROUND and not core.fc.armed and abs(st.position[2] + 0.05) < 0.01


def _params_file(tmp_path: Path, body: str) -> Path:
    f = tmp_path / "vehicle.params"
    f.write_text("# Onboard parameters for Vehicle 1\n#\n# Vehicle-Id Component-Id Name Value Type\n" + body)
    return f


def test_params_file_bad_input(tmp_path: Path) -> None:
    ok = read_params_file(_params_file(tmp_path, "1\t1\tMPC_XY_VEL_P_ACC\t2.5\t9\n1\t1\tSYS_AUTOSTART\t4001\t6\n"
                                                  "1\t154\tCAM_MODE\t1\t6\n"))
    assert ok.values == {"MPC_XY_VEL_P_ACC": 2.5} and ok.unknown == ["SYS_AUTOSTART"]
    assert ok.warnings() == [
        f"{tmp_path / 'vehicle.params'}: parameter SYS_AUTOSTART is not one of this fc's (ignored)"]
    for body, words in (("1\t1\tMPC_XY_VEL_P_ACC\t25\t9\n", "out of range [1.2, 5]"),
                        ("1\t1\tMPC_XY_VEL_P_ACC\t2.5\n", "expected 5 fields"),
                        ("1\t1\tMPC_XY_VEL_P_ACC\tfast\t9\n", "must be integers and the value a number"),
                        ("1\t1\tMPC_XY_VEL_P_ACC\tnan\t9\n", "not a finite number")):
        with pytest.raises(ParamsFileError, match=re.escape(words)) as e:
            read_params_file(_params_file(tmp_path, body))
        assert "vehicle.params:4:" in str(e.value) and "\n" not in str(e.value)


def test_params_file_bad_input_exits_2_before_anything(tmp_path: Path, cli) -> None:
    bad = _params_file(tmp_path, "1\t1\tMPC_XY_VEL_P_ACC\t25\t9\n")
    out = tmp_path / "runs"
    r = cli(["up", str(REPO / "profiles" / "step_pid.yaml"), "--lockstep", "--out", str(out),
             "--set", f"nodes.fc.params_file={bad}"])
    assert r.returncode == 2, r
    lines = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert len(lines) == 1 and "MPC_XY_VEL_P_ACC = 25 is out of range" in lines[0], r.stderr
    assert not out.exists() or not any(out.iterdir())


def test_params_file_gain_changes_the_flight_in_lockstep(tmp_path: Path) -> None:
    """MPC_XY_VEL_P_ACC 1.8 (PX4 default) -> 3.0 from a QGroundControl file: the pid
    companion's velocity step rises faster (lockstep, deterministic)."""
    f = _params_file(tmp_path, "1\t1\tMPC_XY_VEL_P_ACC\t3.000000000000000000\t9\n")

    def rise(extra: list[str]) -> float:
        prof = load_profile(REPO / "profiles" / "step_pid.yaml", ["duration_s=10", "scenario.step_time_s=2", *extra])
        s = fly(prof, tmp_path / f"run{len(extra)}", "lockstep").summary
        return s["step"]["rise_time_s"]

    base, stiff = rise([]), rise([f"nodes.fc.params_file={f}"])
    print(f"rise time: MPC_XY_VEL_P_ACC 1.8 -> {base:.3f} s, 3.0 -> {stiff:.3f} s")
    assert stiff < 0.85 * base, (base, stiff)


def _free_udp() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.realtime
@pytest.mark.integration
def test_mavsdk_examples_and_pymavlink_param_fetch(tmp_path: Path, proc_reaper) -> None:
    """MAVSDK scripts written as MAVSDK-Python's examples (only the URL is an argument) run
    to their end against the ground-start fc: telemetry (health all ok, GPS 3D fix, home),
    takeoff and land, offboard velocity legs; then pymavlink fetches every parameter."""
    pytest.importorskip("mavsdk")
    from pymavlink import mavutil

    port, gport = _free_udp(), _free_udp()
    cmd = [sys.executable, "-m", "rig.cli", "up", str(REPO / "profiles" / "sitl_ground.yaml"), "--out",
           str(tmp_path / "runs"), "--quiet", "--no-plots", "--except", "companion", "--set", "duration_s=90",
           "--set", f"link.fc_url=udpout:127.0.0.1:{port}", "--set", f"link.gcs_url=udpout:127.0.0.1:{gport}"]
    log = open(tmp_path / "up.log", "wb")
    tree = proc_reaper.popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    url = f"udpin://127.0.0.1:{port}"
    try:
        for script, timeout, words in (("telemetry.py", 30, "is_armable=True"),
                                       ("takeoff_and_land.py", 60, "-- Disarmed"),
                                       ("offboard_velocity_ned.py", 60, "-- Landed")):
            r = subprocess.run([sys.executable, str(SCRIPTS / script), url], capture_output=True, text=True,
                               timeout=timeout, cwd=tmp_path, check=False)
            assert r.returncode == 0 and words in r.stdout, (script, r.stdout[-2000:], r.stderr[-2000:])
            if script == "telemetry.py":
                assert "num_satellites=10, fix_type=3" in r.stdout and "latitude_deg=47.39774" in r.stdout
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gport}", source_system=255, dialect="common")
        assert gcs.wait_heartbeat(timeout=10) is not None
        gcs.param_fetch_all()
        names: set[str] = set()
        count = None
        while count is None or len(names) < count:
            m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
            assert m is not None, f"PARAM_VALUE stopped after {len(names)} of {count}"
            names.add(m.param_id)
            count = m.param_count
        assert {"MPC_XY_VEL_P_ACC", "MC_ROLLRATE_K", "MIS_TAKEOFF_ALT"} <= names
        gcs.close()
    finally:
        tree.root.send_signal(signal.SIGINT)
        try:
            tree.root.wait(timeout=60)
        finally:
            log.close()
