"""Node faults under `rig up`: each node SIGKILLed mid-run, the failure policy, recovery.

- every node: a SIGKILL is detected within 1 s (launcher journal `logs/rig.log` vs the kill
  time) and reported: exit 3, the node, its log tail, the sim time; nothing survives;
- companion (default policy): the run ends only after the fc's offboard timeout, so the
  failsafe is in the record;
- companion with `supervise.continue_on_failure=[companion]`: the fc holds position for
  seconds (fc/status failsafe, altitude within 0.3 m, no crash), exit 3 at the end;
- companion with `supervise.restart=[companion]`: restarted, offboard re-engages (PX4's
  rules: a new setpoint stream), the run finishes normally;
- recorder: its `.part` is recovered into a valid indexed MCAP losing at most ~1 s.
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from test_rig_up import NODES, Run, _assert_no_survivors, _mcap_readable, _wait_running, start

from rig.record import load_recording

pytestmark = pytest.mark.integration

DETECT_S = 1.0


def _kill(run: Run, node: str) -> float:
    procs = run.node_procs()
    assert node in procs, run.tree.cmdlines
    p = procs[node]
    assert f"nodes.{node}" in " ".join(p.cmdline())
    t = time.time()
    p.send_signal(signal.SIGKILL)
    return t


def _journal(run_dir: Path) -> list[tuple[float, str]]:
    path = run_dir / "logs" / "rig.log"
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        t, _, rest = line.partition(" ")
        out.append((float(t), rest))
    return out


def _detected_at(run_dir: Path, node: str) -> float:
    hits = [t for t, line in _journal(run_dir) if line.startswith(f"failed node {node} ")]
    assert hits, f"launcher journal has no failure of {node}: {_journal(run_dir)}"
    return hits[0]


def _quat_tilt_deg(q: list[float]) -> float:
    w, x, y, z = q
    # angle between body z and world z: cos = 1 - 2 (x^2 + y^2)
    return float(np.degrees(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1, 1))))


@pytest.mark.realtime
@pytest.mark.parametrize("node", NODES)
def test_sigkill_each_node_detected_and_reported(node: str, tmp_path: Path, proc_reaper) -> None:
    run = start(proc_reaper, tmp_path, 40)
    _wait_running(run)
    time.sleep(1.5)
    t_kill = _kill(run, node)
    code = run.wait(30.0, f"rig up to exit after its {node} was SIGKILLed")
    assert code == 3, (code, run.stderr)
    d = run.run_dir()
    detected = _detected_at(d, node)
    assert 0 <= detected - t_kill < DETECT_S, f"{node}: detected {detected - t_kill:.3f} s after the kill"
    err = run.stderr
    assert "Traceback" not in err, err
    assert f"node {node} killed by signal 9 at sim t=" in err, err
    assert "last lines of" in err and f"{node}.log" in err and f"{node} started" in err, err
    s = json.loads((d / "summary.json").read_text())
    assert s["launch"]["failed_node"] == node and s["launch"]["exit_code"] == 3
    assert s["launch"]["failed_at_s"] is not None and s["launch"]["failed_at_s"] > 0.5
    assert (d / "run.mcap").is_file() and not list(d.glob("*.part")) and not list(d.glob("*.tmp"))
    _mcap_readable(d / "run.mcap")
    rec = load_recording(d)
    if node == "recorder":
        # recovered from the .part: at most the last unflushed second (+ scheduling) is lost
        last = max(int(t[-1]) for t in rec.log_times.values()) / 1e9
        assert t_kill - last < 1.6, f"recovered recording ends {t_kill - last:.2f} s before the kill"
        assert any(line.startswith("recovered ") for _, line in _journal(d)), _journal(d)
    else:
        fails = [e for e in rec.get("rig/event") if e.kind == "node_failed"]
        assert fails and node in fails[0].detail, [e.detail for e in rec.get("rig/event")]
    if node == "companion":
        # default policy: the run lasted past the offboard timeout, so the failsafe is recorded
        assert any(st.failsafe for st in rec.get("fc/status")), "fc failsafe not recorded"
        assert any(e.kind == "failsafe_hold" for e in rec.get("fc/event"))
    _assert_no_survivors(run)


@pytest.mark.realtime
def test_companion_death_fc_holds_position(tmp_path: Path, proc_reaper) -> None:
    """on_failure: continue -- the fc holds position for seconds after the companion dies."""
    run = start(proc_reaper, tmp_path, 9, "--set", "supervise.continue_on_failure=[companion]",
                "--set", "scenario.step_time_s=1.0")
    _wait_running(run)
    time.sleep(2.0)  # after the North step at 1 s: the vehicle is moving
    _kill(run, "companion")
    code = run.wait(60.0, "rig up to finish the run")
    assert code == 3, (code, run.stderr)
    assert "run continued" in run.stderr, run.stderr
    d = run.run_dir()
    s = json.loads((d / "summary.json").read_text())
    assert s["sim_time_s"] == pytest.approx(9.0, abs=0.1), "the run did not go on to the end"
    rec = load_recording(d)
    kill_ns = next(e.stamp_ns for e in rec.get("rig/event") if e.kind == "node_failed")
    status = [st for st in rec.get("fc/status") if st.stamp_ns > kill_ns]
    fs = [st for st in status if st.failsafe]
    assert fs, "no failsafe after the companion died"
    t_fs = fs[0].stamp_ns
    assert (t_fs - kill_ns) / 1e9 < 1.6, "failsafe later than the offboard timeout (+ slack)"
    assert all(st.failsafe and st.nav_state == "failsafe_hold" for st in status if st.stamp_ns >= t_fs)
    held_s = (status[-1].stamp_ns - t_fs) / 1e9
    assert held_s >= 4.0, f"held for only {held_s:.1f} s"
    states = [x for x in rec.get("sim/state") if x.stamp_ns >= t_fs]
    z = np.array([x.position[2] for x in states])
    alt0 = -states[0].position[2]
    assert np.max(np.abs(-z - alt0)) < 0.3, f"altitude moved {np.max(np.abs(-z - alt0)):.2f} m"
    assert min(-z) > 0.2 + 1.0 and max(_quat_tilt_deg(x.q) for x in states) < 30, "crash"
    vn = np.array([x.velocity[0] for x in states[-250:]])
    assert np.max(np.abs(vn)) < 0.3, "not holding: still moving North at the end"
    _assert_no_survivors(run)


@pytest.mark.realtime
def test_companion_restart_on_failure_reengages_offboard(tmp_path: Path, proc_reaper) -> None:
    run = start(proc_reaper, tmp_path, 10, "--set", "supervise.restart=[companion]")
    _wait_running(run)
    time.sleep(2.0)
    t_kill = _kill(run, "companion")
    code = run.wait(60.0, "rig up to finish the run")
    assert code in (0, 1), (code, run.stderr)  # a restarted node is not a failed run
    d = run.run_dir()
    assert _detected_at(d, "companion") - t_kill < DETECT_S
    assert any(line.startswith("restarted companion") for _, line in _journal(d)), _journal(d)
    logs = (d / "logs" / "companion.log").read_text()
    assert logs.count("companion started") == 2, "restarted companion should append to its log"
    rec = load_recording(d)
    kill_ns = next(e.stamp_ns for e in rec.get("rig/event") if e.kind == "node_failed")
    engaged = [e for e in rec.get("fc/event") if e.kind == "offboard_engaged"]
    failsafes = [e for e in rec.get("fc/event") if e.kind == "failsafe_hold"]
    if failsafes:  # the restart took longer than the offboard timeout: PX4 re-engages on a new stream
        assert engaged[-1].stamp_ns > failsafes[-1].stamp_ns, [(e.kind, e.stamp_ns) for e in engaged + failsafes]
    last = rec.get("fc/status")[-1]
    assert last.offboard_active and not last.failsafe, last
    # the restarted companion's setpoints start again at seq 0 and are in the record
    sp = rec.get("fc/setpoint")
    assert any(b.seq < a.seq for a, b in zip(sp, sp[1:])), "no seq restart on fc/setpoint"
    assert max(x.stamp_ns for x in rec.get("companion/stats")) > kill_ns + 3e9
    _assert_no_survivors(run)


# -- bad input on the bus ------------------------------------------------------------------
FUZZ_N = 10_000
FUZZ_RATE = 1100.0
FUZZ_S = 11  # the 10,000 messages at 1100/s take ~9 s of it
# keys whose subscribers gate their input today (sim, recorder, monitor, rig up)
GATED_KEYS = ("fc/actuators", "ctl", *(f"{n}/heartbeat" for n in NODES),
              *(f"monitor/{n}" for n in NODES), "monitor/host")
# keys read by the fc / companion: they accept a well-formed message with a stale, replayed
# or implausible seq (see the report: nodes/fc.py, nodes/companion.py need a SeqGate)
UNGATED_KEYS = ("sim/state", "sim/payload", "fc/setpoint", "fc/odometry")


def _fuzzed_run(reaper, tmp: Path, keys: tuple[str, ...] | None):
    import subprocess
    import sys

    from conftest import REPO_ROOT

    run = start(reaper, tmp, FUZZ_S, "--set", "scenario.step_time_s=2.0")
    _wait_running(run)
    fuzz = None
    if keys is not None:
        out = tmp / "fuzz.json"
        fuzz = reaper.popen([sys.executable, "-m", "rig.fuzz", "--run-dir", str(run.run_dir()),
                             "-n", str(FUZZ_N), "--rate", str(FUZZ_RATE), "--seed", "7",
                             "--keys", ",".join(keys), "--json", str(out)], cwd=REPO_ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    code = run.wait(90.0)
    res = None
    if fuzz is not None:
        assert fuzz.root.wait(timeout=30) == 0, fuzz.root.stderr.read().decode()[-2000:]
        res = json.loads((tmp / "fuzz.json").read_text())
    return run, code, res


def _check_fuzzed(run: Run, code: int, res: dict, keys: tuple[str, ...]) -> dict:
    assert res["sent"] >= FUZZ_N and set(res["by_key"]) == set(keys), res
    assert code in (0, 1), (code, run.stderr[-3000:])  # no node exited
    d = run.run_dir()
    s = json.loads((d / "summary.json").read_text())
    assert s["launch"]["failed_node"] is None
    for n in NODES:
        text = (d / "logs" / f"{n}.log").read_text(errors="replace")
        assert "Traceback" not in text and f"{n} stopped" in text, (n, text[-2000:])
    # the analysis sees only the real streams: no replayed (duplicate or backwards) and no
    # forged (2^40 ahead) seq in any channel, nothing undecodable. Seq gaps are allowed here:
    # the router drops toward the recorder when it falls behind (rig/access.py: the recorder is
    # off the control path), and a flood of ~110 MB (mostly 80 KiB oversize payloads) in 9 s can make it fall
    # behind on a loaded machine (measured: 5 of ~20,000 genuine messages, in a suite run beside
    # two benchmarks; none in the quiet CI runs); a drop
    # is exactly a gap, which is what the recording reports. Zero gaps under normal load is
    # asserted by the runs without a flood (tests/test_bus.py, tests/test_ci_stability.py).
    bad_seq = {t: (m["resets"], m["duplicates"]) for t, m in s["topics"].items()
               if m["resets"] or m["duplicates"]}
    assert bad_seq == {}, bad_seq
    assert all(m["gaps"] < 2 ** 40 for m in s["topics"].values()), s["topics"]
    assert s["undecodable"] == {}
    # dropped messages are counted per key and reported (events in the summary)
    from rig.fuzz import bad_input_from_events
    from rig.messages import Event

    reports = bad_input_from_events([Event(node=e["node"], kind=e["kind"], detail=e["detail"])
                                     for e in s["events"]])
    reported = {key for node in reports.values() for key in node}
    node_keys = {k for k in keys if k in ("fc/actuators", "sim/state", "sim/payload", "fc/setpoint",
                                          "fc/odometry")}
    assert node_keys <= reported, (node_keys - reported, reports)
    q = json.loads(s["metadata"]["bad_input"]["recorder"])
    assert sum(sum(r.values()) for r in q.values()) >= 0.9 * FUZZ_N, q
    assert set(keys) <= set(q), set(keys) - set(q)
    return s


def _assert_flew_the_step(s: dict) -> None:
    """The fuzzed rig flew its step: no crash (tilt, altitude, data gaps) and the velocity rose
    to the reference. What real time alone shows. How well the rig flies (rise, overshoot,
    swing) is not compared between two real-time runs here: that spread is this machine's
    timing, and control quality is asserted in lockstep (tests/test_ci_stability.py,
    tests/test_mpc_closed_loop.py). That the fuzz reached nothing is asserted directly: every
    bad message counted and dropped, every recorded motor command in range."""
    crash = [r for r in s["verdict_reasons"] if not r.startswith("no crash")  # the all-clear line
             and ("tilt" in r or "altitude" in r or "gap" in r)]
    assert not crash, s["verdict_reasons"]
    assert s["step"]["rise_time_s"] is not None, s["step"]


@pytest.mark.realtime
def test_bus_fuzz_every_subscribed_key(tmp_path: Path, proc_reaper) -> None:
    """>= 10,000 bad messages over every subscribed key, in one flight: those whose subscriber
    gates input (the sim, recorder, monitor, rig up) and those the fc and companion read. No
    node exits, the step is flown, nothing invalid reaches the plant."""
    keys = GATED_KEYS + UNGATED_KEYS
    run, code, res = _fuzzed_run(proc_reaper, tmp_path, keys)
    s = _check_fuzzed(run, code, res, keys)
    _assert_flew_the_step(s)
    # the sim dropped every bad actuator command: by reason
    sim = json.loads([e for e in s["events"] if e["node"] == "sim" and e["kind"] == "bad_input"][-1]["detail"])
    act = sim["fc/actuators"]
    # replays and forged seqs are stopped by the bus's seq check (stale_seq, seq_implausible)
    # before the sim's own gate (range, stale, future) sees them; either way they are counted
    assert act.get("malformed", 0) > 0, act
    assert act.get("stale_seq", 0) + act.get("stale", 0) > 0, act
    assert act.get("seq_implausible", 0) + act.get("future", 0) + act.get("range", 0) > 0, act
    # the fuzz did not move the vehicle: actuator commands in the record are all in [0, 1]
    rec = load_recording(run.run_dir())
    u = np.array([a.control for a in rec.get("fc/actuators")])
    assert ((u >= 0) & (u <= 1)).all()
    _assert_no_survivors(run)


# -- bad input at the edges: corrupt / truncated files -------------------------------------
def _no_leftovers(d: Path, before: set[Path]) -> None:
    new = {p for p in d.rglob("*") if p not in before}
    assert not [p for p in new if p.suffix in (".tmp", ".part") or p.name.endswith(".mcap.tmp")], new


@pytest.fixture(scope="module")
def good_mcap(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """A real recording to damage: a 2 s lockstep step_pid flight."""
    from conftest import REPO_ROOT

    from rig.fly import fly
    from rig.profile import load_profile

    prof = load_profile(REPO_ROOT / "profiles" / "step_pid.yaml", ["duration_s=2"])
    return fly(prof, tmp_path_factory.mktemp("good") / "run", "lockstep", analyze=False).mcap.read_bytes()


@pytest.mark.parametrize("damage", ["garbage", "truncated_half", "magic_only", "empty", "zeros_after_magic"])
def test_edges_corrupt_mcap_analyze_recover_identify(damage: str, cli, tmp_path: Path, good_mcap: bytes) -> None:
    good = good_mcap
    data = {"garbage": b"not an mcap at all" * 100, "truncated_half": good[: len(good) // 2],
            "magic_only": b"\x89MCAP0\r\n", "empty": b"",
            "zeros_after_magic": b"\x89MCAP0\r\n" + b"\x00" * 4096}[damage]
    f = tmp_path / "run.mcap"
    f.write_bytes(data)
    before = set(tmp_path.rglob("*"))
    for args in (["analyze", f], ["identify", f, "-o", tmp_path / "m.npz", "--no-plot"]):
        r = cli(args, timeout=60)
        assert r.returncode != 0, (args, r.stdout)
        assert "Traceback" not in r.stderr, (args, r.stderr)
        lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:"), (args, r.stderr)
    assert not (tmp_path / "m.npz").exists() and not (tmp_path / "summary.json").exists()
    r = cli(["recover", f, "-o", tmp_path / "out.mcap"], timeout=60)
    assert "Traceback" not in r.stderr, r.stderr
    if r.returncode != 0:
        assert r.stderr.strip().startswith("error:") and len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "out.mcap").exists()
    else:  # a recoverable prefix: the output is a valid MCAP
        _mcap_readable_or_empty(tmp_path / "out.mcap")
    _no_leftovers(tmp_path, before)


def _mcap_readable_or_empty(path: Path) -> None:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_summary() is not None
        sum(1 for _ in reader.iter_messages())


@pytest.mark.parametrize("text", ["{", "name: [unclosed", "\x00\x01\x02", "nodes: 5", "duration_s: .nan"])
def test_edges_corrupt_profile(text: str, cli, tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    r = cli(["up", f, "--out", out, "--quiet"], timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("error:"), r.stderr
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_edges_corrupt_model_file(damage: str, cli, tmp_path: Path) -> None:
    models = sorted((Path(__file__).parent.parent / "models").glob("*.npz"))
    if not models:
        pytest.skip("no model file in models/")
    m = tmp_path / "model.npz"
    raw = models[0].read_bytes()
    m.write_bytes(b"garbage" * 100 if damage == "garbage" else raw[: len(raw) // 2])
    out = tmp_path / "out"
    r = cli(["up", "profiles/step_mpc.yaml", "--set", f"nodes.companion.mpc.model={m}", "--out", out,
             "--quiet", "--set", "duration_s=2"], timeout=90)
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    err = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert len(err) == 1 and err[0].startswith("error:") and "model" in err[0].lower(), r.stderr
    assert not out.exists() or not any(out.iterdir()), list(out.rglob("*"))
