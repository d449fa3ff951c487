"""Floors for the real-time pipeline, measured after a run on what the run recorded.

    floor = pipeline_floor(run_dir, duration_s=10.0)   # the bus alone: {"sim": %, "fc": %, ...}
    hot = fc_step_hot(run_dir)                          # the fc core's step in a hot loop, us

`rig bench rig` measures sim + fc + monitor + recorder %CPU in a real run. This is the part
of it that is the bus alone: one process per node, each with one Zenoh session through a
router, as the node has. Each puts its topics at the rates the run recorded (its real
messages, taken from the run's recording, so sizes and encoding are the rig's) and takes its
subscriptions as the node does: the fc wakes on every state (nodes/fc.py), the sim on its
4 ms state period (nodes/sim.py), the monitor and the recorder every 20 ms (they drain).
Nothing else: no physics, no cascade, no MCAP, no /proc sampling. The node logic's share of
the pipeline is the run's %CPU minus this.

The companion runs too (its setpoints and stats are on the bus) but is not counted, as in
`rig bench rig`. The router here is a plain one: no authentication or access control,
whose cost is the router's, which no pipeline figure counts.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader

from rig import registry
from rig.bus import free_port, open_router
from rig.cores.fc import FcCore, FcInputs
from rig.paths import REPO_ROOT
from rig.profile import load_profile
from rig.record import load_recording
from rig.sysinfo import process_cpu_ns

PIPELINE = ("sim", "fc", "monitor", "recorder")
SUBSCRIPTIONS: dict[str, list[str]] = {r: list(registry.node(r).subscribes) for r in registry.RIG_NODES}
"""What each node subscribes to (rig/registry.py); the typed ones decode as the nodes do, the
patterns (the monitor's */heartbeat, the recorder's **) raw."""

WAKE = {r: registry.node(r).wake for r in registry.RIG_NODES}


def _messages(run_dir: Path) -> tuple[dict[str, bytes], dict[str, float]]:
    """The last payload of every topic in the run's recording and each topic's mean rate."""
    last: dict[str, bytes] = {}
    times: dict[str, list[int]] = defaultdict(list)
    with open(run_dir / "run.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            topic = channel.topic
            if topic.startswith(("viz/", "_quarantine/", "rig/")) or topic == "ctl":
                continue  # the 3D scene is the recorder's own; the launcher is not a node
            last[topic] = message.data
            times[topic].append(message.log_time)
    rates = {t: (len(v) - 1) / ((v[-1] - v[0]) / 1e9) for t, v in times.items()
             if len(v) > 1 and v[-1] > v[0]}
    return {t: last[t] for t in rates}, rates


def pipeline_floor(run_dir: Path, duration_s: float = 10.0, warm_s: float = 2.0) -> dict[str, Any]:
    """Mean %CPU (100 % = one core) of each node's bare bus traffic, over `duration_s` after
    `warm_s` of connection set-up, at the message rates recorded in `run_dir/run.mcap`."""
    payloads, rates = _messages(run_dir)
    roles: dict[str, dict[str, Any]] = {r: {"pubs": {}} for r in (*PIPELINE, "companion")}
    for topic, rate in rates.items():
        owner = registry.publisher_of(topic)
        if owner in roles:
            roles[owner]["pubs"][topic] = [rate, payloads[topic].decode()]
    ep = f"tcp/127.0.0.1:{free_port()}"
    ns = f"floor{int(time.time() * 1000) % 10**8}"
    tmp = Path(tempfile.mkdtemp(prefix="rig-bench-floor-"))
    procs: dict[str, subprocess.Popen[bytes]] = {}
    with open_router(ns, [ep]):
        try:
            for role, spec in roles.items():
                spec.update(ns=ns, ep=ep, role=role, subs=SUBSCRIPTIONS[role], wake=WAKE[role],
                            run_s=warm_s + duration_s + 1.0)
                (tmp / f"{role}.json").write_text(json.dumps(spec))
                procs[role] = subprocess.Popen([sys.executable, "-m", "rig.benchprocs.floor_role",
                                                str(tmp / f"{role}.json")], cwd=REPO_ROOT)
            time.sleep(warm_s)
            t0, c0 = time.monotonic(), _cpu_s(procs)
            time.sleep(duration_s)
            t1, c1 = time.monotonic(), _cpu_s(procs)
            codes = {r: p.wait(timeout=30) for r, p in procs.items()}
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
    cpu = {r: 100.0 * (c1[r] - c0[r]) / (t1 - t0) for r in PIPELINE}
    return {"floor_cpu_percent_per_node": cpu, "floor_cpu_percent_pipeline": sum(cpu.values()),
            "floor_msgs_per_s": sum(rates.values()), "floor_exit_codes": codes,
            "floor_duration_s": duration_s}


def _cpu_s(procs: dict[str, subprocess.Popen[bytes]]) -> dict[str, float]:
    """Each process's CPU time so far, s, from its sched clock (ns resolution). psutil's
    cpu_times() are clock ticks, which a light role (the monitor: ~25 ms of CPU in 1.5 s,
    in bursts of tens of us) can read as 0 when its bursts miss the ticks."""
    out = {}
    for role, p in procs.items():
        ns = process_cpu_ns(p.pid)
        if ns is None:
            raise RuntimeError(f"pipeline floor: the {role} role's process ended early (exit {p.poll()})")
        out[role] = ns / 1e9
    return out


def fc_step_hot(run_dir: Path, repeats: int = 3) -> dict[str, float]:
    """The fc core's step time (us) on the run's own states, payload samples and setpoints,
    replayed into a fresh `FcCore` in a tight loop, where its code and data stay in cache.
    The fc node logs the same step's time as it ran in the run ("core step: ..."): the ratio
    of the two is what running cold, woken once per state, costs."""
    prof = load_profile(run_dir / "profile.yaml")
    rec = load_recording(run_dir, topics=["sim/state", "sim/payload", "fc/setpoint"])
    events = sorted((t, k, i) for k, topic in enumerate(("sim/payload", "fc/setpoint", "sim/state"))
                    for i, t in enumerate(rec.log_times.get(topic, [])))
    states, payloads, sps = rec.get("sim/state"), rec.get("sim/payload"), rec.get("fc/setpoint")
    seq: list[FcInputs] = []
    payload, pending = None, []
    for _, k, i in events:  # the fc's inputs in arrival order, as nodes/fc.py takes them
        if k == 0:
            payload = payloads[i]
        elif k == 1:
            pending.append(sps[i])
        else:
            seq.append(FcInputs(states[i], payload, pending))
            pending = []
    times: list[float] = []
    for _ in range(repeats):
        core = FcCore(prof)
        for inp in seq:
            t0 = time.perf_counter_ns()
            core.step(inp)
            times.append((time.perf_counter_ns() - t0) / 1e3)
    p = np.percentile(times, [50, 99]) if times else [math.nan, math.nan]
    return {"fc_step_hot_p50_us": float(p[0]), "fc_step_hot_p99_us": float(p[1]), "fc_step_hot_n": len(times)}

__all__ = ["PIPELINE", "fc_step_hot", "pipeline_floor"]
