"""The fc speaks PX4's MAVLink; the companion flies over UDP or an emulated UART.

Unit tests drive the pure cores (rig/mavlink/fc_endpoint.py, companion_link.py) and the UART
relay. Integration tests run `rig up` (real processes, real Zenoh, real sockets/ptys on
127.0.0.1, real pymavlink) and, as the independent client, MAVSDK (`pip install mavsdk`,
the native binding: its wheel ships libmavsdk, no separate server). Timeouts fail.

"Same flight as over Zenoh" is judged in lockstep, where it is deterministic: the MAVLink
path runs its real endpoint cores and pymavlink's codec over a virtual wire (the link's
latency, a UART's byte budget: rig/mavlink/virtual.py), so a difference is the link's own
effect and not this machine's timing. Real-time runs over UDP and the emulated UART assert
what only they show: the streams, the type masks on the wire, the line's use and its loss.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO_ROOT, ProcReaper

from rig.control.px4 import Estimate, FlightController, Mode
from rig.fly import fly
from rig.mavlink import px4
from rig.mavlink.companion_link import CompanionLink, type_mask_for
from rig.mavlink.fc_endpoint import FcEndpoint, VehicleSample, decode_setpoint
from rig.mavlink.px4 import mavlink, mavutil
from rig.mavlink.summary import link_summary
from rig.mavlink.uart import UartRelay
from rig.messages import TrajectorySetpoint
from rig.profile import load_profile
from rig.record import load_recording

NAN = math.nan
PID = "profiles/step_pid.yaml"
STEP = ["--set", "scenario.step_time_s=3"]


# ------------------------------------------------------------------------ helpers
def _sp_msg(type_mask: int, vx: float = 0.0, afx: float = 0.0, yaw: float = 0.0,
            yaw_rate: float = 0.0, frame: int = mavlink.MAV_FRAME_LOCAL_NED, z: float = 0.0):
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, type_mask, 0, 0, z, vx, 0, 0, afx, 0, 0, yaw, yaw_rate)


def _wire(msg, src=(1, px4.COMPANION_COMPID)):
    """Pack and parse a message as it would cross the link (sets src ids, seq, CRC)."""
    buf = msg.pack(mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1]))
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser.parse_char(buf)


def _hover(fc: FlightController, t_ns: int) -> None:
    fc.update(t_ns, Estimate((0, 0, -2), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0)))


SAMPLE = VehicleSample(0, (0.0, 0.0, -2.0), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                       0.05, -0.02)


def _cmd(command: int, *p: float):
    params = list(p) + [0.0] * (7 - len(p))
    return mavlink.MAVLink_command_long_message(1, 1, command, 0, *params)


# ------------------------------------------------------------------------ unit: type_mask
@pytest.mark.parametrize("mask", [3135, 3527, 3135 & ~px4.TM_YAW, 3527 & ~px4.TM_YAW,
                                  3135 & ~px4.TM_YAW_RATE, 3527 & ~(px4.TM_YAW | px4.TM_YAW_RATE),
                                  px4.TM_POS | px4.TM_YAW | px4.TM_YAW_RATE,
                                  3128, 3520, 3576])  # with the altitude: acc, vel; position only
def test_px4_type_masks_accepted(mask: int) -> None:
    dec = decode_setpoint(_sp_msg(mask, vx=1.0, afx=0.5, z=-2.0))
    assert dec.setpoint is not None, dec.reason
    pos_used = mask & px4.TM_POS == 0
    vel_used = mask & px4.TM_VEL == 0
    acc_used = mask & px4.TM_ACC == 0
    assert (dec.setpoint.position[2] == -2.0) == pos_used
    assert (dec.setpoint.velocity[0] == 1.0) == vel_used
    assert (dec.setpoint.acceleration[0] == 0.5) == acc_used


@pytest.mark.parametrize("mask,frame,words", [
    (3135 | px4.TM_FORCE, mavlink.MAV_FRAME_LOCAL_NED, "force"),
    (3135 & ~1, mavlink.MAV_FRAME_LOCAL_NED, "some axes"),       # x position not ignored alone
    (3135 & ~64 | 128 | 256, mavlink.MAV_FRAME_LOCAL_NED, "some axes"),  # ax used, ay/az ignored
    (3527 | px4.TM_ACC | px4.TM_VEL, mavlink.MAV_FRAME_LOCAL_NED, "all ignored"),
    (3135, mavlink.MAV_FRAME_BODY_NED, "frame"),
])
def test_other_type_masks_refused_with_reason(mask: int, frame: int, words: str) -> None:
    dec = decode_setpoint(_sp_msg(mask, frame=frame))
    assert dec.setpoint is None and words in dec.reason


def test_companion_type_masks() -> None:
    assert type_mask_for(TrajectorySetpoint(velocity=[1.0, None, None])) == 3527
    assert type_mask_for(TrajectorySetpoint(acceleration=[0.3, None, None])) == 3135
    assert type_mask_for(TrajectorySetpoint(velocity=[1.0, None, None], acceleration=[0.1, None, None])) == 3079
    # what the companions send (PX4's validity rules): the altitude by position as well
    assert type_mask_for(TrajectorySetpoint(position=[None, None, -2.0], acceleration=[0.3, 0.0, None])) == 3128
    assert type_mask_for(TrajectorySetpoint(position=[None, None, -2.0], velocity=[1.0, 0.0, None])) == 3520


# ------------------------------------------------------------------------ unit: fc endpoint
def test_identity_and_stream_rates() -> None:
    fc = FlightController(auto_offboard=False)
    ep = FcEndpoint(fc)
    counts: dict[str, int] = {}
    first_hb = None
    for t in range(0, 2_000_000_000, 4_000_000):  # 2 s of 250 Hz state samples
        for m in ep.tick(t, SAMPLE):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
            if m.get_type() == "HEARTBEAT" and first_hb is None:
                first_hb = m
    assert (first_hb.type, first_hb.autopilot) == (2, 12)
    assert first_hb.base_mode == 1 | 16 | 128 and first_hb.custom_mode == 0x03040000
    expect = {"ATTITUDE": 100, "ATTITUDE_QUATERNION": 50, "LOCAL_POSITION_NED": 30, "ODOMETRY": 30,
              "EXTENDED_SYS_STATE": 5, "SYS_STATUS": 5, "HEARTBEAT": 1, "DEBUG_VECT": 30}
    for name, hz in expect.items():
        assert abs(counts[name] / 2.0 - hz) <= max(1.0, 0.03 * hz), (name, counts[name])
    # SET_MESSAGE_INTERVAL: ODOMETRY at 100 Hz
    ep.handle(2_000_000_000, _wire(_cmd(511, px4.ID["ODOMETRY"], 10_000)))
    out = [m for t in range(2_000_000_000, 3_000_000_000, 4_000_000) for m in ep.tick(t, SAMPLE)]
    assert any(m.get_type() == "COMMAND_ACK" and m.command == 511 and m.result == 0 for m in out)
    assert abs(sum(m.get_type() == "ODOMETRY" for m in out) - 100) <= 2
    odo = next(m for m in out if m.get_type() == "ODOMETRY")
    assert odo.child_frame_id == mavlink.MAV_FRAME_BODY_FRD and abs(odo.vx - 0.5) < 1e-6
    dbg = next(m for m in out if m.get_type() == "DEBUG_VECT")
    assert dbg.name in ("SWING", b"SWING") and abs(dbg.x - 0.05) < 1e-6


def test_commands_acked_and_offboard_rules() -> None:
    fc = FlightController(auto_offboard=False)
    ep = FcEndpoint(fc)
    t = 0

    def run(msgs, dt_ns=4_000_000):
        nonlocal t
        for m in msgs:
            ep.handle(t, _wire(m))
        _hover(fc, t)
        ep.on_events(fc.pop_events())
        out = ep.tick(t, SAMPLE)
        t += dt_ns
        return out

    def ack(out, cmd):
        return next(m.result for m in out if m.get_type() == "COMMAND_ACK" and m.command == cmd)

    def texts(out):
        return [m.text for m in out if m.get_type() == "STATUSTEXT"]

    out = run([_cmd(176, 1 | 128, 6)])  # offboard without a setpoint stream
    assert ack(out, 176) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("Offboard not available" in s for s in texts(out)) and fc.mode == Mode.HOLD
    assert ack(run([_cmd(400, 1)]), 400) == mavlink.MAV_RESULT_ACCEPTED
    out = run([_cmd(400, 0)])
    assert ack(out, 400) == mavlink.MAV_RESULT_DENIED and any("Disarming denied" in s for s in texts(out))
    assert ack(run([_cmd(512, px4.ID["AUTOPILOT_VERSION"])]), 512) == mavlink.MAV_RESULT_ACCEPTED
    assert ack(run([_cmd(22)]), 22) == mavlink.MAV_RESULT_ACCEPTED
    assert ack(run([_cmd(21)]), 21) == mavlink.MAV_RESULT_DENIED
    assert ack(run([_cmd(31337)]), 31337) == mavlink.MAV_RESULT_UNSUPPORTED
    out = run([_sp_msg(3135 | 512)])
    assert any("force" in s for s in texts(out)) and fc.status().offboard_stream_ok is False
    for _ in range(5):  # a fresh acceleration stream (30 ms apart), then the switch
        run([_sp_msg(3135, afx=0.2)], dt_ns=30_000_000)
    out = run([_sp_msg(3135, afx=0.2), _cmd(176, 1 | 128, 6)])
    assert ack(out, 176) == mavlink.MAV_RESULT_ACCEPTED and fc.mode == Mode.OFFBOARD_ACCEL
    assert ep.custom_mode() == px4.CUSTOM_OFFBOARD
    t_last = t
    while fc.mode == Mode.OFFBOARD_ACCEL and t - t_last < 3_000_000_000:  # setpoints stop
        out = run([])
    assert fc.mode == Mode.FAILSAFE_HOLD and 1.0 <= (t - t_last) / 1e9 <= 1.05
    assert ep.custom_mode() == px4.CUSTOM_HOLD and any("offboard lost" in s for s in texts(out))


def test_companion_link_odometry_from_mavlink() -> None:
    fc = FlightController(auto_offboard=False)
    ep = FcEndpoint(fc, rates_hz={"DEBUG_VECT": 100.0, "ODOMETRY": 100.0})
    q = (math.cos(0.3), 0.0, 0.0, math.sin(0.3))  # yawed 0.6 rad: body velocity != NED velocity
    s = VehicleSample(8_000_000, (1.0, 2.0, -2.0), (0.5, -0.2, 0.1), q, (0.01, 0.02, 0.03), 0.07, -0.01)
    link = CompanionLink()
    odo = None
    for m in ep.tick(8_000_000, s):
        odo = link.handle(_wire(m, (1, 1)), 0) or odo
    assert odo is not None and odo.stamp_ns == 8_000_000
    assert max(abs(a - b) for a, b in zip(odo.velocity, s.vel_ned)) < 1e-6
    assert (abs(odo.swing_n - 0.07) < 1e-6, abs(odo.swing_e + 0.01) < 1e-6) == (True, True)


# ------------------------------------------------------------------------ unit: uart relay
def _frames_bytes(n: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return b"".join(mavlink.MAVLink_attitude_message(i, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1).pack(mav) for i in range(n))


@pytest.mark.realtime  # the relay paces bytes on the wall clock
def test_uart_relay_throttles_to_baud_and_drops_whole_frames() -> None:
    with UartRelay(baud=9600, buffer_bytes=1024) as relay:
        fc_fd = os.open(relay.fc_path, os.O_RDWR | os.O_NOCTTY)  # blocking: all 4000 B go in
        co_fd = os.open(relay.companion_path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            relay.stats()
            data = _frames_bytes(100)  # 4000 B offered at once
            sent = 0
            while sent < len(data):
                sent += os.write(fc_fd, data[sent:])
            got = bytearray()
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.0:
                try:
                    got += os.read(co_fd, 4096)
                except BlockingIOError:
                    time.sleep(0.01)
            st = relay.stats()[0]
        finally:
            os.close(fc_fd)
            os.close(co_fd)
    # 960 B/s capacity: about 1 s worth arrived (+-15 %), the rest beyond 1 KiB was dropped
    assert 0.85 * 960 <= len(got) <= 1.15 * 960 + 40, len(got)
    assert st.saturated and st.dropped_bytes > 2000 and st.dropped_bytes % 40 == 0  # whole frames
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    msgs = parser.parse_buffer(bytes(got)) or []
    assert msgs and all(m.get_type() == "ATTITUDE" for m in msgs)  # nothing cut mid-frame


# ------------------------------------------------------------------------ integration helpers
def _free_udp() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rig_up(reaper: ProcReaper, out: Path, args: list[str], timeout: float | None = None):
    cmd = [sys.executable, "-m", "rig.cli", "up", PID, "--out", str(out), "--quiet", "--no-plots", *args]
    log = open(out.parent / f"{out.name}.log", "wb")
    tree = reaper.popen(cmd, cwd=REPO_ROOT, stdout=log, stderr=subprocess.STDOUT)
    if timeout is None:
        return tree, log
    try:
        tree.root.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"timeout after {timeout:g} s: {' '.join(cmd)}\n"
                    f"{(out.parent / f'{out.name}.log').read_text()[-3000:]}")
    finally:
        log.close()
    return tree, None


def _run_dir(out: Path) -> Path:
    dirs = [d for d in out.iterdir() if d.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


# ------------------------------------------------------------------------ integration: clients
@pytest.mark.realtime
@pytest.mark.integration
def test_mavsdk_and_pymavlink_gcs_against_the_fc(tmp_path: Path, proc_reaper: ProcReaper) -> None:
    """MAVSDK (not written here) on the companion endpoint sees a PX4 quadrotor, reads position
    and attitude, arms, switches to offboard and flies North acceleration setpoints (3135).
    Before that, pymavlink's mavutil on the ground-station endpoint: refusals with STATUSTEXT,
    malformed frames and unknown messages counted, offboard loss -> hold after 1.0 s."""
    mavsdk = pytest.importorskip("mavsdk", reason="MAVSDK-Python (pip install mavsdk) not installed")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Offboard
    from mavsdk.plugins.offboard.offboard import AccelerationNed
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    port, gport = _free_udp(), _free_udp()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gport}", source_system=255, source_component=190,
                                     dialect="common")
    out = tmp_path / "sdk"
    tree, log = _rig_up(proc_reaper, out, ["--set", "duration_s=40", "--set", "link.mode=mavlink",
                                           "--set", f"link.fc_url=udpout:127.0.0.1:{port}",
                                           "--set", f"link.gcs_url=udpout:127.0.0.1:{gport}",
                                           # MAVSDK cannot sign: admitted unsigned, by its ids
                                           "--set", "link.signing=false",
                                           "--set", "link.companion_compid=195",
                                           "--except", "companion"])
    try:
        # ---- the ground-station endpoint, with pymavlink as the client
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
        assert hb is not None, "no HEARTBEAT on the ground-station endpoint within 30 s"
        assert (hb.type, hb.autopilot, hb.get_srcSystem(), hb.get_srcComponent()) == (2, 12, 1, 1)
        gcs.target_system, gcs.target_component = 1, 1

        texts: list[str] = []

        def command(cmd: int, *p: float) -> int:
            params = list(p) + [0.0] * (7 - len(p))
            gcs.mav.command_long_send(1, 1, cmd, 0, *params)
            t_end = time.monotonic() + 5.0
            while time.monotonic() < t_end:
                m = gcs.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.5)
                if m is not None and m.get_type() == "STATUSTEXT":
                    texts.append(m.text)
                elif m is not None and m.command == cmd:
                    return int(m.result)
            pytest.fail(f"no COMMAND_ACK for {cmd} within 5 s")

        def statustext(words: str, timeout: float = 5.0) -> str:
            t_end = time.monotonic() + timeout
            while time.monotonic() < t_end:
                hit = [t for t in texts if words in t]
                if hit:
                    texts.clear()
                    return hit[0]
                m = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
                if m is not None:
                    texts.append(m.text)
            pytest.fail(f"no STATUSTEXT containing {words!r} (got {texts})")

        assert command(176, 1 | 128, 6) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        statustext("Offboard not available")
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3135 | 512, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0)
        statustext("force")
        gcs.write(b"\xfd\x09\x00\x00\x07\x01\x01\x00\x00\x00" + b"garbage!!" + b"\x00\x00")  # bad CRC
        gcs.write(b"\x55\xaa\x00 line noise \x01\x02")
        mav_unknown = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        frame = bytearray(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav_unknown))
        frame[7:10] = (60001).to_bytes(3, "little")  # a message id nobody knows
        gcs.write(bytes(frame))
        assert command(511, px4.ID["ODOMETRY"], 20_000) == mavlink.MAV_RESULT_ACCEPTED
        assert command(512, px4.ID["AUTOPILOT_VERSION"]) == mavlink.MAV_RESULT_ACCEPTED
        assert command(400, 1) == mavlink.MAV_RESULT_ACCEPTED
        # offboard loss: stream 1 s of velocity setpoints, switch, stop -> hold after COM_OF_LOSS_T
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.0:
            gcs.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3527, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
            time.sleep(0.05)
        assert command(176, 1 | 128, 6) == mavlink.MAV_RESULT_ACCEPTED
        t_stop = time.monotonic()
        mode = None
        while time.monotonic() - t_stop < 5.0:
            m = gcs.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=1.0)
            if m is not None and m.get_type() == "STATUSTEXT":
                texts.append(m.text)
            elif m is not None and m.get_srcSystem() == 1:
                mode = m.custom_mode
                if mode == px4.CUSTOM_HOLD:
                    break
        lost_after = time.monotonic() - t_stop
        assert mode == px4.CUSTOM_HOLD, f"still {px4.custom_mode_name(mode or 0)} 5 s after the setpoints stopped"
        assert 0.9 <= lost_after <= 2.3, lost_after  # 1.0 s loss + heartbeat period (1 Hz)
        statustext("offboard lost")

        # ---- MAVSDK on the companion endpoint
        cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.COMPANION_COMPUTER)
        with mavsdk.Mavsdk(cfg) as sdk:
            assert sdk.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
            system = sdk.first_autopilot(15.0)
            assert system is not None, "MAVSDK found no autopilot within 15 s"
            assert system.autopilot_type() == mavsdk.Autopilot.PX4
            assert system.vehicle_type() == mavsdk.Vehicle.MULTICOPTER
            tel, act, off = Telemetry(system), Action(system), Offboard(system)
            time.sleep(1.0)
            pv, att = tel.position_velocity_ned(), tel.attitude_euler()
            assert abs(pv.position.down_m + 2.0) < 0.3, pv  # hovering at 2 m
            assert abs(att.roll_deg) < 5 and abs(att.pitch_deg) < 5, att
            act.arm()  # raises ActionError unless the fc ACKs it as accepted
            t_end = time.monotonic() + 3.0  # MAVSDK's armed flag follows the 1 Hz HEARTBEAT
            while not tel.armed() and time.monotonic() < t_end:
                time.sleep(0.1)
            assert tel.armed(), "MAVSDK does not see the vehicle armed 3 s after arm()"
            off.set_acceleration_ned(AccelerationNed(0.0, 0.0, 0.0))
            time.sleep(0.3)
            off.start()
            n0 = tel.position_velocity_ned().position.north_m
            off.set_acceleration_ned(AccelerationNed(1.0, 0.0, 0.0))
            time.sleep(1.0)
            v_peak = tel.position_velocity_ned().velocity.north_m_s
            off.set_acceleration_ned(AccelerationNed(-1.0, 0.0, 0.0))
            time.sleep(1.0)
            off.set_acceleration_ned(AccelerationNed(0.0, 0.0, 0.0))
            time.sleep(0.5)
            assert tel.flight_mode() == FlightMode.OFFBOARD
            moved = tel.position_velocity_ned().position.north_m - n0
            off.stop()
        # 1 m/s^2 for ~1 s: ~1 m/s (the payload pulls back and the sleeps are not exact on a
        # loaded machine, hence the wide band), then -1 m/s^2 brings it back towards 0:
        # the vehicle moved North by roughly 0.5-1 m.
        assert 0.4 <= v_peak <= 1.3, f"North velocity {v_peak:.2f} m/s after 1 s at 1 m/s^2"
        assert 0.3 <= moved <= 1.6, f"moved {moved:.2f} m North (1 m/s^2 for 1 s then -1 m/s^2)"
    finally:
        gcs.close()
    # the clients are done: stop the run as its user would (Ctrl-C, a clean stop, exit 130)
    # rather than wait out the 40 s the flight was given so that no client could outlast it
    running = tree.root.poll() is None
    tree.root.send_signal(signal.SIGINT)
    try:
        code = tree.root.wait(timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("rig up did not stop within 60 s of Ctrl-C")
    finally:
        log.close()
    assert running and code == 130, (code, (out.parent / "sdk.log").read_text()[-2000:])
    rec = load_recording(_run_dir(out) / "run.mcap")
    ls = link_summary(rec)
    fc_end, gcs_end = ls["ends"]["fc"], ls["ends"]["gcs"]
    assert gcs_end["bad_frames"] >= 2 and gcs_end["unknown_msgs"] >= 1, gcs_end
    assert ls["setpoints"]["type_masks"].get("3135", 0) > 20  # MAVSDK's acceleration setpoints
    assert fc_end["rx_msgs"] > 50
    refused = ls["setpoints"]["refused"]
    assert any("force" in r for r in refused), refused
    modes = {s.nav_state for s in rec.get("fc/status")}
    assert {"offboard_accel", "failsafe_hold"} <= modes, modes


# ------------------------------------------------------------------------ integration: companion
@pytest.mark.realtime
@pytest.mark.integration
def test_pid_step_over_mavlink_uart_921600_transport(tmp_path: Path, proc_reaper: ProcReaper) -> None:
    """The PID step over the emulated 921600-baud UART, in real time: PX4's velocity type mask
    on the wire, ODOMETRY and the other streams at their rates, the line far from full and
    nothing dropped. Its flight is compared with Zenoh's in lockstep (below)."""
    out = tmp_path / "uart"
    _rig_up(proc_reaper, out, ["--set", "duration_s=8", *STEP, "--set", "link.mode=mavlink",
                               "--set", "link.transport=uart", "--set", "link.baud=921600"], timeout=60)
    ls = link_summary(load_recording(_run_dir(out) / "run.mcap"))
    assert ls["mode"] == "mavlink" and not ls["saturated"], ls["reasons"]
    assert ls["setpoints"]["type_masks"] == {"3520": ls["setpoints"]["received"]}
    assert ls["ends"]["companion"]["rx_msgs_per_s_mean"] > 250  # streams incl. ODOMETRY 100 Hz
    uart = ls["ends"]["uart fc->companion"]
    assert uart["baud"] == 921600 and uart["utilization_max"] < 0.6 and uart["dropped_bytes"] == 0


