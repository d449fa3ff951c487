"""recorder node: every message under rig/<ns>/** into `run.mcap` (zstd, flushed every second)."""

from __future__ import annotations

import queue

import yaml

from rig import __version__
from rig.node import NodeContext, log, run_node
from rig.profile import to_dict
from rig.record import McapRecorder
from rig.sysinfo import git_commit, host_facts


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    cfg = prof.nodes.recorder
    prefix = f"rig/{ctx.ns}/"
    metadata = {
        "profile": {"yaml": yaml.safe_dump(to_dict(prof), sort_keys=False), "name": prof.name},
        "rig": {"version": __version__, "git_commit": git_commit(), "ns": ctx.ns},
        "host": host_facts(),
    }
    inbox = ctx.bus.subscribe_raw("**")
    with McapRecorder(ctx.run_dir / "run.mcap", metadata=metadata,
                      chunk_size=cfg.chunk_kib * 1024, flush_s=cfg.flush_s) as rec:
        model = ctx.run_dir / "model.npz"
        if model.is_file():
            rec.attach("model.npz", model.read_bytes())
        ctx.bus.announce()
        while not ctx.stopping:
            try:
                sample = inbox.get(timeout=0.2)
            except queue.Empty:
                rec.maybe_flush()
                ctx.beat()
                continue
            rec.write(sample.key.removeprefix(prefix), sample.payload,
                      log_time_ns=sample.recv_ns, publish_time_ns=_sent_ns(sample.payload, sample.recv_ns))
            ctx.beat()
        # Drain what arrived before the stop, then finish (index + rename).
        while True:
            try:
                sample = inbox.get_nowait()
            except queue.Empty:
                break
            rec.write(sample.key.removeprefix(prefix), sample.payload,
                      log_time_ns=sample.recv_ns, publish_time_ns=_sent_ns(sample.payload, sample.recv_ns))
        log(f"recorded {rec.count} messages")


def _sent_ns(payload: bytes, default: int) -> int:
    """The sender's `sent_ns` as MCAP publish time, found without a full decode."""
    i = payload.find(b'"sent_ns":')
    if i < 0:
        return default
    j = i + 10
    k = j
    while k < len(payload) and payload[k:k + 1].isdigit():
        k += 1
    return int(payload[j:k]) if k > j else default


def main() -> None:
    run_node("recorder", run)


if __name__ == "__main__":
    main()
