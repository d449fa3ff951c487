"""rig.bus on real Zenoh sessions over loopback: a router and two clients per test.

No timing assertions: everything that depends on delivery is polled with a generous
deadline, and a deadline that passes fails the test.
"""

from __future__ import annotations

import json
import random
import secrets
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from rig.bus import Bus, free_port, key, make_config, open_router
from rig.errors import RigError
from rig.messages import Heartbeat, SimState, encode

DEADLINE_S = 15.0


def _state(stamp_ns: int = 0) -> SimState:
    return SimState(stamp_ns=stamp_ns, position=[1.0, 2.0, -3.0], velocity=[0.1, 0.2, 0.3],
                    acceleration=[0.0, 0.0, 0.0], q=[1.0, 0.0, 0.0, 0.0],
                    angular_velocity=[0.0, 0.0, 0.01], motor_thrust=[2.0, 2.0, 2.0, 2.0])


class Net:
    def __init__(self, ns: str, endpoint: str, router: Bus, a: Bus, b: Bus) -> None:
        self.ns, self.endpoint, self.router, self.a, self.b = ns, endpoint, router, a, b


@pytest.fixture
def net() -> Iterator[Net]:
    ns = "t" + secrets.token_hex(4)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open_router(ns, [endpoint]) as router:
        with Bus(ns, "alice", connect=[endpoint]) as a, Bus(ns, "bob", connect=[endpoint]) as b:
            yield Net(ns, endpoint, router, a, b)


def _until(pred, what: str, timeout: float = DEADLINE_S, interval: float = 0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(interval)
    v = pred()
    if not v:
        pytest.fail(f"timeout after {timeout:g} s waiting for {what}")
    return v


def _warm_up(pub, sub, make) -> None:
    """Publish until the subscription sees a message (declarations have propagated), then drain."""
    def got() -> bool:
        pub.put(make())
        return sub.wait(timeout=0.1) is not None
    _until(got, "the first message to arrive (subscription propagation)")
    time.sleep(0.2)
    sub.drain()


def test_key() -> None:
    assert key("run1", "sim/state") == "rig/run1/sim/state"


def test_free_port_is_loopback_and_usable() -> None:
    import socket

    port = free_port()
    assert 0 < port < 65536
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))


def test_typed_round_trip_with_seq_and_sent_ns(net: Net) -> None:
    sub = net.b.subscribe("sim/state", SimState, maxsize=256)
    pub = net.a.publisher("sim/state", SimState, control=True)
    _warm_up(pub, sub, _state)
    first_seq = pub.seq
    t0 = time.time_ns()
    for i in range(20):
        pub.put(_state(stamp_ns=i * 4_000_000))
    got: list[SimState] = []

    def all_in() -> bool:
        got.extend(sub.drain())
        return len(got) >= 20
    _until(all_in, "20 messages")
    t1 = time.time_ns()
    assert len(got) == 20
    assert [g.seq for g in got] == list(range(first_seq, first_seq + 20))
    assert [g.stamp_ns for g in got] == [i * 4_000_000 for i in range(20)]
    for g in got:
        assert t0 <= g.sent_ns <= t1
        assert g.position == [1.0, 2.0, -3.0] and g.q == [1.0, 0.0, 0.0, 0.0]
    assert sub.bad == 0 and sub.overflow == 0
    assert pub.seq == first_seq + 20


def test_data_publisher_and_wait(net: Net) -> None:
    sub = net.a.subscribe("sim/heartbeat", Heartbeat)
    pub = net.b.publisher("sim/heartbeat", Heartbeat)  # data priority, reliable
    _warm_up(pub, sub, lambda: Heartbeat(node="sim", counter=0))
    pub.put(Heartbeat(node="sim", counter=42, pid=7, host="h"))
    msg = sub.wait(timeout=DEADLINE_S)
    assert msg is not None and msg.counter == 42 and msg.node == "sim" and msg.pid == 7
    assert sub.wait(timeout=0.05) is None  # nothing else queued


