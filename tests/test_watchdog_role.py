"""The watchdog knows a node by its authenticated role (the key the router let it put on,
rig/access.py), not by the name it writes in a heartbeat. A real `rig up` in real time: with
the companion's credentials, heartbeats naming "monitor" (on the only heartbeat key those
credentials may put on, and on the monitor's, which the router drops) do not hide a 2 s
SIGSTOP of the monitor: exit 3 naming it, as without the spoof (tests/test_supervision.py).
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest
from test_rig_up import _wait_running, start

from rig.bus import Bus
from rig.fuzz import endpoint_from_run_dir
from rig.messages import Heartbeat
from rig.watchdog import role_of_key


def test_role_of_key() -> None:
    assert role_of_key("rig/ab12/companion/heartbeat", "ab12") == "companion"
    assert role_of_key("rig/ab12/monitor_b/heartbeat", "ab12") == "monitor"
    assert role_of_key("rig/other/monitor/heartbeat", "ab12") == ""


@pytest.mark.realtime
@pytest.mark.integration
def test_spoofed_heartbeats_do_not_hide_a_stopped_monitor(tmp_path: Path, proc_reaper) -> None:
    run = start(proc_reaper, tmp_path, 30)
    _wait_running(run)
    d = run.run_dir()
    ns, ep = endpoint_from_run_dir(d)
    spoof = Bus(ns, "test_spoof", connect=[ep], credentials=str(d / "secrets" / "companion.json"))
    stop = threading.Event()
    sent = {"n": 0}

    def beat() -> None:
        pubs = [spoof.publisher("companion/heartbeat", Heartbeat),
                spoof.publisher("monitor/heartbeat", Heartbeat)]  # dropped by the router's ACL
        while not stop.is_set():
            for p in pubs:
                p.put(Heartbeat(node="monitor", counter=sent["n"], ticks=sent["n"] * 10, pid=os.getpid()))
            sent["n"] += 1
            time.sleep(0.05)

    t = threading.Thread(target=beat, daemon=True)
    try:
        t.start()
        time.sleep(1.0)
        mon = run.node_procs()["monitor"]
        os.killpg(mon.pid, signal.SIGSTOP)
        try:
            code = run.wait(20.0, "rig up to exit after the monitor's stop")
        finally:
            try:
                os.killpg(mon.pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
    finally:
        stop.set()
        t.join(2.0)
        spoof.close()
    assert sent["n"] > 20
    assert code == 3, (code, run.stderr[-2000:])
    assert "node monitor stalled: no progress for" in run.stderr, run.stderr[-2000:]
    s = json.loads((d / "summary.json").read_text())
    assert s["launch"]["failed_node"] == "monitor", s["launch"]


@pytest.mark.realtime
@pytest.mark.integration
def test_router_stall_is_named(tmp_path: Path, proc_reaper) -> None:
    """A 1 s SIGSTOP of `rig up` itself (the launcher hosts the Zenoh router): named as the
    router's stall in the journal and the recording, whatever the flight then does."""
    from rig.record import load_recording

    run = start(proc_reaper, tmp_path, 8)
    _wait_running(run)
    time.sleep(1.0)
    os.kill(run.tree.root.pid, signal.SIGSTOP)
    try:
        time.sleep(1.0)
    finally:
        os.kill(run.tree.root.pid, signal.SIGCONT)
    code = run.wait(40.0)
    d = run.run_dir()
    journal = (d / "logs" / "rig.log").read_text()
    assert "the launcher and its Zenoh router did not run for 1." in journal, journal
    events = [e for e in load_recording(d).get("rig/event") if e.kind == "router_stalled"]
    assert events and "did not run for 1." in events[0].detail, events
    # what followed (measured: the ESCs cut at their 0.5 s signal-loss timeout and the vehicle
    # fell, exit 1) is told after the stall, in the summary's events or the failure's reason
    if code == 3:
        assert "after the router stalled for 1." in run.stderr, run.stderr[-2000:]
    else:
        assert "rig: router_stalled the launcher and its Zenoh router did not run" in run.stdout
