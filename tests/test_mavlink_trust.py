"""MAVLink trust (rig/mavlink/trust.py, docs/mavlink.md): who may talk to the fc and the
companion, signing, floods, stale odometry, loopback binds and ports in use.

The gate's rules are shown on real pymavlink frames in-process; the hostile run is a real
`rig up` over MAVLink attacked by this test process while it flies (another local program:
foreign-sysid setpoints, commands and interval requests, unsigned frames, forged odometry to
the companion, a flood), and the ports/binds are real sockets.
"""

from __future__ import annotations

import itertools
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from conftest import REPO_ROOT, ProcReaper, run_cli, wait_until

from rig.fly import fly
from rig.mavlink import px4, virtual
from rig.mavlink.companion_link import CompanionLink
from rig.mavlink.io import MavIO
from rig.mavlink.px4 import mavlink
from rig.mavlink.trust import TrustGate, signing_timestamp, stale_setpoint
from rig.profile import load_profile
from rig.record import load_recording, payload_hash

KEY = bytes(range(32))
MPC = "profiles/step_mpc.yaml"


def _packer(sysid: int, compid: int, key: bytes | None = None, stamp: int | None = None,
            link_id: int = 3) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = signing_timestamp() if stamp is None else stamp
    return mav


def _setpoint() -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 3135, 0, 0, 0, 0, 0, 0, 5.0, 0, 0, 0, 0)


def _frame(msg: mavlink.MAVLink_message, mav: mavlink.MAVLink) -> bytes:
    return bytes(msg.pack(mav))


# ------------------------------------------------------------------------ the gate, in-process
def test_gate_admits_only_signed_frames_of_its_peers() -> None:
    gate = TrustGate({(1, 191)}, KEY, "fc")
    good = _frame(_setpoint(), _packer(1, 191, KEY))
    assert gate.admit(good) == [good]
    assert gate.admit(_frame(_setpoint(), _packer(1, 191))) == []  # unsigned, claiming the companion
    assert gate.admit(_frame(_setpoint(), _packer(77, 191, KEY))) == []  # signed, another system
    assert gate.admit(_frame(_setpoint(), _packer(1, 191, bytes(32)))) == []  # another key
    assert gate.admit(good) == []  # the same frame again
    assert gate.refused == {"unsigned:1": 1, "foreign system:77": 1, "bad signature:1": 1,
                            "replayed:1": 1}
    # one datagram with garbage around a good frame: the garbage counted, the frame kept
    later = _frame(_setpoint(), _packer(1, 191, KEY))
    assert gate.admit(b"\x00junk" + later + b"\xfd\x01") == [later]
    assert gate.by_reason()["malformed"] == 2


def test_a_forged_future_timestamp_does_not_lock_the_genuine_stream_out() -> None:
    """pymavlink records a frame's timestamp before checking its HMAC: one forged frame
    stamped far ahead then makes every genuine frame 'old'. The gate checks the HMAC first."""
    gate = TrustGate({(1, 1)}, KEY, "companion")
    now = signing_timestamp()
    forged = _frame(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3), _packer(1, 1, bytes(32), now + 10**9))
    assert gate.admit(forged) == []
    genuine = _frame(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3), _packer(1, 1, KEY, now))
    assert gate.admit(genuine) == [genuine]
    # pymavlink's own check, for contrast: the forged frame locks the stream out
    parser = mavlink.MAVLink(None)
    parser.signing.secret_key = KEY
    parser.robust_parsing = True
    parser.parse_buffer(forged)
    assert [m.get_type() for m in parser.parse_buffer(genuine)] == ["BAD_DATA"]


def test_seq_gaps_count_only_trusted_frames_and_no_repeats() -> None:
    """The flood of one sender repeating seq 0 read as 255 lost frames each (65,962,572 for
    262,158): a repeat is not a loss, and an untrusted frame is not counted at all."""
    a, b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b.bind(("127.0.0.1", 0))
    port = b.getsockname()[1]
    b.close()
    io = MavIO.open(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1, side="fc",
                    gate=TrustGate({(1, 191)}, None, "fc"))
    try:
        hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        mine = _packer(1, 191)
        frames = [_frame(hb, mine) for _ in range(5)]  # seq 0..4
        for f in frames + [frames[0]] * 50 + [_frame(hb, _packer(9, 9))] * 20:
            a.sendto(f, ("127.0.0.1", port))
        # a generous budget: this test is about the counts, not the fc's per-state budget
        assert wait_until(lambda: io.poll(max_s=0.5) is not None and io.rx_msgs >= 55
                          and io.refused.get("foreign system:9", 0) >= 20, 10.0)
        assert io.seq_gaps == 0, io.seq_gaps
        assert io.refused.get("foreign system:9", 0) == 20
    finally:
        io.close()
        a.close()


