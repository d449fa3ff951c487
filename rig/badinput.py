"""Bad input: counting what a node dropped and why, and reporting it as a `bad_input` event.

    reporter = BadInputReporter(ctx)
    reporter.maybe(lambda: bad_input_report(ctx.bus, {"fc/actuators": gate.rejected}), t_ns)

`bad_input_report` merges the bus's per-topic drop reasons (malformed, stale_seq,
seq_implausible: rig/bus.py) with a node's own checks; the summary reads the last report of
each node. `SeqGate` (rig/seqgate.py) is the one seq gate, used by the bus and the recorder.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

from rig.seqgate import SeqGate  # noqa: F401 - the one gate (rig/seqgate.py), re-exported


def bad_input_report(bus: Any, node_rejects: dict[str, dict[str, int]]) -> dict[str, dict[str, int]]:
    """Per subscribed key: {reason: count} of dropped messages (bus decode + node checks)."""
    out: dict[str, dict[str, int]] = {}
    for topic, reasons in bus.bad_reasons().items():
        for r, n in reasons.items():
            out.setdefault(topic, {})[r] = n
    for topic, reasons in node_rejects.items():
        for r, n in reasons.items():
            if n:
                out.setdefault(topic, {})[r] = out.get(topic, {}).get(r, 0) + n
    return out


class BadInputReporter:
    """Publishes `<node>/event` kind "bad_input" (detail: JSON {key: {reason: n}}) when the
    counts changed, at most every `every_s`, and once more at the end (`force`)."""

    def __init__(self, ctx: Any, every_s: float = 2.0) -> None:
        self.ctx = ctx
        self.every_s = every_s
        self._checked = 0.0
        self._sent: dict[str, dict[str, int]] = {}

    def maybe(self, counts: Callable[[], dict[str, dict[str, int]]], stamp_ns: int = 0,
              force: bool = False) -> None:
        """Call in the node's loop: at most every `every_s` (always with `force`) `counts()`
        is built and, if it changed, published. Lazy, so a 250 Hz loop pays nothing between."""
        now = time.monotonic()
        if not force and now - self._checked < self.every_s:
            return
        self._checked = now
        counts = counts()
        if counts == self._sent:
            return
        self._sent = {k: dict(v) for k, v in counts.items()}
        self.ctx.event("bad_input", json.dumps(counts, sort_keys=True), stamp_ns=stamp_ns)


def bad_input_from_events(events: list[Any]) -> dict[str, dict[str, dict[str, int]]]:
    """The last `bad_input` report of each node: {node: {key: {reason: count}}}."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for e in events:
        if getattr(e, "kind", "") == "bad_input":
            try:
                out[e.node] = json.loads(e.detail)
            except ValueError:
                pass
    return out
