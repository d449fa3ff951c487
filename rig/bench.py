"""`rig bench`: the measured claims, not timed tests. Each prints a table and writes JSON.

    rig bench rig [--duration 60]    sim+fc+monitor+recorder %CPU, state->actuator latency, RTF
    rig bench replay                 replay timing: inter-message intervals at a subscriber
    rig bench mpc [--quick]          solve time and %CPU against q (benchmarks/bench_mpc.py)
    rig bench sysid                  DMDc identification time at q = 50 (benchmarks/bench_sysid.py)
    rig bench viewer [--duration 30] latency / RTF / %CPU without, with a fast, with a slow viewer

This machine is shared and noisy: figures are medians and percentiles of one run, and
ratios are measured side by side in the same run.
"""

from __future__ import annotations

import json
import math
import os
import queue
import re
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from rig.bench_floor import fc_step_hot, pipeline_floor
from rig.bus import Bus, free_port, open_router
from rig.cores.sim import build_plant
from rig.fly import fly
from rig.launch import ALL_NODES, VIEWER, LaunchOptions
from rig.messages import SimState
from rig.paths import PROFILES, REPO_ROOT
from rig.profile import load_profile
from rig.record import load_recording
from rig.replay import replay_bus

PIPELINE = ("sim", "fc", "monitor", "recorder")
CPU_BUDGET_PERCENT = 35.0
"""sim + fc + monitor + recorder at default rates, 100 % = one core (the pipeline's CPU budget)."""
HOP_BUDGET_P50_MS = 0.15
HOP_BUDGET_P99_MS = 0.5
"""state -> actuator latency over the bare hop's, same run: what the fc's tick may add."""


def sleep_jitter(n: int = 2000, period_s: float = 0.0025) -> dict[str, float]:
    """The machine's own floor: how late a bare `time.sleep(2.5 ms)` wakes (ms). Every
    latency figure of the rig sits on top of this; it is measured in the same run."""
    late = []
    for _ in range(n):
        t0 = time.perf_counter()
        time.sleep(period_s)
        late.append((time.perf_counter() - t0 - period_s) * 1e3)
    p = np.percentile(late, [50, 99, 99.9])
    return {"sleep_late_p50_ms": float(p[0]), "sleep_late_p99_ms": float(p[1]),
            "sleep_late_p999_ms": float(p[2])}


def bus_hop(duration_s: float = 10.0, rate_hz: float = 250.0) -> dict[str, float]:
    """The bus's own floor for one hop of the control path: a bare publisher process puts a
    `SimState` at `rate_hz` through a router (as the sim does), and this process takes it off
    its subscription queue in its main thread (as the fc does). Latency = receive - sent_ns,
    in ms; no node logic at either end, so the rig's state -> actuator latency (one such hop
    plus the fc's cascade) cannot beat it."""

    ep = f"tcp/127.0.0.1:{free_port()}"
    ns = f"hop{int(time.time()) % 100000}"
    lat: list[float] = []
    with open_router(ns, [ep]), Bus(ns, "probe", connect=[ep]) as probe:
        sub = probe.subscribe("sim/state", SimState, maxsize=100000)
        child = subprocess.Popen([sys.executable, "-m", "rig.benchprocs.hop", ns, ep, str(rate_hz),
                                  str(duration_s)], cwd=REPO_ROOT)
        try:
            deadline = time.monotonic() + duration_s + 10.0
            while child.poll() is None and time.monotonic() < deadline:
                msg = sub.wait(timeout=0.1)
                if msg is not None:
                    lat.append((time.time_ns() - msg.sent_ns) / 1e6)
        finally:
            child.kill()
            child.wait()
    warm = lat[int(0.1 * len(lat)):]  # the first second: connection set-up
    if not warm:
        return {"hop_n": 0}
    p = np.percentile(warm, [50, 99, 99.9])
    return {"hop_n": len(warm), "hop_p50_ms": float(p[0]), "hop_p99_ms": float(p[1]),
            "hop_p999_ms": float(p[2])}