def test_a_listening_end_locks_onto_its_trusted_peer(monkeypatch: pytest.MonkeyPatch) -> None:
    """udpin: the first trusted sender's address becomes the only one the kernel delivers
    (and the only one answered); silent for UNLOCK_AFTER_S, the end listens to all again."""
    from rig.mavlink import io as mio

    monkeypatch.setattr(mio, "UNLOCK_AFTER_S", 0.3)
    port = _free_udp()
    end = MavIO.open(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1, side="fc",
                     gate=TrustGate({(1, 191)}, KEY, "fc"))
    first, second = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    first.bind(("127.0.0.1", 0))
    second.bind(("127.0.0.1", 0))
    try:
        first.sendto(_frame(_setpoint(), _packer(1, 191, KEY, link_id=3)), ("127.0.0.1", port))
        assert wait_until(lambda: len(end.poll()) == 1 or end.conn.dest is not None, 2.0)
        assert end.conn.dest == first.getsockname()
        second.sendto(_frame(_setpoint(), _packer(1, 191, KEY, link_id=4)), ("127.0.0.1", port))
        time.sleep(0.1)
        assert end.poll() == [] and end.refused == {}  # refused by the kernel, unread
        time.sleep(0.4)
        end.poll()  # silent past UNLOCK_AFTER_S: listening to all again
        assert end.conn.dest is None
        second.sendto(_frame(_setpoint(), _packer(1, 191, KEY, link_id=4)), ("127.0.0.1", port))
        assert wait_until(lambda: end.poll() != [] or end.conn.dest == second.getsockname(), 2.0)
        assert end.conn.dest == second.getsockname()
    finally:
        end.close()
        first.close()
        second.close()


def test_stale_odometry_rule_and_the_companion_asks_again() -> None:
    ms = 1_000_000
    assert stale_setpoint(1000 * ms, 990, 995 * ms, 250 * ms, True) == ""
    assert stale_setpoint(1000 * ms, 700, 995 * ms, 250 * ms, True) == "stale odometry"
    assert stale_setpoint(1000 * ms, 990, 700 * ms, 250 * ms, False) == "no odometry sent on this link"
    assert stale_setpoint(1000 * ms, 2000, 995 * ms, 250 * ms, True) == "odometry stamp ahead of the fc"
    link = CompanionLink(stale_s=0.25)
    link.tick(0)
    link.acks[px4.CMD_SET_MESSAGE_INTERVAL] = mavlink.MAV_RESULT_ACCEPTED
    odo = mavlink.MAVLink_odometry_message(0, 1, 8, 0, 0, -2, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                           [0.0] * 21, [0.0] * 21, 0, 0, 100)
    odo._header = mavlink.MAVLink_header(331, 0, 0, 0, 1, 1)
    link.handle(odo, 100 * ms)
    link.tick(101 * ms)
    assert link.streams_ready
    out = link.tick(400 * ms)  # 300 ms without odometry
    asks = [m for m in out if m.get_type() == "COMMAND_LONG" and m.command == px4.CMD_SET_MESSAGE_INTERVAL]
    assert len(asks) == 2 and link.stream_rerequests == 1


