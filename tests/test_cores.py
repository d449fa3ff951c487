"""One core per node, two schedulers: the contract that makes a lockstep verdict speak for a
real-time run, and the layering that keeps it so.

- The fc core gives the same per-tick outputs under the lockstep scheduler (the recording of
  a lockstep flight), driven again in-process, and driven through the real fc process over a
  real Zenoh session (nodes/fc.py), fed the same recorded inputs in the same order.
- Lockstep is bit-identical: two runs of one profile give one hash over every message.
- The import graph of rig/ and nodes/ has no cycle, no rig module imports nodes, and no
  module imports rig code inside a function except the heavy optional dependencies.
"""

from __future__ import annotations

import ast
import math
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import msgspec
import pytest

from rig.bus import Bus, free_port, open_router
from rig.cores.fc import FcCore, FcInputs
from rig.cores.sim import SimCore
from rig.fly import fly
from rig.messages import AccSetpoint, ActuatorMotors, PayloadState, SimState, TrajectorySetpoint, VehicleOdometry
from rig.profile import load_profile
from rig.record import load_recording, payload_hash

REPO = Path(__file__).resolve().parents[1]
PROFILES = REPO / "profiles"
FC_OUT = ("fc/actuators", "fc/odometry", "fc/acc_setpoint")
# A short PID flight with the step inside it (the velocity loop, offboard engage, a setpoint
# change and the swing all happen in 4 s of sim time).
SHORT = ["duration_s=4", "scenario.step_time_s=1.0"]


def _content(msg: msgspec.Struct) -> dict:
    """A message without its transport stamps (seq and sent_ns are the publisher's)."""
    d = msgspec.to_builtins(msg)
    d.pop("seq", None)
    d.pop("sent_ns", None)
    return d


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]  # a fixture's value, typed by its fixture
    prof = load_profile(PROFILES / "step_pid.yaml", SHORT)
    res = fly(prof, tmp_path_factory.mktemp("cores") / "run", "lockstep", analyze=False)
    return prof, load_recording(res.mcap)


def _fc_inputs(rec):  # type: ignore[no-untyped-def]  # a fixture's value, typed by its fixture
    """Per state sample: (state, payload, setpoints that reached the fc by then), in the order
    the lockstep scheduler delivered them (a setpoint reaches the fc at the first state after
    it was sent, plus the modelled compute time: zero for the pass-through)."""
    states, payloads = rec.get("sim/state"), rec.get("sim/payload")
    setpoints = list(rec.get("fc/setpoint"))
    ticks, i = [], 0
    for st, pl in zip(states, payloads, strict=True):
        due = []
        while i < len(setpoints) and setpoints[i].stamp_ns < st.stamp_ns:
            due.append(setpoints[i])
            i += 1
        ticks.append((st, pl, due))
    return ticks


def test_fc_core_in_process_matches_the_lockstep_scheduler(lockstep_run) -> None:  # type: ignore[no-untyped-def]  # a fixture's value, typed by its fixture
    prof, rec = lockstep_run
    core = FcCore(prof)
    got: dict[str, list[dict]] = defaultdict(list)
    for st, pl, due in _fc_inputs(rec):
        out = core.step(FcInputs(st, pl, due))
        assert out is not None
        got["fc/actuators"].append(_content(out.actuators))
        for topic, msg in (("fc/odometry", out.odometry), ("fc/acc_setpoint", out.acc_setpoint)):
            if msg is not None:
                got[topic].append(_content(msg))
    for topic in FC_OUT:
        want = [_content(m) for m in rec.get(topic)]
        assert len(want) > 100 and got[topic] == want, topic  # exact: the same code, the same order