def _lockstep_metrics(tmp_path: Path, profile: str, link: list[str]) -> dict:
    prof = load_profile(REPO_ROOT / "profiles" / f"{profile}.yaml",
                        ["duration_s=14", "scenario.step_time_s=3", *link])
    s = fly(prof, tmp_path / f"{profile}_{'_'.join(link) or 'zenoh'}", "lockstep").summary
    assert s is not None
    return {"verdict": s["verdict"], "rise": s["step"]["rise_time_s"], "overshoot": s["step"]["overshoot_pct"],
            "swing_peak": s["swing"]["peak_deg"], "rms": s["step"]["rms_error_after_settling"]}


LINKS = {"udp": ["link.mode=mavlink", "link.transport=udp"],
         "uart": ["link.mode=mavlink", "link.transport=uart", "link.baud=921600"]}


@pytest.mark.parametrize("profile", ["step_pid", "step_mpc"])
def test_step_over_mavlink_udp_and_uart_is_the_zenoh_flight(profile: str, tmp_path: Path) -> None:
    """The step over MAVLink/UDP and the 921600-baud UART against Zenoh, in lockstep: the same
    verdict and the same step within the link's own effect. It is small and measured: the
    companion reads ODOMETRY at 100 Hz (Zenoh: fc/odometry at 125 Hz), 0.3 ms later, through
    pymavlink's float32 fields. Measured: PID rise 0.000 s, overshoot 0.01 points, swing peak
    0.01 deg apart; MPC 0.002 s, 0.47 points, 0.06 deg. The bars are a few times that."""
    zenoh = _lockstep_metrics(tmp_path, profile, [])
    for name, link in LINKS.items():
        m = _lockstep_metrics(tmp_path, profile, link)
        assert m["verdict"] == zenoh["verdict"], (name, m, zenoh)
        assert abs(m["rise"] - zenoh["rise"]) < 0.02, (name, m, zenoh)
        assert abs(m["overshoot"] - zenoh["overshoot"]) < 1.5, (name, m, zenoh)
        assert abs(m["swing_peak"] - zenoh["swing_peak"]) < 0.3, (name, m, zenoh)
        assert abs(m["rms"] - zenoh["rms"]) < 0.005, (name, m, zenoh)


