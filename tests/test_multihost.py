"""Multi-host: the companion (and its own monitor) on a second "host" -- a network namespace
with its own address on a veth pair -- connected to the desktop's router over Zenoh TCP.

    desktop (this namespace)  10.200.0.1/30  rig up --except companion --listen tcp/10.200.0.1:P
    companion host (netns)    10.200.0.2/30  rig up --only companion --only monitor --connect tcp/10.200.0.1:P

The PID step runs; mid-run the link is cut (`ip link set down`) for 2.5 s: the fc enters its
failsafe (hold) and reports it; when the link comes back the companion's stream resumes,
offboard re-engages and both monitors keep sampling their own host's processes. Needs root
and iproute2; every namespace and veth made here is removed at teardown. The addresses exist
only inside these namespaces.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO_ROOT, wait_until

from rig.access import RunSecrets
from rig.bus import free_port
from rig.record import load_recording

pytestmark = [pytest.mark.integration, pytest.mark.realtime]

DESKTOP_IP, COMPANION_IP = "10.200.0.1", "10.200.0.2"


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


@pytest.fixture
def netns():
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 (ip netns)")
    tag = f"{os.getpid() % 100000}"
    ns, va, vb = f"rigB{tag}", f"rvA{tag}", f"rvB{tag}"
    try:
        _ip("netns", "add", ns)
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", vb, "netns", ns)
        _ip("addr", "add", f"{DESKTOP_IP}/30", "dev", va)
        _ip("link", "set", va, "up")
        _ip("-n", ns, "addr", "add", f"{COMPANION_IP}/30", "dev", vb)
        _ip("-n", ns, "link", "set", vb, "up")
        _ip("-n", ns, "link", "set", "lo", "up")
        yield ns, va, vb
    finally:
        _ip("link", "del", va, check=False)  # removes the peer too
        _ip("netns", "del", ns, check=False)


def test_companion_on_second_host_link_cut_and_back(netns, tmp_path: Path, proc_reaper) -> None:
    ns, va, vb = netns
    port = free_port()
    run_ns = f"mh{os.getpid()}"
    dur = 12.5  # the cut 1.5 s after the step at 2 s, 2.5 s down, then 6.5 s to re-engage
    common = ["profiles/step_pid.yaml", "--set", f"duration_s={dur}", "--set", "scenario.step_time_s=2.0",
              "--ns", run_ns, "--quiet", "--no-plots"]
    outa, outb = tmp_path / "a", tmp_path / "b"
    fa, fb = open(tmp_path / "a.txt", "wb"), open(tmp_path / "b.txt", "wb")
    # credentials both hosts share (rig/access.py), made beforehand as a user would
    secrets = RunSecrets.create(tmp_path / "secrets")
    desk = proc_reaper.popen([sys.executable, "-m", "rig.cli", "up", *common, "--except", "companion",
                              "--listen", f"tcp/{DESKTOP_IP}:{port}", "--out", str(outa)],
                             cwd=REPO_ROOT, stdout=fa, stderr=subprocess.STDOUT,
                             env=dict(os.environ, RIG_SECRETS=str(secrets.folder)))
    # the second host's monitor: monitor_b
    env = dict(os.environ, RIG_HOST_TAG="b", RIG_SECRETS=str(secrets.folder))
    comp = proc_reaper.popen(["ip", "netns", "exec", ns, sys.executable, "-m", "rig.cli", "up", *common,
                              "--only", "companion", "--only", "monitor",
                              "--connect", f"tcp/{DESKTOP_IP}:{port}", "--out", str(outb)],
                             cwd=REPO_ROOT, stdout=fb, stderr=subprocess.STDOUT, env=env)

    def started() -> bool:
        desk.snapshot(), comp.snapshot()
        logs = list(outa.glob("*/logs/sim.log"))
        return bool(logs) and "start:" in logs[0].read_text()
    assert wait_until(started, 60), (tmp_path / "a.txt").read_text()[-3000:]
    t_start = time.monotonic()
    time.sleep(3.5)  # through the step at 2 s
    _ip("-n", ns, "link", "set", vb, "down")
    time.sleep(2.5)
    _ip("-n", ns, "link", "set", vb, "up")
    for t in (desk, comp):
        deadline = time.monotonic() + 60
        while t.root.poll() is None and time.monotonic() < deadline:
            t.snapshot()
            time.sleep(0.2)
    a_out, b_out = (tmp_path / "a.txt").read_text(), (tmp_path / "b.txt").read_text()
    assert desk.root.returncode in (0, 1), a_out[-3000:]
    assert "Traceback" not in a_out + b_out, a_out[-2000:] + b_out[-2000:]
    d = next(outa.iterdir())
    rec = load_recording(d)
    # the companion ran on the other host: its heartbeat names the host's monitor tag
    status = rec.get("fc/status")
    ev = [(e.kind, e.stamp_ns / 1e9) for e in rec.get("fc/event")]
    fs = [t for k, t in ev if k == "failsafe_hold"]
    eng = [t for k, t in ev if k == "offboard_engaged"]
    assert fs, f"no failsafe when the link was cut: {ev}"
    assert any(t > fs[0] for t in eng), f"offboard did not re-engage after the link came back: {ev}"
    assert status[-1].offboard_active and not status[-1].failsafe
    # both hosts' monitors: the desktop's samples sim/fc/recorder, the companion host's the companion
    mon = {t for t in rec.topics if t.startswith("monitor/")}
    assert {"monitor/sim", "monitor/fc", "monitor/recorder", "monitor/companion"} <= mon, mon
    own = [t for t in mon if t == "monitor/monitor_b"]
    assert own, f"no stats of the companion host's monitor: {mon}"
    comp_stats = rec.get("monitor/companion")
    gap_end = max(b - a for a, b in zip(rec.log_times["monitor/companion"][:-1],
                                        rec.log_times["monitor/companion"][1:])) / 1e9
    assert 1.5 < gap_end < 10, f"monitor/companion should pause while the link is down ({gap_end:.1f} s)"
    assert comp_stats[-1].stamp_ns >= 0
    assert rec.log_times["monitor/companion"][-1] > rec.log_times["fc/status"][-1] - 2e9
    s = json.loads((d / "summary.json").read_text())
    assert s["fc"]["failsafe_seen"]
    del t_start
    # stable before the cut: the step was tracked at the hover altitude
    before = [x for x in rec.get("sim/state") if x.stamp_ns <= fs[0] * 1e9]
    assert all(abs(x.position[2] + 2.0) < 0.3 for x in before), "altitude lost before the cut"
    vn = [x.velocity[0] for x in before if x.stamp_ns > fs[0] * 1e9 - 1e9]
    assert vn and abs(sum(vn) / len(vn) - 1.0) < 0.3, "the step was not tracked before the cut"
    # no crash after it: a dead remote link blocks the router for at most
    # rig.bus.BLOCK_CLOSE_US before zenoh closes it, so fc/actuators keep flowing.
    lt = rec.log_times["fc/actuators"]
    stall_s = float((lt[1:] - lt[:-1]).max()) / 1e9
    assert stall_s < 0.5, f"fc/actuators stalled {stall_s:.2f} s at the router"
    assert all(abs(x.position[2] + 2.0) < 0.5 for x in rec.get("sim/state")), "altitude lost after the cut"
