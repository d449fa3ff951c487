"""Bad input on the bus: a bounded fuzzer, and the bad-input accounting the nodes report.

    python -m rig.fuzz --run-dir recordings/<run> -n 10000 --rate 800 --seed 1

opens a Bus client on the run's router (endpoint and namespace read from the run's node
logs, credentials from the run's `secrets/fuzz.json`; or given with --connect/--ns and
$RIG_ZENOH_CREDENTIALS) and publishes N bad messages round-robin over every
subscribed key, at most `rate` per second:

    sim/state  sim/payload  fc/actuators  fc/setpoint  fc/odometry  ctl
    <node>/heartbeat (every node)  monitor/<node>, monitor/host

Kinds (each message is one of them, chosen by a seeded generator):
- `random_bytes`   0-512 random bytes
- `bad_json`       truncated / unbalanced / not an object / invalid UTF-8 / NaN literal / deep nesting
- `wrong_types`    a well-formed message with one field of the wrong type
- `non_finite`     a number that decodes to +-inf (1e999)
- `absurd`         right types, absurd values (1e30, negative seq, wrong lengths, motor
                   commands outside [0, 1], un-normalized quaternions, 10k-character strings)
                   with a random seq in [2^40, 2^53)
- `oversize`       a 256 KiB payload (a real message plus padding)
- `replay`         a real message captured from the bus 0.5-3 s earlier, republished verbatim
                   (stale seq, stale stamp)
- `future_seq`     a real message with seq (and state_seq) pushed 2^40 ahead

What is *not* generated, on purpose: a well-formed, in-range message with exactly the next
seq (a forged command). No content check can tell that from the real publisher; keeping it
out is authentication's job: every run's router takes only the run's roles and lets each put
only its own keys (rig/access.py, tests/test_security.py, tests/test_hijack.py). The fuzzer
itself uses the run's `fuzz` role, which may put anywhere.

How nodes treat them (the "stale or replayed seq" decision):
- bus: malformed / non-finite / wrong length / negative seq -> dropped, counted per key
  (`Subscription.bad`);
- sim (fc/actuators): values outside [0, 1], no/stale/future `state_seq` -> dropped,
  counted by reason; the last good command stays applied;
- recorder: everything is recorded, but a message that does not decode, does not validate,
  or whose seq is not plausible for its topic (not newer than the last one, or more than
  1e6 ahead; a restart back to seq 0 with a newer `sent_ns` is allowed for restartable
  publishers) goes to the channel `_quarantine/<topic>` (first 64 KiB), so the analysis
  sees only the real stream and seq-gap accounting stays exact;
- monitor (*/heartbeat): a heartbeat is only trusted if its `node` matches its key and its
  pid is a `nodes.<node>` process in the monitor's own network namespace.
Nodes report what they dropped as a `<node>/event` of kind `bad_input` whose detail is JSON
`{key: {reason: count}}` (at most every 2 s when it changed, and once at the end).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig import registry
from rig.badinput import (  # noqa: F401 - re-exported: the fuzzer's bad-input report lives in rig/badinput.py
    BadInputReporter,
    SeqGate,
    bad_input_from_events,
    bad_input_report,
)
from rig.bus import Bus
from rig.errors import RigError
from rig.messages import decoder_for
from rig.registry import type_for_topic

NODES = registry.RIG_NODES
FUZZ_KEYS: tuple[str, ...] = (
    *sorted(registry.CONTROL_TOPICS), "ctl",  # what the control path subscribes to, and start/stop
    *(f"{n}/heartbeat" for n in NODES), *(f"monitor/{n}" for n in NODES), "monitor/host",
)
"""Every key a node subscribes to, concretely (rig/registry.py's patterns, one key per node)."""
KINDS = ("random_bytes", "bad_json", "wrong_types", "non_finite", "absurd", "oversize", "replay",
         "future_seq")
OVERSIZE_BYTES = 80 * 1024  # above every node's limit (64 KiB), small enough for a test


# -- bad-input accounting (used by the nodes) ----------------------------------------------
# -- message templates ----------------------------------------------------------------------
def _template(key: str) -> dict[str, Any]:
    """A well-formed message for `key` (plausible values, seq 0)."""
    base = {"stamp_ns": 1_000_000_000, "sent_ns": time.time_ns(), "seq": 1}
    v3 = [0.0, 0.0, -2.0]
    if key == "sim/state":
        body = {"position": v3, "velocity": [0.0, 0.0, 0.0], "acceleration": [0.0, 0.0, 0.0],
                "q": [1.0, 0.0, 0.0, 0.0], "angular_velocity": [0.0, 0.0, 0.0],
                "motor_thrust": [2.0, 2.0, 2.0, 2.0]}
    elif key == "sim/payload":
        body = {"swing_n": 0.0, "swing_e": 0.0, "swing_rate_n": 0.0, "swing_rate_e": 0.0,
                "position": [0.0, 0.0, -1.5]}
    elif key == "fc/actuators":
        body = {"control": [0.4, 0.4, 0.4, 0.4], "state_seq": 0}
    elif key == "fc/setpoint":
        body = {"position": [None, None, -2.0], "velocity": [0.0, 0.0, None],  # valid on PX4
                "acceleration": [None, None, None], "yaw": None}
    elif key == "fc/odometry":
        body = {"position": v3, "q": [1.0, 0.0, 0.0, 0.0], "velocity": [0.0, 0.0, 0.0],
                "angular_velocity": [0.0, 0.0, 0.0], "swing_n": 0.0, "swing_e": 0.0}
    elif key == "ctl":
        body = {"command": "start"}
    elif key.endswith("/heartbeat"):
        body = {"node": key.split("/")[0], "counter": 0, "pid": 1, "host": "fuzz"}
    elif key == "monitor/host":
        body = {"cpu_percent": 10.0, "per_cpu": [10.0, 10.0], "load1": 0.5, "mem_percent": 10.0,
                "cores": 2}
    elif key.startswith("monitor/"):
        body = {"node": key.split("/")[1], "pid": 1, "cpu_percent": 5.0, "ram_percent": 0.1,
                "rss_bytes": 1 << 20, "threads": 3, "ctx_voluntary": 0, "ctx_involuntary": 0}
    else:
        body = {}
    return {**base, **body}


def _absurd_value(v: Any, rng: np.random.Generator) -> Any:
    if isinstance(v, bool):
        return not v
    if isinstance(v, float):
        return float(rng.choice([1e30, -1e30, 1e300, -7.5, 5.0, 1e-300]))
    if isinstance(v, int):
        return int(rng.choice([-1, -(2 ** 62), 2 ** 80, 2 ** 62]))
    if isinstance(v, str):
        return "x" * 10_000 if rng.random() < 0.5 else ""
    if isinstance(v, list):
        r = rng.random()
        if r < 0.3:
            return v + [0.0] * int(rng.integers(1, 5))  # wrong length
        if r < 0.4:
            return []
        return [float(rng.choice([1e30, -1e30, 5.0, -1.0, 1e6])) if (isinstance(x, float) or x is None)
                else x for x in v]
    return v


def _wrong_type(v: Any, rng: np.random.Generator) -> Any:
    choices: list[Any] = ["text", True, [1, 2], {"a": 1}, None]
    if isinstance(v, list):
        choices = ["text", 3.0, {"a": 1}, [["nested"]], [True] * max(1, len(v))]
    elif isinstance(v, str):
        choices = [3, 1.5, ["a"], {"a": 1}]
    return choices[int(rng.integers(len(choices)))]


@dataclass
class FuzzResult:
    sent: int = 0
    bytes_sent: int = 0
    wall_s: float = 0.0
    by_key: dict[str, int] = field(default_factory=dict)
    by_kind: dict[str, int] = field(default_factory=dict)


class Fuzzer:
    """Bad messages for the rig's keys; `payload(key)` is one, chosen by a seeded generator."""

    def __init__(self, seed: int = 0, keys: tuple[str, ...] = FUZZ_KEYS,
                 kinds: tuple[str, ...] = KINDS) -> None:
        self.rng = np.random.default_rng(seed)
        self.keys = keys
        self.kinds = kinds
        self.captured: dict[str, deque[tuple[float, bytes]]] = {k: deque(maxlen=2000) for k in keys}
        self._mine: deque[int] = deque(maxlen=20000)
        self._mine_set: set[int] = set()

    def sent(self, payload: bytes) -> None:
        """Remember our own message (the session hears its own puts): never replay it."""
        if len(self._mine) == self._mine.maxlen:
            self._mine_set.discard(self._mine[0])
        h = hash(payload)
        self._mine.append(h)
        self._mine_set.add(h)

    def capture(self, key: str, payload: bytes) -> None:
        """Remember a real message (for replay / future_seq)."""
        q = self.captured.get(key)
        if q is None or len(payload) >= 65536 or hash(payload) in self._mine_set:
            return

        try:
            decoder_for(type_for_topic(key)).decode(payload).validate()
        except Exception:  # noqa: BLE001 - not a real message
            return
        q.append((time.monotonic(), payload))

    def _real(self, key: str, min_age_s: float = 0.5) -> dict[str, Any] | None:
        q = self.captured.get(key)
        if not q:
            return None
        now = time.monotonic()
        old = [p for t, p in q if now - t >= min_age_s]
        if not old:
            return None
        raw = old[int(self.rng.integers(len(old)))]
        try:
            d = json.loads(raw)
        except (ValueError, RecursionError):
            return None
        d["__raw__"] = raw
        return d if isinstance(d, dict) else None

    def payload(self, key: str, kind: str | None = None) -> tuple[str, bytes]:
        rng = self.rng
        kind = kind or self.kinds[int(rng.integers(len(self.kinds)))]
        msg = _template(key)
        fields = [k for k in msg if k not in ("sent_ns",)]
        if kind == "random_bytes":
            return kind, rng.bytes(int(rng.integers(0, 513)))
        if kind == "bad_json":
            good = json.dumps(msg).encode()
            options = [good[: int(rng.integers(1, len(good)))], b"[1, 2, 3]", b'"text"', b"{",
                       b'{"seq": }', b"null", b"\xff\xfe{\"seq\": 1}",
                       good.replace(b"0.0", b"NaN", 1), b"[" * 2000 + b"]" * 2000,
                       b"{" + b'"a": 1, ' * 50 + b"}", b""]
            return kind, options[int(rng.integers(len(options)))]
        if kind == "wrong_types":
            f = fields[int(rng.integers(len(fields)))]
            msg[f] = _wrong_type(msg[f], rng)
            return kind, json.dumps(msg).encode()
        if kind == "non_finite":
            floats = [f for f in fields if isinstance(msg[f], float)
                      or (isinstance(msg[f], list) and msg[f] and isinstance(msg[f][0], (float, type(None))))]
            text = json.dumps(msg)
            if floats:
                f = floats[int(rng.integers(len(floats)))]
                val = msg[f]
                marker = "__INF__"
                if isinstance(val, list):
                    val = list(val)
                    val[int(rng.integers(len(val)))] = marker
                else:
                    val = marker
                msg[f] = val
                text = json.dumps(msg).replace(f'"{marker}"', "1e999" if rng.random() < 0.5 else "-1e999")
            else:
                text = text.replace('"seq": 0', '"seq": 1e999')
            return kind, text.encode()
        if kind == "absurd":
            for f in fields:
                if f == "seq" or rng.random() < 0.5:
                    msg[f] = _absurd_value(msg[f], rng)
            msg["seq"] = int(rng.integers(2 ** 40, 2 ** 53))
            if key == "fc/actuators":
                msg["control"] = [float(x) for x in rng.choice([-1.0, 2.0, 1e30, -1e30, 0.5], 4)]
                if rng.random() < 0.5:  # in range, but computed from no state the sim published
                    msg["control"] = [0.9, 0.1, 0.9, 0.1]
                    msg["state_seq"] = int(rng.integers(2 ** 40, 2 ** 53))
            return kind, json.dumps(msg).encode()
        if kind == "oversize":
            msg["seq"] = int(rng.integers(2 ** 40, 2 ** 53))
            msg["padding"] = "p" * OVERSIZE_BYTES
            if key == "fc/actuators":
                msg["control"] = [1.5, 1.5, 1.5, 1.5]
            return kind, json.dumps(msg).encode()
        if kind == "replay":
            real = self._real(key)
            if real is None:
                return self.payload(key, "absurd")
            return kind, real["__raw__"]
        if kind == "future_seq":
            real = self._real(key, 0.0)
            if real is None:
                return self.payload(key, "absurd")
            real.pop("__raw__")
            real["seq"] = int(real.get("seq", 0)) + (1 << 40)
            if "state_seq" in real:
                real["state_seq"] = int(real["state_seq"]) + (1 << 40)
            return kind, json.dumps(real).encode()
        raise ValueError(f"unknown fuzz kind {kind!r}")


def run_fuzz(bus: Any, n: int, rate_hz: float, *, seed: int = 0, keys: tuple[str, ...] = FUZZ_KEYS,
             kinds: tuple[str, ...] = KINDS, warmup_s: float = 1.0) -> FuzzResult:
    """Publish `n` bad messages over `keys` at most `rate_hz` per second on an open Bus."""
    if n < 0 or rate_hz <= 0:
        raise RigError(f"fuzz: need n >= 0 and rate > 0, got n={n}, rate={rate_hz:g}")
    fz = Fuzzer(seed, keys, kinds)
    inboxes = {k: bus.subscribe_raw(k) for k in keys if k in ("sim/state", "sim/payload",
                                                                "fc/actuators", "fc/setpoint",
                                                                "fc/odometry", "sim/heartbeat",
                                                                "fc/heartbeat", "monitor/sim")}

    def pump() -> None:
        for k, q in inboxes.items():
            while not q.empty():
                fz.capture(k, q.get_nowait().payload)

    t_end = time.monotonic() + warmup_s
    while time.monotonic() < t_end:
        pump()
        time.sleep(0.05)
    res = FuzzResult()
    t0 = time.monotonic()
    batch = max(1, int(rate_hz / 100))  # 100 batches a second
    i = 0
    while i < n:
        pump()
        for _ in range(min(batch, n - i)):
            key = keys[i % len(keys)]
            kind, data = fz.payload(key)
            fz.sent(data)
            bus.put_raw(key, data)
            res.by_key[key] = res.by_key.get(key, 0) + 1
            res.by_kind[kind] = res.by_kind.get(kind, 0) + 1
            res.bytes_sent += len(data)
            i += 1
        due = t0 + i / rate_hz
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    res.sent = i
    res.wall_s = time.monotonic() - t0
    return res


_ROUTER_RE = re.compile(r"started \(pid \d+, ns (\S+), router \['([^']+)'")


def endpoint_from_run_dir(run_dir: Path, node: str = "sim") -> tuple[str, str]:
    """(namespace, router endpoint) of a running `rig up`, from a node's log."""
    log = Path(run_dir) / "logs" / f"{node}.log"
    try:
        text = log.read_text(errors="replace")
    except OSError:
        raise RigError(f"{log}: no such log (is the run started?)") from None
    m = _ROUTER_RE.search(text)
    if not m:
        raise RigError(f"{log}: no router endpoint in the log yet")
    return m.group(1), m.group(2)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m rig.fuzz", description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, help="a running rig's run directory (endpoint from its logs)")
    ap.add_argument("--connect", default="", help="router endpoint (instead of --run-dir)")
    ap.add_argument("--ns", default="", help="run namespace (with --connect)")
    ap.add_argument("-n", type=int, default=10_000, help="bad messages to publish")
    ap.add_argument("--rate", type=float, default=800.0, help="at most this many per second")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="write the FuzzResult here")
    ap.add_argument("--keys", default="", help="comma-separated keys (default: all subscribed keys)")
    ap.add_argument("--exclude", default="", help="comma-separated keys to leave alone")
    args = ap.parse_args(argv)

    try:
        creds = None  # with --connect: $RIG_ZENOH_CREDENTIALS, if set (rig/access.py)
        if args.run_dir:
            ns, ep = endpoint_from_run_dir(args.run_dir)
            creds = args.run_dir / "secrets" / "fuzz.json"  # the run's fuzz role (rig/access.py)
            creds = str(creds) if creds.is_file() else None
        elif args.connect and args.ns:
            ns, ep = args.ns, args.connect
        else:
            raise RigError("fuzz: give --run-dir, or --connect and --ns")
        with Bus(ns, "fuzz", connect=[ep], credentials=creds) as bus:
            keys = tuple(k for k in (args.keys.split(",") if args.keys else FUZZ_KEYS)
                         if k and k not in args.exclude.split(","))
            res = run_fuzz(bus, args.n, args.rate, seed=args.seed, keys=keys)
    except RigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    line = (f"fuzz: {res.sent} bad messages ({res.bytes_sent / 1e6:.1f} MB) on {len(res.by_key)} keys "
            f"in {res.wall_s:.1f} s; kinds " + ", ".join(f"{k} {v}" for k, v in sorted(res.by_kind.items())))
    print(line, flush=True)
    if args.json:
        args.json.write_text(json.dumps(res.__dict__, indent=2))


if __name__ == "__main__":
    main()
