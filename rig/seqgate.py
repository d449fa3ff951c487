"""The one sequence-number gate: bus subscriptions (rig/bus.py) and the recorder use it.

    gate = SeqGate()
    reason = gate.check("fc/setpoint", msg.seq, msg.sent_ns, source)   # '' = accept

State is kept per *publisher*: the key is (topic, source), where `source` is the zenoh
source id the publisher stamps on every sample (its session id and entity id, see
`rig.bus.Publisher.put`). So a second publisher on a key, with whatever seq it claims, has
its own stream and can never make the genuine publisher's messages look stale.

Rules, per (topic, source):
- a known source: its seq must move forward by 1..MAX_SEQ_JUMP; seq 0 with a newer
  `sent_ns` than its last accepted message is the same publisher restarted; anything else
  is `stale_seq` (not newer) or `seq_implausible` (too far ahead);
- a new source: its first seq must be at most MAX_FIRST_SEQ (a late subscriber may join a
  publisher that has run for a while, but not for days), and its `sent_ns` must be newer
  than every message already accepted on the topic: a replay of an earlier message from
  another source (a different or no source id) is `stale_seq`. A genuine new or restarted
  publisher sends fresh messages, so it passes.
"""

from __future__ import annotations

MAX_FIRST_SEQ = 100_000_000
"""A first message may come from a publisher that has run for a while (a late or restarted
subscriber), but not from one claiming more messages than a run can hold (250 Hz, 4.6 days)."""
MAX_SEQ_JUMP = 1_000_000
"""Beyond this forward jump a seq is forged or corrupt (250 Hz for 66 minutes)."""


class SeqGate:
    """Seq plausibility per (topic, source). `check` returns '' (accepted) or the reason."""

    __slots__ = ("max_first", "max_jump", "last", "newest")

    def __init__(self, max_first: int = MAX_FIRST_SEQ, max_jump: int = MAX_SEQ_JUMP) -> None:
        self.max_first = max_first
        self.max_jump = max_jump
        self.last: dict[tuple[str, str], tuple[int, int]] = {}  # (topic, source) -> (seq, sent_ns)
        self.newest: dict[str, int] = {}  # topic -> newest accepted sent_ns, any source

    def check(self, topic: str, seq: int, sent_ns: int, source: str = "") -> str:
        k = (topic, source)
        prev = self.last.get(k)
        if prev is not None:
            last_seq, last_sent = prev
            if last_seq < seq <= last_seq + self.max_jump or (seq == 0 and sent_ns > last_sent):
                reason = ""
            else:
                reason = "stale_seq" if seq <= last_seq else "seq_implausible"
        elif not 0 <= seq <= self.max_first:
            reason = "seq_implausible"
        elif sent_ns <= self.newest.get(topic, -1):
            reason = "stale_seq"  # an old message from a source not seen before: a replay
        else:
            reason = ""
        if not reason:
            self.last[k] = (seq, sent_ns)
            if sent_ns > self.newest.get(topic, -1):
                self.newest[topic] = sent_ns
        return reason

    def sources(self, topic: str) -> list[str]:
        """The publishers accepted on `topic` so far."""
        return [s for t, s in self.last if t == topic]


__all__ = ["SeqGate", "MAX_FIRST_SEQ", "MAX_SEQ_JUMP"]