@pytest.mark.integration
def test_fc_process_driver_matches_the_lockstep_scheduler(lockstep_run, tmp_path: Path,
                                                          proc_reaper) -> None:  # type: ignore[no-untyped-def]  # a fixture's value, typed by its fixture
    """The real fc process, stepped over Zenoh one recorded state at a time: every output
    equals the lockstep recording's, sample for sample."""
    prof, rec = lockstep_run
    run_dir = tmp_path / "fcrun"
    (run_dir / "logs").mkdir(parents=True)
    (run_dir / "profile.yaml").write_text((rec.path.parent / "profile.yaml").read_text())
    ns = f"cores{int(time.time() * 1e3) % 10**8}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: dict[str, list[dict]] = defaultdict(list)
    with open_router(ns, [ep]), Bus(ns, "harness", connect=[ep]) as bus:
        subs = {t: bus.subscribe(t, typ, maxsize=100000) for t, typ in
                (("fc/actuators", ActuatorMotors), ("fc/odometry", VehicleOdometry),
                 ("fc/acc_setpoint", AccSetpoint))}
        # one QoS for every input, so they reach the fc in the order they are put
        pub_state = bus.publisher("sim/state", SimState, control=True)
        pub_payload = bus.publisher("sim/payload", PayloadState, control=True)
        pub_sp = bus.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        log = open(run_dir / "logs" / "fc.log", "wb")
        proc_reaper.popen([sys.executable, "-m", "nodes.fc", "--ns", ns, "--run-dir", str(run_dir),
                           "--connect", ep], cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while "fc" not in bus.alive(timeout=0.2):
            assert time.monotonic() < deadline, (run_dir / "logs" / "fc.log").read_text()
        time.sleep(0.3)  # its subscriptions are declared with its token; let them settle
        for st, pl, due in _fc_inputs(rec):
            for sp in due:
                pub_sp.put(sp)
            pub_payload.put(pl)  # first, as the sim sends them
            pub_state.put(st)
            seq = pub_state.seq - 1
            act = subs["fc/actuators"].wait(timeout=5.0)  # one command per state: lockstep over the bus
            assert act is not None and act.state_seq == seq, (seq, act)
            act.state_seq = st.seq  # the recording's numbering of the same state
            got["fc/actuators"].append(_content(act))
        time.sleep(0.3)
        for topic in ("fc/odometry", "fc/acc_setpoint"):
            got[topic] = [_content(m) for m in subs[topic].drain()]
    for topic in FC_OUT:
        want = [_content(m) for m in rec.get(topic)]
        assert len(got[topic]) == len(want), topic
        diff = [(i, {k: (g[k], w[k]) for k in w if g.get(k) != w[k]})
                for i, (g, w) in enumerate(zip(got[topic], want)) if g != w]
        assert not diff, (topic, diff[:3])


@pytest.mark.parametrize("name", ["step_mpc", "companion_slow"])
def test_lockstep_is_bit_identical(name: str, tmp_path: Path) -> None:
    """Two lockstep runs, compute model and all: one hash over every message payload."""
    prof = load_profile(PROFILES / f"{name}.yaml", ["duration_s=6", "scenario.step_time_s=2.0"])
    hashes = [payload_hash(fly(prof, tmp_path / f"r{i}", "lockstep", analyze=False).mcap) for i in (1, 2)]
    assert hashes[0] == hashes[1] and hashes[0][1] > 5000, hashes


@pytest.mark.parametrize("sets", [["duration_s=4"], ["duration_s=3", "link.mode=mavlink",
                                  "wind.mean_ned_mps=[2.0,1.0,0.0]", "wind.gust_std_mps=0.3"]])
def test_lockstep_event_to_event_is_step_by_step(sets: list[str], tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """The scheduler's physics in one C call per event: the same bytes as one physics step
    per iteration (over MAVLink the companion polls its link every step until odometry comes;
    a wind on a rotating frame makes the plant loop)."""
    prof = load_profile(PROFILES / "step_mpc.yaml", sets)
    fast = payload_hash(fly(prof, tmp_path / "fast", "lockstep", analyze=False).mcap)
    monkeypatch.setattr(SimCore, "steps_to_output", lambda self: 1)
    slow = payload_hash(fly(prof, tmp_path / "slow", "lockstep", analyze=False).mcap)
    assert fast == slow and fast[1] > 2000, (fast, slow)


def test_sim_core_steps_to_its_next_output_as_single_steps() -> None:
    """`SimCore.step(n=steps_to_output())` is n single steps, bit for bit, ESC cut included:
    commands for 1 s, then silence (AM32 cuts after 0.5 s), then zero throttle (it re-arms)."""
    prof = load_profile(PROFILES / "step_pid.yaml", ["duration_s=2.5"])
    batched, single = SimCore(prof), SimCore(prof)
    outs: dict[str, list] = {"batched": [], "single": []}
    events: dict[str, list] = {"batched": [], "single": []}
    for name, core in (("batched", batched), ("single", single)):
        out, states = core.start(), 0
        while not out.done:
            acts = []
            if out.state is not None:
                states += 1
                t = core.t_ns / 1e9
                u = [0.0] * 4 if t > 1.8 else [core.plant.hover_cmd + 0.01 * math.sin(states)] * 4
                if t < 1.0 or t > 1.8:
                    acts = [ActuatorMotors(stamp_ns=core.t_ns, control=u, state_seq=states - 1)]
            n = core.steps_to_output() if name == "batched" else 1
            out = core.step(acts, n=n)
            events[name] += [(e.stamp_ns, e.kind, e.detail) for e in out.events]
            if out.state is not None or out.clock is not None:
                outs[name].append((core.t_ns, msgspec.to_builtins(out.state), msgspec.to_builtins(out.payload),
                                   msgspec.to_builtins(out.clock)))
    assert batched.k == single.k == 2500 and len(outs["single"]) == 625
    assert [e[1] for e in events["single"]] == ["esc_cut", "esc_armed"], events
    assert events["batched"] == events["single"]  # stamped at their physics step
    assert outs["batched"] == outs["single"]
    with pytest.raises(ValueError, match="passes an output"):
        SimCore(prof).step(n=5)  # a state is due after 4 steps (1 kHz physics, 250 Hz states)


# -- the import graph ------------------------------------------------------------------------
LAZY_OK = ("rig.mavlink", "rig.analysis.plots", "rig.analysis.compare", "rig.viz.render")
"""Heavy optional dependencies a module may import inside a function (pymavlink, matplotlib)."""


def _modules() -> dict[str, Path]:
    mods = {}
    for p in sorted((REPO / "rig").rglob("*.py")) + sorted((REPO / "nodes").glob("*.py")):
        parts = list(p.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        mods[".".join(parts)] = p
    return mods


def _imports(tree: ast.Module, mod: str, package: bool) -> tuple[set[str], list[str]]:
    """(module-level imports of rig/nodes modules, function-level ones)."""
    top: set[str] = set()
    local: list[str] = []

    def targets(node: ast.AST) -> list[str]:
        if isinstance(node, ast.Import):
            return [a.name for a in node.names]
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = mod.split(".") if package else mod.split(".")[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join(pkg + ([base] if base else []))
            return [base] + [f"{base}.{a.name}" for a in node.names]
        return []

    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        for sub in ast.walk(node):
            names = [t for t in targets(sub) if t.split(".")[0] in ("rig", "nodes")]
            if not names:
                continue
            inside = not isinstance(node, (ast.Import, ast.ImportFrom))
            (local.extend(names) if inside else top.update(names))
    return top, local


def test_layers_run_one_way() -> None:
    mods = _modules()
    graph: dict[str, set[str]] = {}
    lazy: list[str] = []
    for mod, path in mods.items():
        top, local = _imports(ast.parse(path.read_text()), mod, path.name == "__init__.py")
        graph[mod] = {t for t in top if t in mods and t != mod}
        lazy += [f"{mod} -> {t}" for t in local if not t.startswith(LAZY_OK)]
    bad = [f"{m} -> {t}" for m, ts in graph.items() if m.startswith("rig") for t in ts if t.startswith("nodes")]
    assert not bad, f"rig imports nodes: {bad}"
    assert not lazy, f"function-local imports of rig code (only heavy optional ones may be): {lazy}"
    # no cycle (depth-first search, colours)
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        colour[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if colour.get(t) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(t):] + [t]))
            if not colour.get(t):
                visit(t)
        stack.pop()
        colour[m] = 2

    for m in sorted(graph):
        if not colour.get(m):
            visit(m)


def test_no_tick_loop_in_the_lockstep_scheduler_or_nodes_reads_core_internals() -> None:
    """Schedulers call cores; no scheduler or driver reaches into a core's private state."""
    for path in [REPO / "rig" / "lockstep.py", *sorted((REPO / "nodes").glob("*.py"))]:
        text = path.read_text()
        assert "._last_vel_ns" not in text and "fc._" not in text, path