def test_namespaces_do_not_cross(net: Net) -> None:
    with Bus("other" + net.ns, "carol", connect=[net.endpoint]) as c:
        other = c.subscribe("sim/state", SimState)
        sub = net.b.subscribe("sim/state", SimState)
        pub = net.a.publisher("sim/state", SimState)
        _warm_up(pub, sub, _state)
        for _ in range(5):
            pub.put(_state())
        _until(lambda: len(sub.drain()) > 0 or sub.received >= 5, "delivery in ns")
        time.sleep(0.3)
        assert other.drain() == [] and other.received == 0


def _malformed() -> list[tuple[str, bytes]]:
    good = json.loads(encode(_state()))
    rng = random.Random(1234)
    return [
        ("random_bytes", rng.randbytes(64)),
        ("empty", b""),
        ("wrong_json_syntax", b'{"stamp_ns": 1, "position": [1, 2,'),
        ("json_of_another_type", encode(Heartbeat(node="x", counter=1))),
        ("wrong_types", json.dumps({**good, "position": "north"}).encode()),
        ("string_for_int", json.dumps({**good, "seq": "3"}).encode()),
        ("nan_as_1e999", json.dumps({**good, "position": [12345.5, 0, 0]})
         .replace("12345.5", "1e999").encode()),
        ("nan_token", json.dumps({**good, "position": [12345.5, 0, 0]})
         .replace("12345.5", "NaN").encode()),
        ("wrong_length", json.dumps({**good, "q": [1, 0, 0]}).encode()),
        ("negative_seq", json.dumps({**good, "seq": -4}).encode()),
    ]


def test_malformed_payloads_are_dropped_and_counted(net: Net) -> None:
    sub = net.b.subscribe("sim/state", SimState, maxsize=256)
    pub = net.a.publisher("sim/state", SimState)
    _warm_up(pub, sub, _state)
    assert sub.bad == 0
    bad = _malformed()
    for _, raw in bad:
        net.a.put_raw("sim/state", raw)
    pub.put(_state(stamp_ns=777))
    valid: list[SimState] = []

    def done() -> bool:
        msg = sub.wait(timeout=0.1)
        if msg is not None:
            valid.append(msg)
        return bool(valid) and sub.bad >= len(bad)
    _until(done, f"{len(bad)} bad messages counted and the valid one delivered")
    assert sub.bad == len(bad), sub.last_error
    assert [v.stamp_ns for v in valid] == [777]
    assert sub.last_error and "\n" not in sub.last_error
    assert net.b.bad_counts() == {"sim/state": len(bad)}
    # the subscription still works afterwards
    pub.put(_state(stamp_ns=778))
    msg = sub.wait(timeout=DEADLINE_S)
    assert msg is not None and msg.stamp_ns == 778


def test_bounded_inbox_drops_oldest_and_latest_is_newest(net: Net) -> None:
    sub = net.b.subscribe("sim/state", SimState, maxsize=4)
    pub = net.a.publisher("sim/state", SimState, control=True)
    _warm_up(pub, sub, _state)
    overflow0 = sub.overflow
    n = 30
    for i in range(n):
        pub.put(_state(stamp_ns=i))
    # all n arrive into an inbox of 4 that nobody reads: n - 4 of them push out an older one
    _until(lambda: sub.overflow - overflow0 >= n - 4, f"{n - 4} overflows")
    time.sleep(0.3)
    assert sub.overflow - overflow0 == n - 4
    newest = sub.latest()
    assert newest is not None and newest.stamp_ns == n - 1
    assert sub.latest() is None  # latest() discarded the older ones
    # drain keeps order, oldest first
    for i in range(3):
        pub.put(_state(stamp_ns=100 + i))
    got: list[SimState] = []
    _until(lambda: got.extend(sub.drain()) or len(got) >= 3, "3 messages")
    assert [g.stamp_ns for g in got] == [100, 101, 102]


