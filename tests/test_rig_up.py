"""`rig up` end to end: the real nodes, real Zenoh on loopback, a real MCAP.

Each run is `python -m rig.cli up profiles/step_pid.yaml --set duration_s=N --out TMP --quiet
--no-plots` from the repo root, started in its own session and tracked (with every
descendant) so that teardown SIGKILLs anything left, pass or fail. Timeouts are generous
(the machine is shared) and a timeout fails the test.
"""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import psutil
import pytest
from conftest import REPO_ROOT, ProcessTree, ProcReaper, wait_until
from mcap.reader import make_reader

from rig.record import load_recording

pytestmark = [pytest.mark.integration, pytest.mark.realtime]

NODES = ("recorder", "monitor", "sim", "fc", "companion")
PROFILE = "profiles/step_pid.yaml"
RUN_TIMEOUT_S = 90.0
# topics published only after the launcher's `start`, when every subscriber (the recorder's)
# is known to the router: their first seq must be 0. Heartbeats and monitor stats begin
# before `start` and may begin before the recorder subscribed.
AFTER_START = ("sim/state", "sim/payload", "sim/clock", "fc/actuators", "fc/odometry",
               "fc/setpoint", "fc/status", "fc/acc_setpoint", "companion/stats")
EXPECTED_TOPICS = AFTER_START + (
    "monitor/sim", "monitor/fc", "monitor/companion", "monitor/recorder", "monitor/host",
    *(f"{n}/heartbeat" for n in NODES))