def test_uart_9600_baud_loses_the_flight_in_lockstep(tmp_path: Path) -> None:
    """At 9600 baud the fc's streams do not fit the line (rig/mavlink/virtual.py drops whole
    frames, as the relay does): the companion sees odometry too rarely and the step is lost."""
    m = _lockstep_metrics(tmp_path, "step_mpc", ["link.mode=mavlink", "link.transport=uart", "link.baud=9600"])
    assert m["verdict"] == "unstable" and m["rise"] is None, m


@pytest.mark.realtime
@pytest.mark.integration
def test_uart_9600_baud_is_reported_saturated(tmp_path: Path, proc_reaper: ProcReaper) -> None:
    out = tmp_path / "slow"
    _rig_up(proc_reaper, out, ["--set", "duration_s=6", *STEP, "--set", "link.mode=mavlink",
                               "--set", "link.transport=uart", "--set", "link.baud=9600"], timeout=60)
    ls = link_summary(load_recording(_run_dir(out) / "run.mcap"))
    assert ls["saturated"], ls
    up = ls["ends"]["uart fc->companion"]
    assert up["capacity_bytes_per_s"] == 960.0 and up["offered_bytes_per_s_mean"] > 5 * 960
    assert up["dropped_bytes"] > 0 and up["seq_gaps"] > 0
    assert up["tx_bytes_per_s_mean"] <= 1.1 * 960  # never more than the line carries
    assert any("uart fc->companion saturated" in r and "9600 baud" in r for r in ls["reasons"]), ls["reasons"]
