"""monitor node: %CPU, %RAM, RSS, threads and context switches of every node, and the host.

Nodes are found by their heartbeats (which carry pid and host). The monitor samples a node
only if the heartbeat is trustworthy: its `node` field matches its key (`<node>/heartbeat`),
and its pid is a `nodes.<node>` process on this host *and in this monitor's network
namespace* -- so with the companion on a second host (or network namespace), each host's
monitor samples its own processes and never the other's. Untrusted heartbeats are dropped
and counted (`monitor/event` "bad_input").

Multi-host: a second monitor on the same rig names itself `monitor_<tag>` (environment
`RIG_HOST_TAG`, or automatically `monitor_<netns inode>` when /proc/1/ns/net is readable
and differs from ours; in a container it is not, so set RIG_HOST_TAG) for its heartbeat
(`monitor_<tag>/heartbeat`), its own stats
(`monitor/monitor_<tag>`) and its host stats (`monitor_<tag>/host`), so two monitors never
publish on the same key. Its liveliness token stays `alive/monitor` (what `rig up` waits for).
"""

from __future__ import annotations

import os
import socket
import time
from collections import deque

import msgspec
import psutil

from rig import registry
from rig.badinput import BadInputReporter, bad_input_report
from rig.clock import Ticker
from rig.messages import Heartbeat, HostStats, ProcessStats, decoder_for
from rig.node import NodeContext, run_node
from rig.sysinfo import process_cpu_ns

KNOWN_NODES = registry.PROCESS_NODES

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


def _netns(pid: int | str) -> str | None:
    try:
        return os.readlink(f"/proc/{pid}/ns/net")
    except OSError:
        return None


def host_tag() -> str:
    """'' on the main host; a tag for a monitor on a second host / network namespace."""
    tag = os.environ.get("RIG_HOST_TAG", "").strip()
    if tag:
        return "".join(c if c.isalnum() else "_" for c in tag)
    mine, init = _netns("self"), _netns(1)
    if mine and init and mine != init:
        return mine.strip("net:[]")
    return ""


def trusted(hb: Heartbeat, key_node: str, host: str, netns: str | None) -> str:
    """'' if the heartbeat may be sampled, else why not."""
    base = hb.node.split("_", 1)[0] if hb.node.startswith("monitor_") else hb.node
    if hb.node != key_node:
        return "node_mismatch"
    if base not in KNOWN_NODES:
        return "unknown_node"
    if hb.host != host or hb.pid <= 0:
        return "other_host"
    if _netns(hb.pid) != netns:
        return "other_host"  # another network namespace (or gone)
    try:
        cmd = " ".join(psutil.Process(hb.pid).cmdline())
    except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
        return "no_process"
    if f"nodes.{base}" not in cmd:
        return "not_a_node"
    return ""


def run(ctx: NodeContext) -> None:
    host = socket.gethostname()
    netns = _netns("self")
    tag = host_tag()
    me = f"monitor_{tag}" if tag else "monitor"
    if tag:  # heartbeats under our own key from now on (the first one went out as "monitor")
        ctx.name = me
        ctx._heartbeat = None
    prefix = f"rig/{ctx.ns}/"
    beats = ctx.bus.subscribe_raw("*/heartbeat")
    hb_decoder = decoder_for(Heartbeat)
    pubs = {}
    host_pub = ctx.bus.publisher(f"{me}/host" if tag else "monitor/host", HostStats)
    total_mem = psutil.virtual_memory().total
    tracked: dict[str, _Tracked] = {me: _Tracked(me, os.getpid())}
    untrusted: dict[str, dict[str, int]] = {}
    reporter = BadInputReporter(ctx)
    psutil.cpu_percent(percpu=True)
    ticker = Ticker(1.0 / ctx.profile.nodes.monitor.rate_hz)
    ctx.bus.announce()
    host_every = max(1, round(ctx.profile.nodes.monitor.rate_hz / 10))  # host at ~10 Hz
    k = 0
    while not ctx.stopping:
        ticker.wait()
        while not beats.empty():
            raw = beats.get_nowait()
            topic = raw.key.removeprefix(prefix)
            key_node = topic.split("/", 1)[0]
            try:
                hb = hb_decoder.decode(raw.payload)
                hb.validate()
            except (msgspec.DecodeError, msgspec.ValidationError, ValueError, TypeError):
                r = untrusted.setdefault(topic, {})
                r["malformed"] = r.get("malformed", 0) + 1
                continue
            if hb.node in tracked or hb.node == me:
                continue
            why = trusted(hb, key_node, host, netns)
            if why == "other_host":
                continue  # another host's node: its own monitor samples it
            if why:
                r = untrusted.setdefault(topic, {})
                r[why] = r.get(why, 0) + 1
                continue
            try:
                tracked[hb.node] = _Tracked(hb.node, hb.pid)
            except psutil.NoSuchProcess:
                pass
        # Sample every process first, then publish back to back: a put into an idle
        # session wakes zenoh's sender thread, and interleaving puts with sampling woke it
        # once per node (40 % of the monitor's own CPU was in Publisher.put).
        samples = []
        for name, t in list(tracked.items()):
            stats = sample(t, total_mem)
            if stats is None:
                del tracked[name]
            else:
                samples.append((name, stats))
        for name, stats in samples:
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
        if k % 25 == 0:
            reporter.maybe(lambda: _bad(untrusted, ctx))
    reporter.maybe(lambda: _bad(untrusted, ctx), force=True)


def _bad(untrusted: dict[str, dict[str, int]], ctx: NodeContext) -> dict[str, dict[str, int]]:
    return bad_input_report(ctx.bus, untrusted)


def main() -> None:
    run_node("monitor", run)


if __name__ == "__main__":
    main()