# ------------------------------------------------------------------------ the attack in lockstep
def _lockstep(tmp_path: Path, name: str, attack: bool, gates: dict) -> str:
    prof = load_profile(REPO_ROOT / MPC, ["duration_s=4", "link.mode=mavlink"])
    orig_fc, orig_comp = virtual.LockstepMavlink.fc_receive, virtual.LockstepMavlink.companion_receive
    done = set()

    def fc_receive(self, t_ns: int) -> None:
        gates["fc"], gates["companion"] = self.wire.to_fc.gate, self.wire.to_companion.gate
        if attack and t_ns >= 2_000_000_000 and "fc" not in done:
            done.add("fc")
            key = self.wire.to_fc.key  # even a stranger holding the run's key is not a peer
            w = self.wire.to_fc
            w.inject(t_ns, _frame(_setpoint(), _packer(77, 190, key)) * 50)
            w.inject(t_ns, _frame(mavlink.MAVLink_command_long_message(
                1, 1, px4.CMD_DO_SET_MODE, 0, 1, px4.MAIN_POSCTL, 0, 0, 0, 0, 0), _packer(77, 190, key)))
            w.inject(t_ns, _frame(mavlink.MAVLink_set_mode_message(1, 1, px4.CUSTOM_POSITION), _packer(77, 190, key)))
            w.inject(t_ns, _frame(mavlink.MAVLink_command_long_message(
                1, 1, px4.CMD_SET_MESSAGE_INTERVAL, 0, px4.ID["ODOMETRY"], -1, 0, 0, 0, 0, 0), _packer(77, 190, key)))
            w.inject(t_ns, _frame(_setpoint(), _packer(1, 191)) * 20)  # the companion's ids, unsigned
            w.inject(t_ns, _frame(_setpoint(), _packer(1, 191, bytes(32))) * 10)  # another key
            w.inject(t_ns, _frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), _packer(66, 1)) * 5000)
        return orig_fc(self, t_ns)

    def companion_receive(self, t_ns: int):
        if attack and t_ns >= 2_500_000_000 and "companion" not in done:
            done.add("companion")
            odo = mavlink.MAVLink_odometry_message((t_ns + 100_000_000) // 1000, 1, 8, 0, 0, -30, [1, 0, 0, 0],
                                                   0, 0, 0, 0, 0, 0, [0.0] * 21, [0.0] * 21, 0, 0, 100)
            far = signing_timestamp() + 10**9
            self.wire.to_companion.inject(t_ns, _frame(odo, _packer(1, 1)) * 30)  # unsigned
            self.wire.to_companion.inject(t_ns, _frame(odo, _packer(1, 1, bytes(32), far)) * 30)  # forged, far ahead
        return orig_comp(self, t_ns)

    virtual.LockstepMavlink.fc_receive = fc_receive  # type: ignore[method-assign]
    virtual.LockstepMavlink.companion_receive = companion_receive  # type: ignore[method-assign]
    try:
        res = fly(prof, tmp_path / name, "lockstep", analyze=False)
    finally:
        virtual.LockstepMavlink.fc_receive, virtual.LockstepMavlink.companion_receive = orig_fc, orig_comp
    return payload_hash(res.mcap)[0]


def test_hostile_mavlink_in_lockstep_leaves_the_flight_bit_identical(tmp_path: Path) -> None:
    """The same attacks as the real-time run below, on lockstep's wire, with a stranger who
    even holds the run's key: the recording (track, modes, setpoints, every message) is
    bit-identical to the unattacked flight's, and each frame is counted under its reason."""
    clean_gates: dict = {}
    clean = _lockstep(tmp_path, "clean", False, clean_gates)
    gates: dict = {}
    attacked = _lockstep(tmp_path, "attacked", True, gates)
    assert attacked == clean
    assert clean_gates["fc"].refused == {} and clean_gates["companion"].refused == {}
    # the 50 setpoints are one frame repeated: the first is a foreign system's, the rest replays
    assert gates["fc"].refused == {"foreign system:77": 4, "replayed:77": 49, "unsigned:1": 20,
                                   "bad signature:1": 10, "unsigned:66": 5000}, gates["fc"].refused
    assert gates["companion"].refused == {"unsigned:1": 30, "bad signature:1": 30}, gates["companion"].refused


