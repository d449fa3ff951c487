"""Nobody flies the vehicle but its own nodes, and a stalled recorder does not stall control
(docs/security.md). Real `rig up` runs in real time.

- hijack: while the PID profile hovers, a client with the run's *monitor* credentials (an
  authenticated node of the wrong role) streams in-range "descend at 3 m/s" setpoints with a
  seq far ahead of the companion's; a plain zenoh client without credentials, and one with a
  wrong password, try the same. None of it reaches the fc: the router refuses the sessions
  and the puts, the altitude holds, and no forged setpoint is in the recording.
- forged seq: a client holding the *companion's* credentials puts 5 setpoints with seq +
  999,000; the genuine companion keeps control (the fc drops none of its setpoints as stale,
  and the recording has its stream going on).
- stalled recorder: SIGSTOP of the recorder for 2 s. The sim's and fc's periods and the
  state -> actuator latency seen by an independent observer stay what they are in the rest of
  the run, and the recording's seq gaps per topic are exactly the messages it did not write.
"""

from __future__ import annotations

import json
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from test_rig_up import _assert_no_survivors, _wait_running, start

from rig.bus import Bus, make_config
from rig.fuzz import endpoint_from_run_dir
from rig.messages import ActuatorMotors, SimState, TrajectorySetpoint
from rig.record import load_recording

HOVER_Z = -2.0


def _client(run_dir: Path, role: str) -> Bus:
    ns, ep = endpoint_from_run_dir(run_dir)
    return Bus(ns, f"test_{role}", connect=[ep], credentials=str(run_dir / "secrets" / f"{role}.json"))


@pytest.mark.realtime
def test_hijack_refused_and_forged_seq_does_not_take_control(tmp_path: Path, proc_reaper) -> None:
    import zenoh

    run = start(proc_reaper, tmp_path, 6)
    _wait_running(run)
    d = run.run_dir()
    _, ep = endpoint_from_run_dir(d)
    # the secrets: 0600 files in a 0700 folder; a node has the path in its environment and the
    # password nowhere on its command line
    assert (d / "secrets").stat().st_mode & 0o777 == 0o700
    passwords = [line.split(":", 1)[1] for line in (d / "secrets" / "router.txt").read_text().split()]
    for name, p in run.node_procs().items():
        path = Path(p.environ()["RIG_ZENOH_CREDENTIALS"])
        assert path.parent == d / "secrets" and path.stat().st_mode & 0o777 == 0o600, (name, path)
        assert not any(pw in " ".join(p.cmdline()) for pw in passwords), name
    # a foreign client: no credentials, or a guessed password
    wrong = tmp_path / "guess.json"
    wrong.write_text(json.dumps({"transport": {"auth": {"usrpwd": {"user": "companion",
                                                                   "password": "hunter2"}}}}))
    for creds in ("", str(wrong)):
        conf = make_config("client", connect=[ep], credentials=creds)
        conf.insert_json5("connect/timeout_ms", "1000")
        with pytest.raises(zenoh.ZError):
            zenoh.open(conf).close()
    # the hijack: authenticated as the monitor, descend at 3 m/s, seq far ahead, 50 Hz for 2 s
    t_hijack = time.time_ns()
    with _client(d, "monitor") as evil:
        pub = evil.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        pub.seq = 10_000
        for _ in range(100):
            pub.put(TrajectorySetpoint(velocity=[0.0, 0.0, 3.0]))
            time.sleep(0.02)
    # the forged seq: the companion's own credentials, 5 setpoints 999,000 ahead
    with _client(d, "companion") as thief:
        probe = thief.subscribe("fc/setpoint", TrajectorySetpoint, maxsize=1000)
        first = probe.wait(2.0)
        assert first is not None, "the companion's setpoints are not on the bus"
        last = max(m.seq for m in [first, *probe.drain()])
        forged = thief.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        forged.seq = last + 999_000
        t_forged = time.time_ns()
        for _ in range(5):
            forged.put(TrajectorySetpoint(velocity=[0.0, 0.0, 0.0]))
            time.sleep(0.02)
    code = run.wait(60.0)
    assert code in (0, 1), run.stderr[-3000:]
    rec = load_recording(d)
    sp = rec.get("fc/setpoint")
    assert not [m for m in sp if m.velocity[2] == 3.0], "a hijacker's setpoint reached the bus"
    z = [s.position[2] for s in rec.get("sim/state") if s.sent_ns > t_hijack]
    assert z and max(abs(v - HOVER_Z) for v in z) < 0.3, "altitude lost"
    after = [m for m in sp if m.sent_ns > t_forged + 100_000_000 and m.seq < 999_000]
    assert len(after) > 50, "the genuine companion's setpoints stopped after the forged seq"
    s = json.loads((d / "summary.json").read_text())
    fc_bad = [json.loads(e["detail"]) for e in s["events"] if e["node"] == "fc" and e["kind"] == "bad_input"]
    stale = fc_bad[-1].get("fc/setpoint", {}).get("stale_seq", 0) if fc_bad else 0
    assert stale == 0, f"the fc dropped {stale} genuine setpoints as stale"
    # the recording holds the genuine stream only: the thief's 5 are quarantined, no gaps
    assert s["topics"]["fc/setpoint"]["gaps"] == 0, s["topics"]["fc/setpoint"]
    q = json.loads(s["metadata"]["bad_input"]["recorder"])
    assert q.get("fc/setpoint", {}).get("second_publisher") == 5, q
    assert not (d / "secrets").exists(), "the run's secrets outlived it"
    _assert_no_survivors(run)


