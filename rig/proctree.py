"""A process and its descendants sampled as one: the companion program's cost (psutil).

    tree = ProcessTree(pid)                 # the root: e.g. the companion node
    cpu_ns, rss, threads, vol, invol, lead = tree.sample(include_root=False)

The monitor measures a node by its pid; a user's companion program (`nodes.companion.command`,
rig/external.py) runs as the companion node's child and may start children of its own
(MAVSDK-Python's mavsdk_server, a ROS launch), so its cost is the whole tree below the node.
The tree is re-read every REFRESH_S (psutil scans /proc for children: too dear at 50 Hz).
A child that exits keeps the CPU time it used (`gone_ns`), so the total never goes back.
"""

from __future__ import annotations

import time

import psutil

from rig.sysinfo import process_cpu_ns

REFRESH_S = 1.0


class ProcessTree:
    def __init__(self, pid: int) -> None:
        self.root = psutil.Process(pid)
        self.members: list[psutil.Process] = []
        self.last_cpu: dict[int, int] = {}
        self.gone_ns = 0
        self._refreshed = 0.0

    def _refresh(self, include_root: bool) -> None:
        now = time.monotonic()
        if now - self._refreshed < REFRESH_S and self.members:
            return
        self._refreshed = now
        kids = self.root.children(recursive=True)
        self.members = ([self.root] if include_root else []) + kids

    def sample(self, include_root: bool = False) -> tuple[int, int, int, int, int, int]:
        """(cpu_ns, rss_bytes, threads, ctx_voluntary, ctx_involuntary, lead pid) of the tree."""
        self._refresh(include_root)
        rss = threads = vol = invol = 0
        seen: dict[int, int] = {}
        for p in self.members:
            try:
                with p.oneshot():
                    mem = p.memory_info()
                    ctx = p.num_ctx_switches()
                    threads += p.num_threads()
                cpu = process_cpu_ns(p.pid)
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                continue
            if cpu is None:
                continue
            seen[p.pid] = cpu
            rss += mem.rss
            vol += ctx.voluntary
            invol += ctx.involuntary
        for pid, cpu in self.last_cpu.items():
            if pid not in seen:
                self.gone_ns += cpu  # exited: its CPU time stays counted
        self.last_cpu = seen
        lead = self.members[0].pid if self.members else self.root.pid
        return self.gone_ns + sum(seen.values()), rss, threads, vol, invol, lead