def _floor_rows(floor: dict[str, float], hop: dict[str, float]) -> list[tuple[str, str]]:
    """The machine's and the bus's floors, as report rows (measured after the run)."""
    return [
        ("machine floor: a bare time.sleep(2.5 ms) wakes late by p50 / p99",
         f"{floor['sleep_late_p50_ms']:.3f} / {floor['sleep_late_p99_ms']:.3f} ms"),
        ("bus floor: one bare 250 Hz SimState hop via the router, p50 / p99",
         f"{hop.get('hop_p50_ms', math.nan):.3f} / {hop.get('hop_p99_ms', math.nan):.3f} ms "
         f"(idle machine, after the run)"),
    ]


def _fc_step_in_node(run_dir: Path) -> dict[str, float]:
    """The fc node's own figure for its core step (nodes/fc.py logs it when it stops)."""
    log = run_dir / "logs" / "fc.log"
    m = re.search(r"core step: p50 ([\d.]+) us, p99 ([\d.]+) us", log.read_text() if log.is_file() else "")
    return {"fc_step_node_p50_us": float(m[1]), "fc_step_node_p99_us": float(m[2])} if m else {}


def bench_rig(duration_s: float = 60.0, out: Path | None = None) -> dict[str, Any]:
    """A real-time step_pid run with processes, then the bus's floor (a bare hop through a
    router to a subscription, as the fc receives a state) in the same invocation; the
    budgets are over that floor."""
    prof = load_profile(PROFILES / "step_pid.yaml", [f"duration_s={duration_s}"])
    run_dir = Path(tempfile.mkdtemp(prefix="rig-bench-"))
    res = fly(prof, run_dir, "realtime", ns=f"bench{int(time.time()) % 100000}")
    s = res.summary
    assert s is not None
    cpu = {n: s["resources"].get(n, {}).get("cpu_mean") for n in PIPELINE}
    total = sum(v for v in cpu.values() if v is not None)
    sta = s["state_to_actuator_ms"]
    gaps = sum(t["gaps"] for t in s["topics"].values())
    floor = sleep_jitter()
    hop = bus_hop()
    bare = pipeline_floor(run_dir)  # the same nodes' bus traffic at this run's rates, alone
    hot = fc_step_hot(run_dir)  # the fc core's step on this run's inputs, in a hot loop
    cold = _fc_step_in_node(run_dir)
    gap50 = sta["p50"] - hop.get("hop_p50_ms", math.nan)
    gap99 = sta["p99"] - hop.get("hop_p99_ms", math.nan)
    result = {
        **floor, **hop, **bare, **hot, **cold,
        "duration_s": duration_s, "exit_code": res.exit_code,
        "cpu_percent_per_node": cpu, "cpu_percent_pipeline": total, "cpu_budget_percent": CPU_BUDGET_PERCENT,
        "state_to_actuator_p50_ms": sta["p50"], "state_to_actuator_p99_ms": sta["p99"],
        "state_to_actuator_over_hop_p50_ms": gap50, "state_to_actuator_over_hop_p99_ms": gap99,
        "latency_budget_over_hop_p50_ms": HOP_BUDGET_P50_MS, "latency_budget_over_hop_p99_ms": HOP_BUDGET_P99_MS,
        "realtime_factor": s["realtime_factor"],
        "rtf_error_percent": abs(s["realtime_factor"] - 1.0) * 100 if s["realtime_factor"] else None,
        "seq_gaps": gaps, "run_dir": str(run_dir),
    }
    _print(result, [
        ("sim + fc + monitor + recorder %CPU (mean, 100 % = one core)",
         f"{total:.1f} % (budget < {CPU_BUDGET_PERCENT:g} %)"),
        *[(f"  {n}", f"{v:.1f} %" if v is not None else "-") for n, v in cpu.items()],
        ("  of which the bus alone (these nodes' pubs/subs at this run's rates, no logic)",
         f"{bare['floor_cpu_percent_pipeline']:.1f} % (" + ", ".join(
             f"{n} {v:.1f}" for n, v in bare["floor_cpu_percent_per_node"].items()) + ")"),
        ("  node logic over the bus floor", f"{total - bare['floor_cpu_percent_pipeline']:.1f} %"),
        ("state -> actuator latency p50 / p99", f"{sta['p50']:.3f} / {sta['p99']:.3f} ms"),
        ("  over the bare hop, p50 / p99", f"{gap50:+.3f} / {gap99:+.3f} ms (budget "
         f"{HOP_BUDGET_P50_MS:g} / {HOP_BUDGET_P99_MS:g} ms)"),
        ("  the fc core's step in the node (woken per state), p50 / p99",
         f"{cold.get('fc_step_node_p50_us', math.nan):.1f} / {cold.get('fc_step_node_p99_us', math.nan):.1f} us"),
        ("  the same steps in a hot loop (this run's inputs), p50 / p99",
         f"{hot['fc_step_hot_p50_us']:.1f} / {hot['fc_step_hot_p99_us']:.1f} us "
         f"({cold.get('fc_step_node_p50_us', math.nan) / hot['fc_step_hot_p50_us']:.1f}x at p50)"),
        (f"sim real-time factor over {duration_s:g} s", f"{s['realtime_factor']:.5f} (budget within 1 %)"),
        ("seq gaps in the recording", str(gaps)),
        *_floor_rows(floor, hop),
    ])
    _write(out, "bench_rig.json", result)
    return result