def test_subscribe_raw_sees_every_key(net: Net) -> None:
    inbox = net.b.subscribe_raw("**")
    sub = net.b.subscribe("sim/state", SimState)
    pub = net.a.publisher("sim/state", SimState)
    _warm_up(pub, sub, _state)
    net.a.put_raw("anything/here", b"\x01\x02")

    def seen():
        while not inbox.empty():
            s = inbox.get_nowait()
            if s.key == key(net.ns, "anything/here"):
                return s
        return None
    s = _until(seen, "raw sample")
    assert s.payload == b"\x01\x02" and s.recv_ns > 0


def test_stamped_subscription_keeps_arrival_times(net: Net) -> None:
    """The sim applies each command from the first physics step due after its arrival
    (nodes/sim.py): the inbox keeps the monotonic arrival time with every message."""
    sub = net.b.subscribe("sim/state", SimState, maxsize=8, stamped=True)
    pub = net.a.publisher("sim/state", SimState, control=True)
    _warm_up(pub, sub, _state)
    before = time.monotonic_ns()
    for i in range(3):
        pub.put(_state(stamp_ns=200 + i))
    got: list[tuple[int, SimState]] = []
    _until(lambda: got.extend(sub.drain_stamped()) or len(got) >= 3, "3 stamped messages")
    after = time.monotonic_ns()
    assert [m.stamp_ns for _, m in got] == [200, 201, 202]
    times = [t for t, _ in got]
    assert before <= times[0] <= times[1] <= times[2] <= after


def test_raw_inbox_bounded_drops_oldest(net: Net) -> None:
    inbox = net.b.subscribe_raw("anything/*", maxsize=2)
    sub = net.b.subscribe("sim/state", SimState)
    _warm_up(net.a.publisher("sim/state", SimState), sub, _state)
    for i in range(5):
        net.a.put_raw("anything/here", bytes([i]))
    _until(lambda: inbox.overflow >= 3, "3 raw samples pushed out")
    assert [inbox.get_nowait().payload for _ in range(inbox.qsize())] == [b"\x03", b"\x04"]
    assert inbox.empty()


def test_liveliness(net: Net) -> None:
    with Bus(net.ns, "dave", connect=[net.endpoint]) as d:
        d.announce()
        _until(lambda: "dave" in net.b.alive(timeout=1.0), "dave's token")
        _until(lambda: "dave" in net.router.alive(timeout=1.0), "dave's token at the router")
    # closed: the token goes
    _until(lambda: "dave" not in net.b.alive(timeout=1.0), "dave's token to disappear")


def test_liveliness_two_nodes_and_close(net: Net) -> None:
    net.a.announce()
    net.b.announce()
    _until(lambda: {"alice", "bob"} <= net.router.alive(timeout=1.0), "both tokens")
    net.a.close()
    net.a.close()  # closing twice is harmless
    _until(lambda: net.router.alive(timeout=1.0) & {"alice", "bob"} == {"bob"}, "alice gone, bob left")


@pytest.mark.parametrize("kw", [
    {"connect": ["tcp/192.168.1.20:7447"]},
    {"connect": ["tcp/127.0.0.1:7447", "tcp/10.0.0.1:7447"]},
    {"listen": ["tcp/0.0.0.0:7447"]},
    {"listen": ["tcp/[::]:7447"]},
    {"connect": ["udp/8.8.8.8:7447"]},
    {"connect": ["tcp/example.com:7447"]},
], ids=["lan", "mixed", "any_v4", "any_v6", "udp_public", "hostname"])
def test_make_config_refuses_non_loopback(kw) -> None:
    mode = "router" if "listen" in kw else "client"
    with pytest.raises(RigError) as ei:
        make_config(mode, **kw)
    msg = str(ei.value)
    assert "\n" not in msg
    ep = (kw.get("listen") or kw.get("connect"))[-1]
    assert ep in msg and "loopback" in msg
    # allowed explicitly
    make_config(mode, allow_remote=True, **kw)