@dataclass
class Run:
    tree: ProcessTree
    out: Path
    stdout_path: Path
    stderr_path: Path

    @property
    def stdout(self) -> str:
        return self.stdout_path.read_text(errors="replace")

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def run_dir(self) -> Path | None:
        dirs = [d for d in self.out.iterdir() if d.is_dir()] if self.out.is_dir() else []
        return dirs[0] if len(dirs) == 1 else None

    def node_procs(self) -> dict[str, psutil.Process]:
        """Node processes among the current descendants, by node name."""
        found = {}
        for p in self.tree.snapshot():
            try:
                cmd = p.cmdline()
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                continue
            for n in NODES:
                if f"nodes.{n}" in cmd:
                    found[n] = p
        return found

    def wait(self, timeout: float, what: str = "rig up to exit", every=None) -> int:
        """Wait for exit, snapshotting descendants meanwhile; a timeout fails the test."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.tree.snapshot()
            if every is not None:
                every()
            if self.tree.root.poll() is not None:
                return self.tree.root.returncode
            time.sleep(0.1)
        pytest.fail(f"timeout after {timeout:g} s waiting for {what}\nstdout:\n{self.stdout[-3000:]}\n"
                    f"stderr:\n{self.stderr[-3000:]}")

    def sim_started(self) -> bool:
        d = self.run_dir()
        if d is None:
            return False
        log = d / "logs" / "sim.log"
        try:
            return "start:" in log.read_text(errors="replace")
        except OSError:
            return False


def start(reaper: ProcReaper, tmp: Path, duration_s: float, *extra: str) -> Run:
    out = tmp / "out"
    so, se = tmp / "stdout.txt", tmp / "stderr.txt"
    cmd = [sys.executable, "-m", "rig.cli", "up", PROFILE, "--set", f"duration_s={duration_s:g}",
           "--out", str(out), "--quiet", "--no-plots", *extra]
    with open(so, "wb") as fo, open(se, "wb") as fe:
        tree = reaper.popen(cmd, cwd=REPO_ROOT, stdout=fo, stderr=fe)
    return Run(tree, out, so, se)


def _wait_running(run: Run, timeout: float = 60.0) -> None:
    """Until the run dir has logs, the .part exists and the sim logged `start:`."""
    def ready() -> bool:
        run.tree.snapshot()
        if run.tree.root.poll() is not None:
            pytest.fail(f"rig up exited early ({run.tree.root.returncode}):\n{run.stderr[-3000:]}")
        d = run.run_dir()
        return (d is not None and (d / "logs" / "sim.log").is_file()
                and (d / "run.mcap.part").is_file() and run.sim_started())
    if not wait_until(ready, timeout, 0.1):
        pytest.fail(f"timeout after {timeout:g} s waiting for the run to start\n{run.stderr[-3000:]}")


def _assert_no_survivors(run: Run) -> None:
    assert len(run.tree.seen) >= len(NODES), f"expected to have seen the nodes: {run.tree.cmdlines}"
    # give the kernel a moment to reap; a survivor after that is a leak
    wait_until(lambda: not run.tree.survivors(), 5.0, 0.1)
    assert run.tree.survivors() == [], "processes outlived rig up"


def _mcap_readable(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        topics = {ch.topic for ch in summary.channels.values()}
        n = sum(1 for _ in reader.iter_messages())
    assert n == summary.statistics.message_count
    return topics


# -- one normal run, checked from several angles --------------------------------------------
@pytest.fixture(scope="module")
def normal_run(tmp_path_factory):
    reaper = ProcReaper()
    tmp = tmp_path_factory.mktemp("normal")
    try:
        run = start(reaper, tmp, 6)
        t0 = time.monotonic()
        _wait_running(run)
        run.sockets = _sample_sockets(run)  # while it flies (test_loopback_only)
        code = run.wait(RUN_TIMEOUT_S)
        run.wall_s = time.monotonic() - t0
        run.code = code
        yield run
    finally:
        reaper.cleanup()


def test_normal_end_exit_code_and_layout(normal_run: Run) -> None:
    run = normal_run
    d = run.run_dir()
    assert d is not None, list(run.out.rglob("*"))
    summary_path = d / "summary.json"
    assert summary_path.is_file(), f"no summary.json\nstdout:\n{run.stdout}\nstderr:\n{run.stderr}"
    s = json.loads(summary_path.read_text())
    # 1 (verdict not as expected) only if the summary says so
    assert run.code == (0 if s["verdict_as_expected"] else 1), (run.code, s.get("verdict"),
                                                                  s.get("expected_verdict"), run.stderr)
    assert "Traceback" not in run.stderr, run.stderr
    assert s["launch"]["exit_code"] == 0 and s["launch"]["failed_node"] is None
    assert (d / "profile.yaml").is_file()
    assert (d / "run.mcap").is_file()
    assert not (d / "run.mcap.part").exists()
    assert not list(d.rglob("*.part")) and not list(d.rglob("*.tmp"))
    for n in NODES:
        log = d / "logs" / f"{n}.log"
        assert log.is_file(), n
        text = log.read_text(errors="replace")
        assert f"{n} started" in text and f"{n} stopped" in text, (n, text[-2000:])
        assert "Traceback" not in text, (n, text)
    # the fc's own time for its core step, which `rig bench rig` reads (nodes/fc.py)
    m = re.search(r"core step: p50 ([\d.]+) us, p99 ([\d.]+) us over the last (\d+) states",
                  (d / "logs" / "fc.log").read_text())
    assert m and 0 < float(m[1]) <= float(m[2]) and int(m[3]) > 1000, m  # 6 s at 250 Hz
    import yaml

    prof = yaml.safe_load((d / "profile.yaml").read_text())
    assert prof["duration_s"] == 6.0 and prof["name"] == "step_pid"


def test_normal_end_no_survivors(normal_run: Run) -> None:
    _assert_no_survivors(normal_run)
    seen_nodes = {n for n in NODES for c in normal_run.tree.cmdlines.values() if f"nodes.{n}" in c}
    assert seen_nodes == set(NODES)


def _raw_by_topic(path: Path) -> dict[str, list[dict]]:
    by: dict[str, list[dict]] = {}
    with open(path, "rb") as f:
        for _sch, ch, m in make_reader(f).iter_messages(log_time_order=True):
            by.setdefault(ch.topic, []).append(json.loads(m.data))
    return by


def test_mcap_topics_and_seq_gaps(normal_run: Run) -> None:
    path = normal_run.run_dir() / "run.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        for ch in summary.channels.values():
            assert ch.message_encoding == "json"
            if ch.schema_id:
                assert summary.schemas[ch.schema_id].encoding == "jsonschema"
    by = _raw_by_topic(path)
    missing = [t for t in EXPECTED_TOPICS if t not in by]
    assert not missing, f"topics missing from the MCAP: {missing}; have {sorted(by)}"
    gaps = {}
    for topic, msgs in by.items():
        if topic.startswith("viz/"):  # the recorder's own 3D scene (Foxglove schemas): no seq
            continue
        seqs = sorted(m["seq"] for m in msgs)
        # one publisher per topic: seqs are unique and consecutive
        assert len(set(seqs)) == len(seqs), f"{topic}: duplicate seq"
        g = sum(b - a - 1 for a, b in zip(seqs, seqs[1:]))
        if g:
            gaps[topic] = g
    assert gaps == {}, f"seq gaps per topic: {gaps}"
    for topic in AFTER_START:
        assert min(m["seq"] for m in by[topic]) == 0, f"{topic}: first messages lost"


def test_sim_state_rate(normal_run: Run) -> None:
    """sim/state: 250 Hz x 6 s of *sim* time. The sim counts physics steps, not wall time, and
    publishes once at t=0 plus every 4th step, so 1501 is exact on any machine; 5 % allows
    for changes in how the first/last sample is published (not for lost messages: those are
    seq gaps, tested above)."""
    rec = load_recording(normal_run.run_dir())
    states = rec.get("sim/state")
    expected = 250 * 6
    assert abs(len(states) - expected) <= 0.05 * expected, len(states)
    stamps = [s.stamp_ns for s in states]
    assert stamps == sorted(stamps)
    assert stamps[-1] == pytest.approx(6e9, abs=5e6)
    diffs = {b - a for a, b in zip(stamps, stamps[1:])}
    assert diffs == {4_000_000}, sorted(diffs)[:5]  # sim time steps of exactly 4 ms


def test_mcap_metadata(normal_run: Run) -> None:
    d = normal_run.run_dir()
    rec = load_recording(d)
    md = rec.metadata
    assert rec.profile["duration_s"] == 6.0 and rec.profile["name"] == "step_pid"
    import yaml

    assert rec.profile == yaml.safe_load((d / "profile.yaml").read_text())
    from rig import __version__

    assert md["rig"]["version"] == __version__
    assert md["rig"]["git_commit"] and md["rig"]["git_commit"] != ""
    assert md["host"]["cpu_model"]
    assert int(md["host"]["cores"]) >= 1
    # and through the mcap reader itself
    with open(d / "run.mcap", "rb") as f:
        names = {m.name for m in make_reader(f).iter_metadata()}
    assert {"profile", "rig", "host"} <= names


def test_load_recording_decodes_every_topic(normal_run: Run) -> None:
    """Every recorded topic decodes with its type; nothing is undecodable (this also catches a
    topic being given the wrong type, e.g. `monitor/heartbeat` read as ProcessStats)."""
    rec = load_recording(normal_run.run_dir())
    assert rec.undecodable == {}, rec.undecodable
    missing = [t for t in EXPECTED_TOPICS if not rec.get(t)]
    assert not missing, f"not decoded: {missing}"


def test_mcap_channel_schemas_match_topics(normal_run: Run) -> None:
    from rig.messages import Heartbeat

    with open(normal_run.run_dir() / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    for ch in summary.channels.values():
        if ch.topic.endswith("/heartbeat"):
            assert summary.schemas[ch.schema_id].name == f"hitl_rig.{Heartbeat.__name__}", ch.topic


# -- loopback only, and nothing survives ------------------------------------------------------
def _is_loopback(ip: str) -> bool:
    return ip.startswith("127.") or ip in ("::1", "::ffff:127.0.0.1") or ip.startswith("::ffff:127.")


def _sample_sockets(run: Run) -> tuple[dict[str, int], list[str]]:
    """Every inet socket of the nodes and of rig up (the router), sampled three times 1 s
    apart while the run flies: how many each had, and every one that is not loopback."""
    bad: list[str] = []
    checked: dict[str, int] = {}

    def check() -> None:
        procs = dict(run.node_procs())
        try:
            procs["rig up (router)"] = psutil.Process(run.tree.root.pid)
        except psutil.NoSuchProcess:
            return
        for name, p in procs.items():
            try:
                conns = p.net_connections(kind="inet")
            except (psutil.NoSuchProcess, psutil.ZombieProcess):
                continue
            checked[name] = checked.get(name, 0) + len(conns)
            for c in conns:
                addrs = [c.laddr] + ([c.raddr] if c.raddr else [])
                for a in addrs:
                    if a and not _is_loopback(a.ip):
                        bad.append(f"{name}: {c}")
                if c.status == psutil.CONN_LISTEN and not _is_loopback(c.laddr.ip):
                    bad.append(f"{name}: LISTEN on {c.laddr}")

    for _ in range(3):
        if run.tree.root.poll() is not None:
            break
        check()
        time.sleep(1.0)
    return checked, bad


def test_loopback_only(normal_run: Run) -> None:
    """Nothing of the normal run listens on or talks to an address beyond loopback."""
    checked, bad = normal_run.sockets
    assert set(NODES) <= set(checked), f"did not see every node: {checked}"
    assert all(checked[n] > 0 for n in NODES), f"a node had no inet socket at all: {checked}"
    assert checked["rig up (router)"] > 0
    assert bad == [], "non-loopback sockets:\n" + "\n".join(bad)


# -- Ctrl-C -----------------------------------------------------------------------------------
def test_ctrl_c(tmp_path: Path, proc_reaper) -> None:
    run = start(proc_reaper, tmp_path, 40)
    _wait_running(run)
    time.sleep(1.0)  # some data
    os.kill(run.tree.root.pid, signal.SIGINT)
    code = run.wait(30.0, "rig up to exit after SIGINT")
    assert code == 130, (code, run.stderr)  # 128 + SIGINT: a clean stop by the user
    assert "Traceback" not in run.stderr, run.stderr
    assert "stopped by the user (SIGINT)" in run.stderr, run.stderr
    d = run.run_dir()
    assert (d / "run.mcap").is_file() and not (d / "run.mcap.part").exists()
    topics = _mcap_readable(d / "run.mcap")
    assert "sim/state" in topics
    rec = load_recording(d)
    assert len(rec.get("sim/state")) > 0
    _assert_no_survivors(run)


# A node killed: tests/test_faults.py (every node, SIGKILL: detection, exit 3, the log tail).
