"""Supervision beyond "is the process alive": stalls, the ESC's signal loss, SIGTERM, and the
launcher's own death.

What must happen (docs/faults.md names these tests):

- SIGSTOP of any node for 0.5 s (below the watchdog's 1 s limit): ridden through. No
  `node_stalled`, no `node_failed`, no fc failsafe (0.5 s < COM_OF_LOSS_T 1 s), every node
  alive afterwards, the vehicle in the air. For the fc the sim's ESCs hold the last command
  (the run sets `nodes.sim.esc_timeout_s=1.0`: with AM32's 0.5 s a 0.5 s fc stall sits
  exactly on the cut, decided by a millisecond of scheduling; the cut itself is asserted in
  the 2 s case). The run is then ended with SIGTERM: exit 143, "stopped by the user", a
  finished recording, a summary with verdict "stopped" and no "unstable".
- SIGSTOP of a node for 2 s: a stall. `node_stalled` naming it in the recording (rig/event;
  for the recorder itself only in the journal and summary.json: the bus drops what a stopped
  recorder cannot take, so that it never stalls control) and in the journal within the limit
  + 0.5 s of the stop, exit 3 naming it (expect: any), nothing left running. fc: the ESCs cut first
  (esc_cut at ~0.5 s, before the stall event). companion: as for its death, the run lingers
  past the fc's offboard timeout so the failsafe is recorded.
- SIGKILL of `rig up` itself: every node gets SIGTERM from the kernel (PR_SET_PDEATHSIG) and
  is gone within seconds; no orphan.

The pure parts (Watchdog, Esc) are tested in-process first.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import wait_until
from test_rig_up import Run, _assert_no_survivors, _mcap_readable, _wait_running, start

from rig.analysis.verdict import verdict_matches
from rig.physics.esc import Esc
from rig.record import load_recording
from rig.watchdog import RECORDER_LIMIT_S, STALL_LIMIT_S, Watchdog

SHORT_S, LONG_S = 0.5, 2.0
DETECT_SLACK_S = 0.5  # heartbeat period 0.2 s + the launcher's 50 ms loop + scheduling


# -- the pure parts ---------------------------------------------------------------------
def test_watchdog_flags_only_a_node_without_progress() -> None:
    dog = Watchdog({"fc": 1.0, "sim": 1.0}, now=0.0)
    t = 0.0
    for k in range(30):  # 3 s: sim beats every 0.1 s, fc stops at t = 1 s
        t = k * 0.1
        dog.beat("sim", k, t)
        if t < 1.0:
            dog.beat("fc", k, t)
        stalled = dog.check(t)
        if stalled:
            break
    assert stalled == [("fc", pytest.approx(1.1, abs=1e-9))] and t == pytest.approx(2.0)
    assert dog.check(t + 0.1) == []  # flagged once


def _first_flag(dog: Watchdog, t0: float, t1: float) -> tuple[float, list[str]] | None:
    """Check every 50 ms from t0 to t1 (as the launcher does); the first flag."""
    for k in range(round((t1 - t0) / 0.05) + 1):
        t = t0 + 0.05 * k
        names = [n for n, _ in dog.check(t)]
        if names:
            return t, names
    return None


def test_watchdog_does_not_blame_a_node_for_its_own_stall() -> None:
    dog = Watchdog({"fc": 1.0}, now=0.0)
    dog.beat("fc", 1, 0.0)
    assert dog.check(0.05) == []
    assert dog.check(2.0) == []  # we were not scheduled for 1.95 s: start again
    flag = _first_flag(dog, 2.05, 4.0)
    assert flag is not None and flag[1] == ["fc"] and flag[0] == pytest.approx(3.05)


def test_watchdog_restarted_node_waits_for_its_first_beat() -> None:
    dog = Watchdog({"companion": 1.0}, now=0.0)
    dog.restarted("companion")
    assert _first_flag(dog, 0.05, 4.0) is None
    dog.beat("companion", 0, 4.0)
    flag = _first_flag(dog, 4.05, 6.0)
    assert flag is not None and flag[1] == ["companion"] and flag[0] == pytest.approx(5.05)


def test_esc_holds_for_its_timeout_then_cuts_until_zero_throttle() -> None:
    events: list[str] = []
    esc = Esc(timeout_s=0.5, step_s=0.001, on_event=lambda kind, _d: events.append(kind))
    hover = np.full(4, 0.6)
    out = [esc.update(hover, token=k, late_s=0.0).copy() for k in range(100)]  # 100 commands
    out += [esc.update(hover, token=99, late_s=0.0).copy() for _ in range(1000)]  # silence
    first_off = next(i for i, u in enumerate(out) if not u.any())
    assert first_off == 100 + 500  # held for exactly 0.5 s of steps, cut on the next
    assert events == ["esc_cut"] and not esc.armed
    # the fc resumes with flight thrust: the ESC stays off (AM32 arms only on zero throttle)
    assert not any(esc.update(hover, token=1000 + k).any() for k in range(500))
    for k in range(25):
        esc.update(np.zeros(4), token=2000 + k)
    assert esc.armed and events == ["esc_cut", "esc_armed"]
    assert np.array_equal(esc.update(hover, token=3000), hover)


def test_esc_does_not_count_the_sims_own_catch_up() -> None:
    esc = Esc(timeout_s=0.5, step_s=0.001)
    esc.update(np.full(4, 0.6), token=1)
    for _ in range(2000):  # 2 s of steps the sim ran late (its own stall): not the fc's silence
        assert esc.update(np.full(4, 0.6), token=1, late_s=0.3).any()
    assert esc.armed


# -- real runs --------------------------------------------------------------------------
def _stop(run: Run, node: str, seconds: float) -> float:
    """SIGSTOP the node's process group for `seconds`, then SIGCONT; the stop's wall time."""
    p = run.node_procs()[node]
    t = time.time()
    os.killpg(p.pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        try:
            os.killpg(p.pid, signal.SIGCONT)
        except ProcessLookupError:
            pass  # already stopped for good: the launcher resumed it with its SIGTERM
    return t


def _journal(run_dir: Path) -> list[tuple[float, str]]:
    path = run_dir / "logs" / "rig.log"
    lines = path.read_text().splitlines() if path.is_file() else []
    return [(float(t), rest) for t, _, rest in (ln.partition(" ") for ln in lines)]


def _events(rec, kind: str) -> list:
    return [e for topic, msgs in rec.topics.items() if topic.endswith("/event") for e in msgs
            if e.kind == kind]


@pytest.mark.realtime
@pytest.mark.integration
def test_short_stops_ridden_through_then_sigterm_is_a_clean_stop(tmp_path: Path, proc_reaper) -> None:
    """Each node stopped for 0.5 s in turn is ridden through, then SIGTERM is a clean stop.

    A stall is ridden through only when the rig gets the CPU it needs to catch up (the
    real-time stage runs this with no other test beside it). Beside two busy test workers it
    failed once in five runs: after the sim's own
    0.5 s stop it ran its missed physics back to back (it keeps pace with the wall clock), and
    the fc, sharing the cores, then answered each state 20-30 ms late for 0.3 s (measured from
    the recording: actuator log time against its state's). PX4's attitude loop does not take
    that much delay, so the vehicle tipped over and fell. On an idle machine the fc is back
    within a few ms. The ESCs get 1 s here (AM32's is 0.5 s, rig/physics/esc.py) to show
    that every node itself recovers from its own 0.5 s stop."""
    run = start(proc_reaper, tmp_path, 30, "--set", "nodes.sim.esc_timeout_s=1.0")
    _wait_running(run)
    time.sleep(1.0)
    order = ("monitor", "recorder", "companion", "sim", "fc")
    stops = {}
    for node in order:
        stops[node] = _stop(run, node, SHORT_S)
        time.sleep(0.4)
        assert run.tree.root.poll() is None, f"rig up ended after a {SHORT_S} s stop of {node}:\n{run.stderr}"
    assert set(run.node_procs()) == set(order), run.tree.cmdlines
    os.kill(run.tree.root.pid, signal.SIGTERM)
    code = run.wait(30.0, "rig up to exit after SIGTERM")
    assert code == 143, (code, run.stderr)  # 128 + SIGTERM: stopped by the user
    assert "Traceback" not in run.stderr + run.stdout
    assert "stopped by the user (SIGTERM)" in run.stderr, run.stderr
    d = run.run_dir()
    s = json.loads((d / "summary.json").read_text())
    assert s["verdict"] == "stopped" and "stopped by the user" in s["verdict_reasons"][0]
    assert "UNSTABLE" not in run.stdout and "verdict STOPPED" in run.stdout, run.stdout
    assert s["launch"]["exit_code"] == 143 and s["launch"]["failed_node"] is None
    _mcap_readable(d / "run.mcap")
    rec = load_recording(d)
    for kind in ("node_stalled", "node_failed", "failsafe_hold", "esc_cut"):
        evs = _events(rec, kind)  # wall time of each event against the stops, if it fails
        assert not evs, (kind, [(e.node, e.detail, {n: round(e.sent_ns / 1e9 - t, 2)
                                                    for n, t in stops.items()}) for e in evs])
    assert not any(st.failsafe for st in rec.get("fc/status"))
    alt = -np.array([m.position[2] for m in rec.get("sim/state")])
    assert alt.min() > 1.0, f"the vehicle came down to {alt.min():.2f} m"
    _assert_no_survivors(run)


@pytest.mark.realtime
@pytest.mark.integration
@pytest.mark.parametrize("node", ["sim", "fc", "companion", "monitor", "recorder"])
def test_long_stop_is_a_stall_exit_3_naming_the_node(node: str, tmp_path: Path, proc_reaper) -> None:
    run = start(proc_reaper, tmp_path, 30)
    _wait_running(run)
    time.sleep(0.5)
    # the recorder's limit is the Zenoh lease (rig/watchdog.py): a 2 s stop of it is ridden
    # through with its gaps counted (tests/test_hijack.py), so its stall needs a longer stop
    limit = RECORDER_LIMIT_S if node == "recorder" else STALL_LIMIT_S
    stop_s = limit + 1.0 if node == "recorder" else LONG_S
    t_stop = _stop(run, node, stop_s)
    code = run.wait(30.0, f"rig up to exit after a {stop_s} s stop of {node}")
    assert code == 3, (code, run.stderr)
    assert "Traceback" not in run.stderr
    assert f"node {node} stalled: no progress for" in run.stderr, run.stderr
    d = run.run_dir()
    hits = [t for t, line in _journal(d) if line.startswith(f"node {node} stalled")]
    assert hits, _journal(d)
    # progress is seen at heartbeats (every 0.2 s), counted where a node calls beat(): the sim
    # on its 10 Hz clock, so its last counted tick came up to 0.2 + 0.1 s before the stop
    # (measured 0.737 s after a sim stop, against a 1.0 s limit)
    assert limit - 0.3 - 0.05 <= hits[0] - t_stop < limit + DETECT_SLACK_S, hits[0] - t_stop
    s = json.loads((d / "summary.json").read_text())
    assert s["launch"]["failed_node"] == node and s["launch"]["exit_code"] == 3
    assert s["expected_verdict"] == "any"  # exit 3 whatever `expect` says
    _mcap_readable(d / "run.mcap")
    rec = load_recording(d)
    assert any(f"node {node} stalled" in f for f in s["launch"]["failures"]), s["launch"]
    stalls = _events(rec, "node_stalled")
    if node == "recorder":  # stopped, it cannot take the event: the bus drops what a stalled
        return _assert_no_survivors(run)  # recorder cannot take (it must not stall control)
    assert stalls and f"node {node} stalled" in stalls[0].detail, [e.detail for e in rec.get("rig/event")]
    if node == "fc":  # the ESCs cut at their 0.5 s timeout, before the watchdog's 1 s
        cuts = _events(rec, "esc_cut")
        assert cuts and cuts[0].stamp_ns < stalls[0].stamp_ns, [e.detail for e in cuts]
    if node == "companion":  # the run lingered past the offboard timeout: failsafe recorded
        assert any(st.failsafe for st in rec.get("fc/status")), "fc failsafe not recorded"
    _assert_no_survivors(run)


@pytest.mark.realtime
@pytest.mark.integration
def test_launcher_sigkill_leaves_no_orphan(tmp_path: Path, proc_reaper) -> None:
    run = start(proc_reaper, tmp_path, 30)
    _wait_running(run)
    nodes = run.node_procs()
    assert len(nodes) == 5, run.tree.cmdlines
    os.kill(run.tree.root.pid, signal.SIGKILL)
    run.tree.root.wait(timeout=10)

    def gone() -> bool:
        return not any(p.is_running() and p.status() != "zombie" for p in nodes.values())

    assert wait_until(gone, 15.0, 0.1), {n: p.pid for n, p in nodes.items() if p.is_running()}
    # the recorder stopped on its SIGTERM and finished its file (no launcher to recover it)
    d = run.run_dir()
    assert (d / "run.mcap").is_file(), sorted(p.name for p in d.iterdir())
    assert not (d / "secrets").exists(), "the run's credentials outlived it"  # the survivors remove them


def test_a_crash_never_meets_expect_any() -> None:
    assert verdict_matches("unstable", "any") and verdict_matches("marginal", "any")
    assert not verdict_matches("unstable", "any", crashed=True)
    assert verdict_matches("unstable", "unstable", crashed=True)  # a point meant to fail
    assert verdict_matches("unstable", "not_stable", crashed=True)