@pytest.mark.parametrize("ep", ["tcp/127.0.0.1:7447", "tcp/localhost:7447", "tcp/[::1]:7447",
                                "tcp/127.0.0.2:7447"])
def test_make_config_accepts_loopback(ep) -> None:
    conf = make_config("client", connect=[ep])
    assert conf is not None
    make_config("router", listen=[ep])


def test_make_config_refuses_hostname_that_only_looks_like_loopback() -> None:
    """`127.0.0.1.example.com` is a DNS name that can resolve anywhere; it is not loopback."""
    with pytest.raises(RigError):
        make_config("client", connect=["tcp/127.0.0.1.example.com:7447"])


def test_make_config_scouting_off() -> None:
    conf = make_config("client", connect=["tcp/127.0.0.1:7447"])
    text = str(conf)
    data = json.loads(conf.get_json("scouting/multicast/enabled"))
    assert data is False, text
    assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("listen/endpoints")) == []


def test_bus_refuses_remote_endpoint_before_opening() -> None:
    with pytest.raises(RigError):
        Bus("x", "n", connect=["tcp/10.1.2.3:7447"])


def test_bus_hop_floor_probe_receives_every_message() -> None:  # not realtime: no timing asserted
    """`rig bench rig`'s bus floor (rig/bench.bus_hop): a real publisher process, a router and
    this process's subscription; every message of the 2 s at 250 Hz after the first 10 % arrives
    (reliable, block), and the latencies are positive (same wall clock on both ends)."""
    from rig.bench import bus_hop

    r = bus_hop(duration_s=2.0, rate_hz=250.0)
    assert r["hop_n"] == 450, r  # 500 sent, the first 50 (10 %) left out as warm-up
    assert 0 < r["hop_p50_ms"] <= r["hop_p99_ms"], r


def test_pipeline_floors_replay_the_runs_bus_traffic_and_fc_inputs(tmp_path: Path) -> None:
    """`rig bench rig`'s CPU floor (rig/bench_floor.py): one bare process per node, each with
    the node's own publications (the run's messages, at its recorded rates) and subscriptions
    through a real router. Every role ends cleanly, each pipeline node's bus traffic costs some
    CPU, and the traffic is the run's (~1300 messages a second in all, 250 Hz states among
    them). How much CPU is not asserted: a benchmark's figure, not a test's."""
    from conftest import REPO_ROOT

    from rig.bench_floor import PIPELINE, _messages, fc_step_hot, pipeline_floor
    from rig.fly import fly
    from rig.profile import load_profile
    from rig.record import load_recording

    prof = load_profile(REPO_ROOT / "profiles" / "step_pid.yaml", ["duration_s=3"])
    run_dir = fly(prof, tmp_path / "run", "lockstep", analyze=False).run_dir
    _, rates = _messages(run_dir)
    assert 240 < rates["sim/state"] < 260 and 240 < rates["fc/actuators"] < 260, rates
    r = pipeline_floor(run_dir, duration_s=1.5, warm_s=1.5)
    assert set(r["floor_exit_codes"].values()) == {0}, r
    assert all(r["floor_cpu_percent_per_node"][n] > 0 for n in PIPELINE), r
    assert 1000 < r["floor_msgs_per_s"] < 1600, r
    # the fc core's step, hot, on the run's own inputs: every state once per repeat
    hot = fc_step_hot(run_dir, repeats=1)
    assert hot["fc_step_hot_n"] == len(load_recording(run_dir, topics=["sim/state"]).get("sim/state")), hot
    assert 0 < hot["fc_step_hot_p50_us"] <= hot["fc_step_hot_p99_us"], hot


def test_bench_replay_runs_and_reports_its_floors(tmp_path: Path) -> None:
    """`rig bench replay` end to end, short: a 3 s lockstep recording replayed over a real
    router in real time, then the machine and bus floors. Every replayed sim/state arrives
    (reliable, block); the report and its JSON carry the floors. Timing figures are not
    asserted (benchmarks, not tests: the machine is shared)."""
    from rig.bench import bench_replay

    r = bench_replay(out=tmp_path, duration_s=3.0, hop_s=2.0, jitter_n=400)  # 1 s of sleeps
    assert r["messages_received"] == r["messages_sent"] > 0, r
    assert r["hop_n"] > 0 and "sleep_late_p50_ms" in r, r
    assert (tmp_path / "bench_replay.json").is_file()


