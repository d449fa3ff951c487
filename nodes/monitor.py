"""monitor node: %CPU, %RAM, RSS, threads and context switches of every node, and the host.

Nodes are found by their heartbeats (which carry pid and host); the monitor samples the ones
on its own host at `nodes.monitor.rate_hz` (thesis: 50 Hz), and itself.
"""

from __future__ import annotations

import os
from collections import deque
import socket
import time

import psutil

from rig.clock import Ticker
from rig.messages import Heartbeat, HostStats, ProcessStats
from rig.node import NodeContext, run_node
from rig.sysinfo import process_cpu_ns


CPU_WINDOW_S = 0.2
"""%CPU is CPU time over the last 0.2 s of wall time (a sliding window, updated every sample).
The kernel updates a task's run time in lumps (at context switches and ticks), so a 20 ms
window would read 0 % or several hundred %; 0.2 s keeps the 50 Hz sampling and makes each
value meaningful. The run's mean %CPU is the same either way."""


class _Tracked:
    def __init__(self, name: str, pid: int) -> None:
        self.name = name
        self.proc = psutil.Process(pid)
        self.history: deque[tuple[int, int]] = deque()  # (wall ns, cpu ns)


def sample(t: _Tracked, total_mem: int) -> ProcessStats | None:
    """One sample of a process; None once it has gone."""
    try:
        with t.proc.oneshot():
            mem = t.proc.memory_info()
            ctx = t.proc.num_ctx_switches()
            threads = t.proc.num_threads()
        cpu_ns = process_cpu_ns(t.proc.pid)
    except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
        return None
    now = time.monotonic_ns()
    cpu_pct = 0.0
    if cpu_ns is not None:
        t.history.append((now, cpu_ns))
        while len(t.history) > 2 and now - t.history[1][0] >= CPU_WINDOW_S * 1e9:
            t.history.popleft()
        w0, c0 = t.history[0]
        if now > w0:
            cpu_pct = 100.0 * (cpu_ns - c0) / (now - w0)
    return ProcessStats(node=t.name, pid=t.proc.pid, cpu_percent=cpu_pct,
                        ram_percent=100.0 * mem.rss / total_mem, rss_bytes=mem.rss,
                        threads=threads, ctx_voluntary=ctx.voluntary, ctx_involuntary=ctx.involuntary)


def run(ctx: NodeContext) -> None:
    host = socket.gethostname()
    beats = ctx.bus.subscribe("*/heartbeat", Heartbeat, maxsize=256)
    pubs = {}
    host_pub = ctx.bus.publisher("monitor/host", HostStats)
    total_mem = psutil.virtual_memory().total
    tracked: dict[str, _Tracked] = {"monitor": _Tracked("monitor", os.getpid())}
    psutil.cpu_percent(percpu=True)
    ticker = Ticker(1.0 / ctx.profile.nodes.monitor.rate_hz)
    ctx.bus.announce()
    host_every = max(1, round(ctx.profile.nodes.monitor.rate_hz / 10))  # host at ~10 Hz
    k = 0
    while not ctx.stopping:
        ticker.wait()
        for hb in beats.drain():
            if hb.host == host and hb.node not in tracked and hb.pid > 0:
                try:
                    tracked[hb.node] = _Tracked(hb.node, hb.pid)
                except psutil.NoSuchProcess:
                    pass
        for name, t in list(tracked.items()):
            stats = sample(t, total_mem)
            if stats is None:
                del tracked[name]
                continue
            pub = pubs.get(name)
            if pub is None:
                pub = pubs[name] = ctx.bus.publisher(f"monitor/{name}", ProcessStats)
            pub.put(stats)
        if k % host_every == 0:
            per = psutil.cpu_percent(percpu=True)
            host_pub.put(HostStats(cpu_percent=sum(per) / max(1, len(per)), per_cpu=per,
                                   load1=os.getloadavg()[0], mem_percent=psutil.virtual_memory().percent,
                                   cores=len(per)))
        k += 1
        ctx.beat()


def main() -> None:
    run_node("monitor", run)


if __name__ == "__main__":
    main()
