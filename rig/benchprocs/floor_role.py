"""One node's bare bus traffic for the pipeline floor (rig/bench_floor.py): the node's own
publications at the run's recorded rates and its subscriptions, drained, with no node logic.

    python -m rig.benchprocs.floor_role SPEC.json

SPEC: {"ns", "role", "ep", "run_s", "wake": "state" | "tick" | other,
       "pubs": {topic: [rate_hz, payload_json]}, "subs": [pattern, ...]}.
It wakes as its node does: on every state (the fc), every 4 ms (the sim's state tick) or
every 20 ms.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

from rig.bus import Bus
from rig.messages import decoder_for
from rig.registry import CONTROL_TOPICS as CONTROL
from rig.registry import type_for_topic


def run(spec: dict[str, Any]) -> None:
    with Bus(spec["ns"], spec["role"], connect=[spec["ep"]]) as bus:
        pubs = []
        for topic, (rate, payload) in spec["pubs"].items():
            t = type_for_topic(topic)
            pubs.append([bus.publisher(topic, t, control=topic in CONTROL),
                         decoder_for(t).decode(payload.encode()), 1e9 / rate, 0.0])
        typed, raw = [], []
        for pattern in spec["subs"]:
            t = type_for_topic(pattern)
            if t is None:
                raw.append(bus.subscribe_raw(pattern))
            else:
                typed.append(bus.subscribe(pattern, t, maxsize=64))
        wake = spec["wake"]
        first = typed[0] if typed else None
        t0 = time.monotonic_ns()
        end = t0 + int(spec["run_s"] * 1e9)
        next_ns = t0
        for p in pubs:
            p[3] = t0
        while True:
            now = time.monotonic_ns()
            if now >= end:
                break
            if wake == "state":  # the fc: on every state
                first.wait(timeout=0.1)
            else:
                next_ns += 4_000_000 if wake == "tick" else 20_000_000
                time.sleep(max(0.0, (next_ns - time.monotonic_ns()) / 1e9))
            for s in typed[1:] if wake == "state" else typed:
                s.drain()
            for r in raw:
                while not r.empty():
                    r.get_nowait()
            now = time.monotonic_ns()
            for p in pubs:  # every topic at its recorded rate
                while p[3] <= now:
                    p[0].put(p[1])
                    p[3] += p[2]


if __name__ == "__main__":
    with open(sys.argv[1]) as f:
        run(json.load(f))