def _starved(tmp_path: Path, name: str, rerequest: bool) -> tuple[object, object]:
    """Lockstep step_mpc whose ODOMETRY stream is turned off at t = 2 s by a key holder
    speaking as the companion (the worst case: the gate lets it in)."""
    prof = load_profile(REPO_ROOT / MPC, ["duration_s=4", "link.mode=mavlink"])
    orig_init, orig_fc = virtual.LockstepMavlink.__init__, virtual.LockstepMavlink.fc_receive
    seen: dict = {}

    def init(self, profile, fc_controller) -> None:
        orig_init(self, profile, fc_controller)
        seen["mav"] = self
        if not rerequest:
            self.companion.stale_s = 0.0

    def fc_receive(self, t_ns: int) -> None:
        if t_ns >= 2_000_000_000 and "done" not in seen:
            seen["done"] = True
            off = mavlink.MAVLink_command_long_message(1, 1, px4.CMD_SET_MESSAGE_INTERVAL, 0,
                                                       px4.ID["ODOMETRY"], -1, 0, 0, 0, 0, 0)
            # its own signing stream (link id 9), as a second key holder has
            self.wire.to_fc.inject(t_ns, _frame(off, _packer(1, 191, self.wire.to_fc.key, link_id=9)))
        return orig_fc(self, t_ns)

    virtual.LockstepMavlink.__init__ = init  # type: ignore[method-assign]
    virtual.LockstepMavlink.fc_receive = fc_receive  # type: ignore[method-assign]
    try:
        res = fly(prof, tmp_path / name, "lockstep", analyze=False)
    finally:
        virtual.LockstepMavlink.__init__, virtual.LockstepMavlink.fc_receive = orig_init, orig_fc
    return seen["mav"], load_recording(res.mcap)


def test_starved_odometry_is_asked_for_again_or_the_fc_fails_over(tmp_path: Path) -> None:
    """ODOMETRY turned off mid-flight: the companion asks for it again after
    link.odometry_stale_s and flies on; a companion that does not (or cannot) is lost: the
    fc refuses its setpoints (no odometry sent on the link) and holds after COM_OF_LOSS_T."""
    mav, rec = _starved(tmp_path, "rerequest", True)
    assert mav.companion.stream_rerequests >= 1
    modes = [s.nav_state for s in rec.get("fc/status")]
    assert "failsafe_hold" not in modes and modes[-1] == "offboard_accel", sorted(set(modes))
    mav, rec = _starved(tmp_path, "silent", False)
    refused = mav.fc_end.setpoints_refused
    assert refused.get("no odometry sent on this link", 0) > 20, refused
    modes = [(s.stamp_ns / 1e9, s.nav_state) for s in rec.get("fc/status")]
    held = [t for t, m in modes if m == "failsafe_hold"]
    assert held and 2.9 <= held[0] <= 3.4, modes  # 2 s + COM_OF_LOSS_T 1 s (+ the 10 Hz status)


# ------------------------------------------------------------------------ refused before start
def _free_udp() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_port_in_use_is_exit_2_before_anything_starts(tmp_path: Path) -> None:
    held = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    held.bind(("127.0.0.1", 0))
    port = held.getsockname()[1]
    try:
        r = run_cli(["up", MPC, "--out", tmp_path, "--quiet", "--no-plots", "--set", "link.mode=mavlink",
                     "--set", f"link.fc_url=udpout:127.0.0.1:{port}"])
    finally:
        held.close()
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "in use" in lines[0] and str(port) in lines[0], r.stderr
    assert not [p for p in tmp_path.iterdir() if p.is_dir()], "a run folder was left behind"


def test_bind_beyond_loopback_needs_listen(tmp_path: Path) -> None:
    r = run_cli(["up", MPC, "--out", tmp_path, "--quiet", "--no-plots", "--set", "link.mode=mavlink",
                 "--set", "link.bind=0.0.0.0"])
    assert r.returncode == 2, r
    assert r.stderr.strip().splitlines() == [
        "error: link.bind: 0.0.0.0 is not loopback; pass rig up --listen to open MAVLink beyond this host"] \
        or ("link.bind" in r.stderr and "--listen" in r.stderr and len(r.stderr.strip().splitlines()) == 1), r.stderr


def test_sockets_bind_loopback_unless_opened() -> None:
    """pymavlink's udpout leaves its socket to the kernel, which binds 0.0.0.0 on the first
    send (reachable from the network); the rig's binds link.bind, 127.0.0.1 by default, and
    opens beyond it only when asked."""
    from rig.mavlink.link import check_bind
    from rig.mavlink.px4 import mavutil

    port = _free_udp()
    theirs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1)
    ours = MavIO.open(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, side="fc")
    try:
        hb = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
        theirs.mav.send(hb)
        ours.send(hb)
        assert theirs.port.getsockname()[0] == "0.0.0.0"
        assert ours.conn.local()[0] == "127.0.0.1"
    finally:
        theirs.close()
        ours.close()
    prof = load_profile(REPO_ROOT / MPC, ["link.mode=mavlink", "link.bind=0.0.0.0"])
    check_bind(prof, allow_remote=True)  # rig up --listen
    with pytest.raises(Exception, match="not loopback"):
        check_bind(prof, allow_remote=False)