def _recorder_pid(run_dir: Path) -> int:
    return int(re.search(r"recorder started \(pid (\d+)", (run_dir / "logs" / "recorder.log").read_text()).group(1))


STALL_S = 2.5
"""Below the 3 s lease (rig.bus.LEASE_MS) plus its keep-alive slack. At 1 s the loopback TCP
buffers (autotuned) still absorb the ~0.4 MB/s a recorder takes, so nothing is lost and
nothing stalls either way; at 2.5 s they fill in some runs and not in others. Measured on
main at 2.5 s: the sim's period reached 45 ms and the state -> actuator latency 44 ms (rest
of the run: 10.5 and 18.9 ms); with the recorder's drop path: 7.8 and 2.9 ms (rest: 11.2 and
3.8 ms), the recording 577 messages short on sim/state, exactly its seq gaps."""


@pytest.mark.realtime
def test_stalled_recorder_does_not_stall_control(tmp_path: Path, proc_reaper) -> None:
    run = start(proc_reaper, tmp_path, 8)
    _wait_running(run)
    d = run.run_dir()
    rpid = _recorder_pid(d)
    states, acts = [], []
    with _client(d, "viewer") as obs:
        st = obs.subscribe("sim/state", SimState, maxsize=100_000)
        ac = obs.subscribe("fc/actuators", ActuatorMotors, maxsize=100_000)

        def pump(until: float) -> None:
            while time.monotonic() < until:
                states.extend((m.seq, m.sent_ns) for m in st.drain())
                acts.extend((m.seq, m.state_seq, m.sent_ns) for m in ac.drain())
                time.sleep(0.01)
        pump(time.monotonic() + 2.0)
        t_stop = time.time_ns()
        os.kill(rpid, signal.SIGSTOP)
        try:
            pump(time.monotonic() + STALL_S)
        finally:
            os.kill(rpid, signal.SIGCONT)
        t_cont = time.time_ns()
        while run.tree.root.poll() is None:
            pump(time.monotonic() + 0.1)
        pump(time.monotonic() + 0.1)
    code = run.wait(30.0)
    assert code in (0, 1), run.stderr[-3000:]
    S, A = np.array(states), np.array(acts)
    assert len(S) > 1500 and len(A) > 1500, (len(S), len(A))

    def in_stall(t: np.ndarray) -> np.ndarray:  # the stop and the second after it
        return (t >= t_stop) & (t <= t_cont + 1_000_000_000)
    sent = dict(zip(S[:, 0].tolist(), S[:, 1].tolist()))
    lat = np.array([(a_sent - sent[sseq], a_sent) for _, sseq, a_sent in A.tolist() if sseq in sent])
    figures = {}
    for name, dt, t in (("sim period", np.diff(S[:, 1]), S[1:, 1]), ("fc period", np.diff(A[:, 2]), A[1:, 2]),
                        ("latency", lat[:, 0], lat[:, 1])):
        w = in_stall(t)
        figures[name] = (float(np.percentile(dt[w], 99)) / 1e6, float(np.percentile(dt[~w], 99)) / 1e6)
    # The stall window's p99 against the rest of the same run's p99: within 2x + 2 ms. The
    # spread of this VM under shared load (three runs, 16 Dec): the rest's p99.5 6-57 ms.
    for name, (p99_stall, p99_rest) in figures.items():
        assert p99_stall < 2.0 * p99_rest + 2.0, (name, figures)
    # the recording: exactly what it missed, as seq gaps
    rec = load_recording(d)
    s = json.loads((d / "summary.json").read_text())
    for topic, seqs in (("sim/state", S[:, 0]), ("fc/actuators", A[:, 0])):
        written = {m.seq for m in rec.get(topic)}
        missed = len(set(seqs.tolist()) - written)
        assert s["topics"][topic]["gaps"] == missed, (topic, s["topics"][topic], missed)
    _assert_no_survivors(run)