def _viewer_run(duration_s: float, viewer: str) -> dict[str, Any]:
    """One real-time step_pid run; viewer "none" (no foxglove node), "fast" (a WebSocket client
    reading as fast as it can) or "slow" (one reading 100 messages a second: the server drops
    the rest). The client is its own process, as a Foxglove app would be."""
    sets = [f"duration_s={duration_s}"] + (["foxglove.enabled=true", "foxglove.port=0"]
                                            if viewer != "none" else [])
    prof = load_profile(PROFILES / "step_pid.yaml", sets)
    run_dir = Path(tempfile.mkdtemp(prefix=f"rig-bench-viewer-{viewer}-"))
    client: list[subprocess.Popen[str]] = []

    def say(line: str) -> None:  # the launcher prints the viewer's address once it is up
        if viewer != "none" and line.startswith("foxglove: open ws://") and not client:
            url = line.split()[2]
            client.append(subprocess.Popen(
                [sys.executable, "-m", "rig.benchprocs.viewer", url, "0.01" if viewer == "slow" else "0"],
                stdout=subprocess.PIPE, text=True, cwd=REPO_ROOT))

    nodes = ALL_NODES + ((VIEWER,) if viewer != "none" else ())
    res = fly(prof, run_dir, "realtime", ns=f"bv{int(time.time() * 1000) % 10**8}",
              options=LaunchOptions(nodes=nodes, progress=say), say=lambda m: None)
    got: dict[str, Any] = {}
    for c in client:
        try:
            c.wait(timeout=10)  # the server is gone: the client returns
        except subprocess.TimeoutExpired:
            c.kill()
            c.wait()
        lines = (c.stdout.read() if c.stdout else "").splitlines()
        got = json.loads(lines[-1]) if lines else {}
    s = res.summary
    assert s is not None
    sta = s["state_to_actuator_ms"]
    cpu = {n: s["resources"].get(n, {}).get("cpu_mean") for n in (*PIPELINE, "companion", VIEWER)}
    return {"viewer": viewer, "exit_code": res.exit_code, "state_to_actuator_p50_ms": sta["p50"],
            "state_to_actuator_p99_ms": sta["p99"], "realtime_factor": s["realtime_factor"],
            "cpu_percent_per_node": cpu, "viewer_received": got.get("received"),
            "seq_gaps": sum(t["gaps"] for t in s["topics"].values()), "run_dir": str(run_dir)}