# ------------------------------------------------------------------------ the hostile run
def _node(root: psutil.Process, name: str) -> psutil.Process | None:
    for p in root.children(recursive=True):
        try:
            if f"nodes.{name}" in p.cmdline():
                return p
        except psutil.Error:
            continue
    return None


def _udp_addrs(p: psutil.Process) -> list[tuple[str, int]]:
    return [(c.laddr.ip, c.laddr.port) for c in p.net_connections(kind="udp")]


class _Attacker:
    """Another local program: sends what an attacker would, counts what it gets back."""

    def __init__(self, fc: tuple[str, int], companion: tuple[str, int]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.fc, self.companion = fc, companion
        self.sent: dict[str, int] = {}
        self.received = 0

    def send(self, what: str, frame: bytes, to: tuple[str, int], n: int = 1) -> None:
        for _ in range(n):
            self.sock.sendto(frame, to)
        self.sent[what] = self.sent.get(what, 0) + n

    def drain(self) -> None:
        while True:
            try:
                self.sock.recv(65535)
                self.received += 1
            except BlockingIOError:
                return

    def flood(self, seconds: float, to: tuple[str, int]) -> tuple[int, tuple[int, int]]:
        """HEARTBEATs as fast as this process can send them; (frames, wall window)."""
        hb = _frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), _packer(66, 1))
        n, t0, t_end = 0, time.time_ns(), time.monotonic() + seconds
        while time.monotonic() < t_end:
            for _ in range(200):
                try:
                    self.sock.sendto(hb, to)
                    n += 1
                except OSError:  # a full send buffer; a closed port's ICMP
                    pass
        return n, (t0, time.time_ns())


