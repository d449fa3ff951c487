"""The rig's MCAP writer (rig/mcap_lean.py under rig/record.py) against foxglove-sdk's, on the
rig's own messages (not in CI).

    python benchmarks/mcap_writers.py            # a 20 s step_mpc lockstep recording, 7 rounds

Flies step_mpc once in lockstep and keeps every message it wrote (the rig's topics and the
3D scene: ~22,700 JSON payloads with their channels and log times). Then writes them again,
in the same order, with each writer: the lean writer as `McapRecorder` drives it (zstd chunks
of 1 MiB, the 1 s crash-safety flush), and the SDK's (`foxglove.open_mcap` in a context of
its own, one `Channel` a topic with the same JSON schema, `Channel.log(data, log_time=)`,
zstd chunks of 1 MiB, single-threaded compression so both use one core). Prints the median
per-message time (open to close, compression included), CPU time of the process (the SDK
compresses in Rust; CPU counts every thread), file size, and what a reader gets back from
each file: publish_time and sequence as written.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from itertools import pairwise
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from mcap.reader import make_reader

from rig.fly import fly
from rig.profile import load_profile
from rig.record import McapRecorder


def _messages(run: Path) -> tuple[list[tuple[str, bytes, int, int]], dict[str, tuple[str, bytes]]]:
    """(topic, data, log_time, publish_time) in file order, and topic -> (schema name, schema)."""
    msgs, schemas = [], {}
    with open(run / "run.mcap", "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages(log_time_order=False):
            msgs.append((channel.topic, m.data, m.log_time, m.publish_time))
            schemas[channel.topic] = (schema.name, schema.data)
    return msgs, schemas


def _lean(path: Path, msgs: list[tuple[str, bytes, int, int]], schemas: dict[str, tuple[str, bytes]]) -> None:
    with McapRecorder(path) as rec:
        for topic, (name, data) in schemas.items():
            rec.declare(topic, name, json.loads(data))
        for topic, data, t, pub in msgs:
            rec.write(topic, data, log_time_ns=t, publish_time_ns=pub)


def _sdk(path: Path, msgs: list[tuple[str, bytes, int, int]], schemas: dict[str, tuple[str, bytes]]) -> None:
    ctx = foxglove.Context()
    opts = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=1 << 20, compression_threads=0)
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=ctx, writer_options=opts)
    channels = {topic: foxglove.Channel(topic, message_encoding="json", context=ctx,
                                        schema=foxglove.Schema(name=name, encoding="jsonschema", data=data))
                for topic, (name, data) in schemas.items()}
    for topic, data, t, _pub in msgs:
        channels[topic].log(data, log_time=t)
    writer.close()


def _fields(path: Path) -> tuple[int, bool, str]:
    """Messages read back, publish_time == log_time for all, how `sequence` runs per channel."""
    n, pub_eq, seqs = 0, True, {}
    with open(path, "rb") as f:
        for _s, ch, m in make_reader(f).iter_messages(log_time_order=False):
            n += 1
            pub_eq &= m.publish_time == m.log_time
            seqs.setdefault(ch.topic, []).append(m.sequence)
    first = {v[0] for v in seqs.values()}
    step1 = all(all(b - a == 1 for a, b in pairwise(v)) for v in seqs.values())
    return n, pub_eq, f"from {sorted(first)} by 1: {step1}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rig-mcap-writers-"))
    fly(load_profile(REPO / "profiles" / "step_mpc.yaml"), tmp / "run", "lockstep", analyze=False, say=lambda _m: None)
    msgs, schemas = _messages(tmp / "run")
    times: dict[str, list[float]] = {"lean": [], "sdk": []}
    cpu: dict[str, list[float]] = {"lean": [], "sdk": []}
    for i in range(args.rounds):
        for name, write in (("lean", _lean), ("sdk", _sdk)) if i % 2 == 0 else (("sdk", _sdk), ("lean", _lean)):
            path = tmp / f"{name}.mcap"
            path.unlink(missing_ok=True)
            t0, c0 = time.perf_counter(), time.process_time()
            write(path, msgs, schemas)
            times[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    n = len(msgs)
    print(f"{n} messages on {len(schemas)} topics from a 20 s step_mpc lockstep flight, median of {args.rounds}")
    for name, label in (("lean", "lean writer (rig/mcap_lean.py via McapRecorder)"),
                        ("sdk", "foxglove-sdk Channel.log + open_mcap")):
        w, c = statistics.median(times[name]), statistics.median(cpu[name])
        count, pub_eq, seq = _fields(tmp / f"{name}.mcap")
        print(f"{label:48s} {1e6 * w / n:5.2f} us/message wall, {1e6 * c / n:5.2f} us CPU, "
              f"{(tmp / f'{name}.mcap').stat().st_size / 1e6:.2f} MB, {count} read back; "
              f"publish_time == log_time: {pub_eq}; sequence per channel {seq}")
    ratio = statistics.median(times["sdk"]) / statistics.median(times["lean"])
    print(f"sdk / lean wall: {ratio:.2f}x")


if __name__ == "__main__":
    main()
