"""Progress watchdog: a node whose loop stops (SIGSTOP, a deadlock, a livelock in C) is
flagged, even though its process is alive and its liveliness token stays.

    dog = Watchdog(stall_limits(profile, nodes), now=time.monotonic())
    dog.beat(role_of_key(key, ns), hb.ticks, now)   # every heartbeat, by the key it came on
    for name, silent_s in dog.check(now, alive):
        ...                                # a stall: event, exit 3

Each node counts its loop's passes (`ctx.beat()`, rig/node.py) and publishes the count in
its heartbeat at 5 Hz. A node is stalled when the count has not moved for longer than its
limit: `STALL_LIMIT_S` (5 heartbeat periods), or 5 of the node's own periods when those
are longer (a 1 s companion Ts, a 1 Hz monitor). When the launcher itself was not scheduled
for a while (this VM's vCPUs stall for 0.1-0.3 s at times), it cannot tell who stalled, so
it starts every node's clock again instead of blaming the first one it looks at.

A heartbeat counts for the node whose key it arrived on (`role_of_key`), never for the name
written inside it: the router lets each role put only on its own keys (rig/access.py), so
the key is authenticated and the name is not (the companion's credentials can write
"monitor" in a heartbeat, but only on companion/heartbeat). A monitor on a tagged host
(`--host-tag b`: monitor_b/heartbeat) is the monitor.
"""

from __future__ import annotations

from typing import Any

STALL_LIMIT_S = 1.0
"""No progress for this long is a stall (5 heartbeat periods of 0.2 s)."""

PERIODS = 5
"""A node with a period longer than STALL_LIMIT_S / PERIODS gets PERIODS of its own periods."""

RECORDER_LIMIT_S = 3.0
"""The recorder is off the control path: the router drops what a stopped recorder cannot
take, and it counts what it missed as seq gaps (rig/access.py). Its stall is a failure only
past the Zenoh lease (3 s), after which its link would be closed anyway."""

SELF_LATE_S = 0.25
"""A gap this long between the launcher's own checks means the launcher was stalled."""


def role_of_key(key: str, ns: str) -> str:
    """The role a sample's key belongs to: `rig/<ns>/<role>/...` -> role ('' if not ours);
    `monitor_<tag>` -> monitor."""
    prefix = f"rig/{ns}/"
    if not key.startswith(prefix):
        return ""
    role = key[len(prefix):].split("/", 1)[0]
    return "monitor" if role.startswith("monitor_") else role


def stall_limits(profile: Any, nodes: tuple[str, ...] | list[str]) -> dict[str, float]:
    """Each node's limit, s, from the periods of its loop (rig/profile.py)."""
    n = profile.nodes
    period = {
        "sim": 0.1 / n.sim.time_scale,  # it beats with its 10 Hz sim/clock
        "fc": 0.2,  # it waits for a state with a 0.2 s timeout
        "companion": n.companion.ts_s,
        "monitor": 1.0 / n.monitor.rate_hz,
        "recorder": 0.02,
    }
    floor = {"recorder": RECORDER_LIMIT_S}
    return {name: max(floor.get(name, STALL_LIMIT_S), PERIODS * period.get(name, 0.0)) for name in nodes}


class Watchdog:
    """Who has made no progress for longer than their limit (launcher wall clock, s)."""

    def __init__(self, limits: dict[str, float], now: float) -> None:
        self.limits = dict(limits)
        self._ticks: dict[str, int | None] = {name: None for name in limits}
        self._since: dict[str, float | None] = {name: now for name in limits}
        self._checked = now
        self.flagged: set[str] = set()

    def beat(self, node: str, ticks: int, now: float) -> None:
        """A heartbeat from `node` carrying its tick count."""
        if node not in self.limits:
            return
        if ticks != self._ticks[node]:
            self._ticks[node] = ticks
            self._since[node] = now

    def restarted(self, node: str) -> None:
        """`node` was started again: not watched until its first heartbeat."""
        if node in self.limits:
            self._ticks[node] = None
            self._since[node] = None
            self.flagged.discard(node)

    def check(self, now: float, alive: set[str] | None = None) -> list[tuple[str, float]]:
        """(node, seconds without progress) for each newly stalled node among `alive`."""
        late = now - self._checked > SELF_LATE_S
        self._checked = now
        if late:  # we were not looking: nobody can be blamed for what we did not see
            for name, since in self._since.items():
                if since is not None:
                    self._since[name] = now
            return []
        out = []
        for name, since in self._since.items():
            if since is None or name in self.flagged or (alive is not None and name not in alive):
                continue
            silent = now - since
            if silent > self.limits[name]:
                self.flagged.add(name)
                out.append((name, silent))
        return out
