"""recorder node: every message under rig/<ns>/** into `run.mcap` (zstd, flushed every second).

Everything that arrives is recorded. A message that does not decode or validate as its
topic's type, or whose `seq` is not plausible for its publisher (`SeqGate`, rig/seqgate.py:
the same gate the bus subscriptions use, keyed per publisher's source id), is written to
the channel `_quarantine/<topic>` instead (first 64 KiB of it), and so is a second
publisher's stream on a topic whose publisher is alive (`ChannelOwner`), so `rig analyze`
reads only the real stream and the seq-gap accounting stays exact. Counts per key and reason are
reported as a `recorder/event` "bad_input" (rig/fuzz.py describes the policy).
"""

from __future__ import annotations

import errno
import json
import queue
import sys
import time

import msgspec
import yaml

from rig import __version__
from rig.badinput import BadInputReporter, SeqGate
from rig.messages import Message, decoder_for
from rig.node import NodeContext, log, run_node
from rig.profile import to_dict
from rig.record import McapRecorder
from rig.registry import type_for_topic
from rig.seqgate import ChannelOwner
from rig.supervise import NODE_IO_EXIT
from rig.sysinfo import git_commit, host_facts
from rig.viz.recording import scene_for

QUARANTINE = "_quarantine/"
QUARANTINE_MAX_BYTES = 64 * 1024
POLL_S = 0.02
"""The recorder drains its inbox every 20 ms instead of waking on each message: each
sample is stamped with its receive time in the bus callback (the MCAP log time), so the
batching changes no timestamp, and ~1300 wake-ups a second become 50 (a wake-up costs
tens of microseconds of CPU on a VM)."""


def classify(topic: str, payload: bytes, gate: SeqGate, source: str = "") -> tuple[str, Message | None]:
    """('' if the message belongs in its topic's channel, else the quarantine reason; the
    decoded message, None if it does not decode or its topic is unknown). One typed decode,
    which is the whole validation (rig/messages.py); the payload is written as received."""
    msg_type = type_for_topic(topic)
    if msg_type is None:
        return "", None  # a topic the rig does not know: recorded as-is
    if len(payload) > QUARANTINE_MAX_BYTES:
        return "oversize", None
    try:
        msg = decoder_for(msg_type).decode(payload)
    except msgspec.DecodeError:  # ValidationError is one
        return "malformed", None
    return gate.check(topic, msg.seq, msg.sent_ns, source), msg


def run(ctx: NodeContext) -> None:
    """Record until stopped. An I/O error (a full disk: ENOSPC) ends the recorder with exit
    NODE_IO_EXIT + errno, so the launcher names the errno without reading our log (which may
    be on that full disk); the `.part` is left as it is, recoverable elsewhere."""
    try:
        _record(ctx)
    except OSError as exc:
        code = exc.errno if exc.errno and 0 < exc.errno < 128 else errno.EIO
        detail = f"{errno.errorcode.get(code, code)} ({exc.strerror or exc}) writing {exc.filename or 'run.mcap.part'}"
        try:
            ctx.event("io_error", detail)
            log(f"error: {detail}")
        except Exception:  # noqa: BLE001 - the log is on the full disk too: the exit code says it
            pass
        sys.exit(NODE_IO_EXIT + code)


def _record(ctx: NodeContext) -> None:
    prof = ctx.profile
    cfg = prof.nodes.recorder
    prefix = f"rig/{ctx.ns}/"
    profile_yaml = yaml.safe_dump(to_dict(prof), sort_keys=False)
    metadata = {
        "profile": {"yaml": profile_yaml, "name": prof.name},
        "rig": {"version": __version__, "git_commit": git_commit(), "ns": ctx.ns},
        "host": host_facts(),
    }
    inbox = ctx.bus.subscribe_raw("**")
    gate = SeqGate()
    owner = ChannelOwner()
    rejected: dict[str, dict[str, int]] = {}
    reporter = BadInputReporter(ctx)
    with McapRecorder(ctx.run_dir / "run.mcap", metadata=metadata,
                      chunk_size=cfg.chunk_kib * 1024, flush_s=cfg.flush_s) as rec:
        model = ctx.run_dir / "model.npz"
        if model.is_file():
            rec.attach("model.npz", model.read_bytes())
        rec.attach_profile(profile_yaml)
        scene = scene_for(prof, rec)  # the 3D scene, from what is recorded (rig/viz/scene.py)

        def write(sample) -> None:
            topic = sample.key.removeprefix(prefix)
            data = sample.payload
            reason, msg = classify(topic, data, gate, sample.source)
            if not reason and not owner.owns(topic, sample.source, sample.recv_ns):
                reason = "second_publisher"  # its own stream on the bus, not in this channel
            if reason:
                r = rejected.setdefault(topic, {})
                r[reason] = r.get(reason, 0) + 1
                topic = QUARANTINE + topic
                data = data[:QUARANTINE_MAX_BYTES]
            sent_ns = msg.sent_ns if msg is not None else 0
            rec.write(topic, data, log_time_ns=sample.recv_ns,
                      publish_time_ns=sent_ns if 0 < sent_ns < 2 ** 63 else sample.recv_ns)
            if scene is not None and not reason and scene.wants(topic):
                for viz in scene.on_message(topic, msg, sample.recv_ns):
                    rec.write(viz.topic, viz.data, log_time_ns=sample.recv_ns,
                              publish_time_ns=sample.recv_ns)

        def drain() -> None:
            while True:
                try:
                    write(inbox.get_nowait())
                except queue.Empty:
                    return

        ctx.bus.announce()
        while not ctx.stopping:
            time.sleep(POLL_S)
            drain()
            rec.maybe_flush()
            ctx.beat()
            reporter.maybe(lambda: rejected)
        drain()  # what arrived before the stop, then finish (index + rename)
        if rejected:
            log(f"quarantined: {rejected}")
            # also in the file itself: the recorder cannot record its own last event
            rec._writer.add_metadata("bad_input", {"recorder": json.dumps(rejected, sort_keys=True)})
        log(f"recorded {rec.count} messages")


def main() -> None:
    run_node("recorder", run)


if __name__ == "__main__":
    main()