def bench_viewer(duration_s: float = 30.0, rounds: int = 2, out: Path | None = None) -> dict[str, Any]:
    """The live view's cost to the control path: runs without a viewer, with a fast and with
    a slow one, back to back, `rounds` times (none, fast, slow, none, fast, slow, ...)."""
    runs = [_viewer_run(duration_s, v) for _ in range(rounds) for v in ("none", "fast", "slow")]
    rows = []
    for r in runs:
        c = r["cpu_percent_per_node"]
        rows.append((f"{r['viewer']:<4} (exit {r['exit_code']})",
                     f"state->actuator p50 {r['state_to_actuator_p50_ms']:.3f} / p99 "
                     f"{r['state_to_actuator_p99_ms']:.3f} ms  rtf {r['realtime_factor']:.5f}  "
                     f"sim {c['sim'] or 0:.1f} % fc {c['fc'] or 0:.1f} % foxglove "
                     f"{c['foxglove'] or 0:.1f} %  viewer got {r['viewer_received'] or 0}  gaps {r['seq_gaps']}"))
    result = {"duration_s": duration_s, "runs": runs, **sleep_jitter()}
    _print(result, rows + [("machine floor: bare 2.5 ms sleep wakes late p50 / p99",
                            f"{result['sleep_late_p50_ms']:.3f} / {result['sleep_late_p99_ms']:.3f} ms")])
    _write(out, "bench_viewer.json", result)
    return result


def bench_replay(out: Path | None = None, duration_s: float = 20.0, hop_s: float = 10.0,
                 jitter_n: int = 2000) -> dict[str, Any]:
    """Replay a real-time run's sim/state + fc/odometry; measure intervals at a subscriber.
    The floors after it: `jitter_n` bare 2.5 ms sleeps and a `hop_s` bare bus hop."""
    prof = load_profile(PROFILES / "step_pid.yaml", [f"duration_s={duration_s}"])
    run_dir = Path(tempfile.mkdtemp(prefix="rig-bench-replay-"))
    fly(prof, run_dir, "lockstep", analyze=False)
    rec = load_recording(run_dir, topics=["sim/state"])
    expected = np.diff(rec.log_times["sim/state"]).astype(float) / 1e6
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: list[int] = []
    with open_router("rb", [ep]) as router, Bus("rb", "probe", connect=[ep]) as probe:
        inbox = probe.subscribe_raw("sim/state")  # stamped with the receive time on arrival
        time.sleep(0.5)
        done = threading.Event()

        def collect() -> None:
            while not done.is_set():
                try:
                    got.append(inbox.get(timeout=0.1).recv_ns)
                except queue.Empty:
                    continue

        th = threading.Thread(target=collect, daemon=True)
        th.start()
        st = replay_bus(run_dir / "run.mcap", router, topics=["sim/state"])
        time.sleep(0.5)
        done.set()
        th.join(timeout=2)
    floor = sleep_jitter(jitter_n)
    hop = bus_hop(hop_s)
    recv = np.diff(np.asarray(got, dtype=float)) / 1e6
    n = min(len(recv), len(expected))
    ierr = np.abs(recv[:n] - expected[:n])
    result = {"messages_sent": st.messages, "messages_received": len(got),
              "sender_interval_error_p50_ms": st.interval_error_p50_ms,
              "sender_interval_error_p99_ms": st.interval_error_p99_ms,
              "subscriber_interval_error_p50_ms": float(np.percentile(ierr, 50)),
              "subscriber_interval_error_p99_ms": float(np.percentile(ierr, 99)),
              "budget_p99_ms": 1.0, **floor, **hop}
    _print(result, [
        ("messages sent / received", f"{st.messages} / {len(got)}"),
        ("interval error at the sender p50 / p99",
         f"{st.interval_error_p50_ms:.3f} / {st.interval_error_p99_ms:.3f} ms"),
        ("interval error at a subscriber p50 / p99",
         f"{result['subscriber_interval_error_p50_ms']:.3f} / {result['subscriber_interval_error_p99_ms']:.3f} ms "
         "(budget p99 < 1 ms)"),
        *_floor_rows(floor, hop),
    ])
    _write(out, "bench_replay.json", result)
    return result