# -- a stalled recorder does not stall the others (rig/access.py drop_qos) -----------------
_STALLED_RECORDER = """
import sys, time
from rig.bus import Bus
bus = Bus("st", "recorder", connect=[sys.argv[1]], credentials=sys.argv[2],
          extra={"transport": {"link": {"tcp": {"so_rcvbuf": 16384}}}})
inbox = bus.subscribe_raw("**")
print("ready", flush=True)
while True:
    time.sleep(0.01)
    while not inbox.empty():
        inbox.get_nowait()
"""


@pytest.mark.realtime
@pytest.mark.parametrize("drop_to_recorder", [True, False], ids=["recorder_drops", "all_block"])
def test_stalled_recorder_and_the_control_path(drop_to_recorder: bool, tmp_path: Path) -> None:
    """A recorder process (the recorder's credentials and fixed zenoh id) is SIGSTOPped while a
    publisher streams 1 KB control messages at 500 Hz to an fc-like subscriber. Socket
    buffers are small here (16 KiB each side) so they fill within the stall. With the
    recorder's drop rule the subscriber's latency stays at its floor; with every link
    blocking (the old configuration) the router waits for the recorder and the control path
    stalls for up to rig.bus.BLOCK_CLOSE_US."""
    import os
    import signal
    import subprocess
    import sys

    from rig.access import RunSecrets, router_security

    secrets = RunSecrets.create(tmp_path / "secrets")
    sec = router_security("st", secrets)
    if not drop_to_recorder:
        del sec["qos"]
    sec["transport"]["link"]["tcp"] = {"so_sndbuf": 16384}
    ep = f"tcp/127.0.0.1:{free_port()}"
    with open_router("st", [ep], security=sec):
        rec = subprocess.Popen([sys.executable, "-c", _STALLED_RECORDER, ep, str(secrets.node_file("recorder"))],
                               stdout=subprocess.PIPE, cwd=Path(__file__).parent.parent)
        try:
            assert rec.stdout.readline().strip() == b"ready"
            with Bus("st", "sim", connect=[ep], credentials=str(secrets.node_file("sim"))) as sim, \
                    Bus("st", "fc", connect=[ep], credentials=str(secrets.node_file("fc"))) as fc:
                sub = fc.subscribe("sim/state", Heartbeat, maxsize=100_000)
                pub = sim.publisher("sim/state", Heartbeat, control=True)
                pad = "x" * 1000
                time.sleep(0.5)
                lat: list[tuple[float, bool]] = []

                def stream(seconds: float, stalled: bool) -> None:
                    t_end = time.monotonic() + seconds
                    while time.monotonic() < t_end:
                        pub.put(Heartbeat(node="sim", counter=0, pid=1, host=pad))
                        time.sleep(0.002)
                        now = time.time_ns()
                        lat.extend(((now - m.sent_ns) / 1e6, stalled) for m in sub.drain())
                stream(1.0, False)
                os.kill(rec.pid, signal.SIGSTOP)
                try:
                    stream(1.5, True)
                finally:
                    os.kill(rec.pid, signal.SIGCONT)
                stream(0.5, False)
        finally:
            rec.kill()
            rec.wait(timeout=10)
    before = [x for x, s in lat if not s]
    during = [x for x, s in lat if s]
    assert len(before) > 200 and during, (len(before), len(during))
    worst = max(during)
    if drop_to_recorder:
        # the floor: the same stream's worst latency outside the stall, plus 10 ms of VM jitter
        assert worst < max(before) + 10.0, (worst, max(before))
    else:
        assert worst > 100.0, f"the old configuration did not stall ({worst:.1f} ms): the test lost its point"
