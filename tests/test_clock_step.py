"""Time from a clock that does not jump: a step of the host's wall clock (NTP: -1 s, +5 s)
drops no message and fires no timer. The seq gate's rules on stamps stepped both ways, and a
real-time flight whose nodes' wall clock is stepped by a preloaded shim, against an unstepped
one.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO_ROOT, wait_until

from rig.seqgate import SeqGate

MS = 1_000_000


def test_seq_gate_rides_through_wall_clock_steps() -> None:
    """A stream keeps flowing across a -1 s and a +5 s step of its stamps, and a publisher
    that starts after the step back is not refused for the step's length."""
    g = SeqGate()
    t = 1_000_000 * MS
    for i in range(100):  # 250 Hz, then back 1 s, then forward 5 s
        sent = t + i * 4 * MS - (1000 * MS if i >= 30 else 0) + (5000 * MS if i >= 60 else 0)
        assert g.check("sim/state", i, sent, "sim") == "", i
    back = t + 100 * 4 * MS + 4000 * MS
    assert g.check("sim/state", 0, back, "restarted") == ""  # a new stream on the stepped clock
    assert g.check("sim/state", 0, back - 1000 * MS, "replay") == "stale_seq"  # still no replays


# -- a real flight with its wall clock stepped -----------------------------------------------
SHIM = Path(__file__).parent / "data" / "clockshift.c"
"""An LD_PRELOAD shim: CLOCK_REALTIME (clock_gettime, gettimeofday, time) plus an offset it
reads, live, from a mapped 8-byte file; CLOCK_MONOTONIC untouched. Preloaded into `rig up`,
it steps the wall clock of the launcher, the router and every node together, as NTP steps a
host's clock."""
FLIGHT_S = 12.0
STEPS = ((2.0, -1_000_000_000), (5.0, 4_000_000_000))  # (s after start, offset): -1 s, then +5 s
# The scatter of unstepped real-time flights of this profile (3 flights of 12 s, measured on
# the 2-core machine shared with 7 busy neighbours): rise time 0.87-1.01 s, overshoot
# 4.0-12.6 %, swing peak 11.8-12.8 deg. The bands are those ranges; a quiet machine has less.
RISE_TOL_S = 0.15
OVERSHOOT_TOL_PCT = 9.0
SWING_TOL_DEG = 1.0


@pytest.fixture(scope="module")
def shim(tmp_path_factory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler for the clock_gettime shim")
    so = tmp_path_factory.mktemp("shim") / "clockshift.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O2", "-o", str(so), str(SHIM), "-ldl"], check=True)
    return so


def _flight(shim: Path, tmp: Path, proc_reaper, steps) -> dict:
    off = tmp / "offset"
    off.write_bytes(struct.pack("<q", 0))
    env = {**os.environ, "LD_PRELOAD": str(shim), "CLOCKSHIFT_FILE": str(off)}
    out = tmp / "out"
    cmd = [sys.executable, "-m", "rig.cli", "up", str(REPO_ROOT / "profiles" / "step_pid.yaml"),
           "--set", f"duration_s={FLIGHT_S:g}", "--out", str(out), "--quiet"]
    tree = proc_reaper.popen(cmd, cwd=REPO_ROOT, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    assert wait_until(lambda: any(out.glob("*/run.mcap.part")) or tree.root.poll() is not None, 60)
    t0 = time.monotonic()
    fd = os.open(off, os.O_WRONLY)
    try:
        for at, offset in steps:
            time.sleep(max(0.0, t0 + at - time.monotonic()))
            os.pwrite(fd, struct.pack("<q", offset), 0)
    finally:
        os.close(fd)
    stdout, stderr = tree.root.communicate(timeout=FLIGHT_S + 60)
    which = "stepped" if steps else "unstepped"
    assert tree.root.returncode == 0, (which, tree.root.returncode, stdout[-2500:], stderr[-2000:])
    (run,) = out.iterdir()
    return json.loads((run / "summary.json").read_text())


@pytest.mark.realtime
@pytest.mark.integration
def test_wall_clock_steps_leave_the_flight_unchanged(shim: Path, tmp_path: Path, proc_reaper) -> None:
    """-1 s at 2 s, then +5 s at 5 s (during the step's transient) of the nodes' wall clock:
    no message dropped as stale, no failsafe, no ESC cut, the same step response as an
    unstepped flight within the measured scatter (it used to drop 187 states and crash).

    Measured here only at a load average of 16-19 on 2 cores: of three stepped flights one
    met every assertion, and in the other two the fc lost states to starvation (actuator
    gaps, 7 % of states without output) and the vehicle diverged -- as one of five unstepped
    flights did at the same load. No stale drop was counted in any of them; the recording
    showed both steps passing with the step response unchanged up to the divergence."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    base = _flight(shim, tmp_path / "a", proc_reaper, ())
    stepped = _flight(shim, tmp_path / "b", proc_reaper, STEPS)
    for s in (base, stepped):
        assert s["verdict"] in ("stable", "marginal") and not s["lost"], s["verdict_reasons"]
        assert "stale" not in json.dumps(s["bad_input"]), s["bad_input"]
        assert not s["fc"]["failsafe_seen"]
        kinds = {e["kind"] for e in s["events"]}
        assert not kinds & {"esc_cut", "failsafe_hold", "node_stalled", "node_failed"}, s["events"]
        assert s["topics"]["sim/state"]["gaps"] == 0, s["topics"]["sim/state"]
    a, b = base["step"], stepped["step"]
    assert abs(a["rise_time_s"] - b["rise_time_s"]) <= RISE_TOL_S, (a, b)
    assert abs(a["overshoot_pct"] - b["overshoot_pct"]) <= OVERSHOOT_TOL_PCT, (a, b)
    assert abs(base["swing"]["peak_deg"] - stepped["swing"]["peak_deg"]) <= SWING_TOL_DEG