@pytest.mark.realtime
@pytest.mark.integration
def test_hostile_mavlink_changes_nothing_and_is_counted(tmp_path: Path, proc_reaper: ProcReaper) -> None:
    """During an MPC step over signed MAVLink in the default layout (the fc's socket connected
    to the companion's, the companion listening): foreign-sysid setpoints (North 5 m/s^2,
    the fly-away), DO_SET_MODE / SET_MODE, SET_MESSAGE_INTERVAL(ODOMETRY, off) and unsigned
    frames claiming the companion, all at the fc's port; forged ODOMETRY (sysid 1, unsigned)
    at the companion's; a 1.5 s HEARTBEAT flood at the fc. The kernel refuses everything: the
    fc's socket is connected to the companion's, and the companion's locked onto the fc's
    at its first trusted frame (nothing reaches a gate: not read, not counted); nobody else
    hears from the rig, and the flight
    is the companion's alone: its setpoints only, offboard throughout, no failover. Flooded,
    the fc misses no more states and answers no later (p99, within 2x) than under the same
    flood sent to a port nobody reads: on this 2-core machine the flooding process's own CPU
    is most of what a flood costs, so that is the fair control. (The listening layout,
    where each foreign frame reaches the gate and is counted per sysid, is the lockstep
    test's above: the same gate.)"""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "rig.cli", "up", MPC, "--out", str(out), "--quiet", "--no-plots",
           "--set", "duration_s=10", "--set", "link.mode=mavlink"]
    log = open(tmp_path / "up.log", "wb")
    tree = proc_reaper.popen(cmd, cwd=REPO_ROOT, stdout=log, stderr=subprocess.STDOUT)
    root = psutil.Process(tree.root.pid)
    try:
        assert wait_until(lambda: _node(root, "fc") and _node(root, "companion") and all(
            _udp_addrs(_node(root, n)) for n in ("fc", "companion")), 30.0, 0.2), "nodes not up"
        fc_addrs, comp_addrs = _udp_addrs(_node(root, "fc")), _udp_addrs(_node(root, "companion"))
        # secure by default: every MAVLink socket on loopback
        assert all(ip == "127.0.0.1" for ip, _ in fc_addrs + comp_addrs), (fc_addrs, comp_addrs)
        run_dir = next(p for p in out.iterdir() if p.is_dir())
        comp_port = int(json.loads((run_dir / "mavlink.json").read_text())["companion"].split(":")[2])
        att = _Attacker(fc_addrs[0], ("127.0.0.1", comp_port))
        time.sleep(3.0)  # the step is flying
        foreign = _packer(77, 190)
        att.send("setpoint 77", _frame(_setpoint(), foreign), att.fc, 100)
        att.send("set_mode 77", _frame(mavlink.MAVLink_command_long_message(
            1, 1, px4.CMD_DO_SET_MODE, 0, 1, px4.MAIN_POSCTL, 0, 0, 0, 0, 0), foreign), att.fc, 10)
        att.send("set_mode msg 77", _frame(mavlink.MAVLink_set_mode_message(1, 1, px4.CUSTOM_POSITION), foreign),
                 att.fc, 10)
        att.send("interval 77", _frame(mavlink.MAVLink_command_long_message(
            1, 1, px4.CMD_SET_MESSAGE_INTERVAL, 0, px4.ID["ODOMETRY"], -1, 0, 0, 0, 0, 0), foreign), att.fc, 10)
        # impersonating the companion (its ids, no key) and the fc (forged odometry, 100 ms ahead)
        att.send("unsigned companion", _frame(_setpoint(), _packer(1, 191)), att.fc, 50)
        odo = mavlink.MAVLink_odometry_message(10**9, 1, 8, 0, 0, -30, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                               [0.0] * 21, [0.0] * 21, 0, 0, 100)
        att.send("forged odometry", _frame(odo, _packer(1, 1)), att.companion, 100)
        calm = (time.time_ns() - 2_000_000_000, time.time_ns())
        # the control: the same flood to a port nobody reads costs the machine as much CPU
        _, dead_win = att.flood(1.5, ("127.0.0.1", _free_udp()))
        flooded, flood_win = att.flood(1.5, att.fc)
        time.sleep(0.5)
        att.drain()
        code = tree.root.wait(timeout=60)
    finally:
        log.close()
    text = (tmp_path / "up.log").read_text()
    assert att.received == 0, f"the rig sent {att.received} datagrams to the attacker"
    rec = load_recording(run_dir / "run.mcap")
    sps = rec.get("mavlink/setpoint")
    assert sps and all(s.sender == "companion" for s in sps)
    assert all(s.type_mask != 3135 or s.acceleration[0] != 5.0 for s in sps), "a foreign setpoint flew"
    modes = [s.nav_state for s in rec.get("fc/status")]
    switches = sum(1 for a, b in itertools.pairwise(modes) if a != b)
    assert set(modes) <= {"hold", "offboard_accel"} and switches <= 1, modes
    assert rec.get("fc/status")[-1].mavlink_refused == {}  # the kernel refused it all
    assert flooded > 5000, flooded
    comp = rec.get("mavlink/companion")[-1]
    assert comp.refused == {}, comp.refused  # locked onto the fc: the kernel refused the forgery too
    assert not [o for o in rec.get("companion/odometry") if o.position[2] == -30.0], "forged odometry got in"
    assert "stream re-requests 0" in comp.detail, comp.detail
    assert code in (0, 1), text[-3000:]  # a flight, judged (no node failed, no bad input)
    # a flood the fc reads costs its control no more than the same flood it never sees (the
    # sender's CPU alone: on a loaded 2-core machine that is most of what a flood does)
    sent = {m.seq: m.sent_ns for m in rec.get("sim/state")}
    done = {a.state_seq: a.sent_ns for a in rec.get("fc/actuators")}

    def window(win: tuple[int, int]) -> tuple[float, int]:
        """p99 state -> actuator latency (ms) and states without actuators in `win`."""
        seqs = [q for q, t in sent.items() if win[0] <= t < win[1]]
        lat = sorted(done[q] - sent[q] for q in seqs if q in done)
        return lat[len(lat) * 99 // 100] / 1e6, sum(1 for q in seqs if q not in done)

    (p_calm, m_calm), (p_dead, m_dead), (p_fc, m_fc) = window(calm), window(dead_win), window(flood_win)
    numbers = (f"p99 / missed: calm {p_calm:.1f} ms / {m_calm}, unread flood {p_dead:.1f} / {m_dead}, "
               f"fc flooded {p_fc:.1f} / {m_fc}")
    assert p_fc <= 2 * p_dead, numbers
    assert m_fc <= 2 * m_dead + 10, numbers
    print(numbers)