def _children_cpu_s() -> float:
    """User + system CPU of the finished child processes so far."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def bench_lockstep(out: Path | None = None, repeats: int = 5, profile: str = "step_mpc") -> dict[str, Any]:
    """Lockstep speed: a 20 s step_mpc flight with recording, beside its limit measured in the
    same run (the plant alone: the same MuJoCo model stepped with no controller, no messages
    and no recording), and `rig up --lockstep` end to end (start-up and summary included)."""
    prof = load_profile(PROFILES / f"{profile}.yaml")
    tmp = Path(tempfile.mkdtemp(prefix="rig-bench-lockstep-"))
    fly(prof, tmp / "warm", "lockstep", analyze=False)  # builds the model once, warms caches
    plant_s, flight_s, up_s = [], [], []
    cpu: dict[str, list[float]] = {"plant": [], "flight": [], "up": []}  # CPU s: a shared machine's wall is not
    n = round(prof.duration_s * prof.nodes.sim.physics_hz)
    for i in range(repeats):
        plant = build_plant(prof)
        cmd = np.full(4, plant.hover_cmd)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            plant.step(cmd)
        plant_s.append(time.perf_counter() - t0)
        cpu["plant"].append(time.process_time() - c0)
        c0 = time.process_time()
        flight_s.append(fly(prof, tmp / f"f{i}", "lockstep", analyze=False).wall_s)
        cpu["flight"].append(time.process_time() - c0)  # with its start-up (model load, MPC set-up)
        t0, c0 = time.perf_counter(), _children_cpu_s()
        subprocess.run([sys.executable, "-m", "rig.cli", "up", str(PROFILES / f"{profile}.yaml"),
                        "--lockstep", "--quiet", "--out", str(tmp / "up")], check=True,
                       capture_output=True, cwd=REPO_ROOT)
        up_s.append(time.perf_counter() - t0)
        cpu["up"].append(_children_cpu_s() - c0)
    med = {k: float(np.median(v)) for k, v in (("plant", plant_s), ("flight", flight_s), ("up", up_s))}
    mcpu = {k: float(np.median(v)) for k, v in cpu.items()}
    sim_s = prof.duration_s
    result = {"profile": profile, "sim_s": sim_s, "repeats": repeats,
              "plant_alone_wall_s": plant_s, "flight_wall_s": flight_s, "rig_up_wall_s": up_s,
              "plant_alone_x_realtime": sim_s / med["plant"], "flight_x_realtime": sim_s / med["flight"],
              "flight_over_plant": med["flight"] / med["plant"], "rig_up_median_s": med["up"],
              "cpu_s": cpu, "cpu_median_s": mcpu}
    _print(result, [
        (f"{profile}, {sim_s:g} s of sim time, median of {repeats}", ""),
        ("plant alone (MuJoCo model, hover command)",
         f"{med['plant']:.3f} s = {result['plant_alone_x_realtime']:.0f}x real time (CPU {mcpu['plant']:.3f} s)"),
        ("lockstep flight (cores + compute model + MCAP)",
         f"{med['flight']:.3f} s = {result['flight_x_realtime']:.0f}x real time "
         f"({result['flight_over_plant']:.1f}x the plant alone; CPU {mcpu['flight']:.3f} s with its set-up)"),
        ("rig up --lockstep end to end (start, fly, summary)", f"{med['up']:.2f} s (CPU {mcpu['up']:.2f} s)"),
    ])
    _write(out, "bench_lockstep.json", result)
    return result


def run_script(name: str, args: list[str]) -> int:
    """A benchmarks/ script with this checkout's rig first on its path (installed or not)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")]))}
    return subprocess.call([sys.executable, str(REPO_ROOT / "benchmarks" / name), *args], env=env)


def _print(result: dict[str, Any], rows: list[tuple[str, str]]) -> None:
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


def _write(out: Path | None, name: str, result: dict[str, Any]) -> None:
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(json.dumps(result, indent=2))
        print(f"written: {out / name}")
