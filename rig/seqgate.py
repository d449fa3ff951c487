"""The one sequence-number gate: bus subscriptions (rig/bus.py) and the recorder use it.

    gate = SeqGate()
    reason = gate.check("fc/setpoint", msg.seq, msg.sent_ns, source)   # '' = accept

State is kept per *publisher*: the key is (topic, source), where `source` is the zenoh
source id the publisher stamps on every sample (its session id and entity id, see
`rig.bus.Publisher.put`). So a second publisher on a key, with whatever seq it claims, has
its own stream and can never make the genuine publisher's messages look stale.

Rules, for a sample with a source id, per (topic, source):
- a known source: its seq must move forward by 1..MAX_SEQ_JUMP; seq 0 with a newer
  `sent_ns` than its last accepted message is the same publisher restarted; anything else
  is `stale_seq` (not newer) or `seq_implausible` (too far ahead);
- a new source: its first seq must be at most MAX_FIRST_SEQ (a late subscriber may join a
  publisher that has run for a while, but not for days);
- and a new source's first message may be at most REPLAY_WINDOW_NS older (`sent_ns`) than
  the message accepted last on the topic, from anyone, else `stale_seq`: a replay of earlier
  messages under another publisher's id cannot start a stream of its own.

No rule measures time on the wall clock. A known publisher's stream is judged by its seq
alone, so a step of the host's clock (NTP: -1 s, +5 s) drops none of it; the replay rule
compares two publishers' stamps, anchored on the one accepted *last* (arrival order, not the
largest stamp), so after a step both are on the stepped clock and nothing is refused for the
step's length (tests/test_clock_step.py).

A sample without a source id (`Bus.put_raw`: replay, fault injection; a foreign client)
has no stream of its own: it must move the topic's highest accepted seq forward (the
per-key rule), so it can neither replay nor step back, and it changes nothing for the
publishers that do identify themselves.
"""

from __future__ import annotations

MAX_FIRST_SEQ = 100_000_000
"""A first message may come from a publisher that has run for a while (a late or restarted
subscriber), but not from one claiming more messages than a run can hold (250 Hz, 4.6 days)."""
MAX_SEQ_JUMP = 1_000_000
"""Beyond this forward jump a seq is forged or corrupt (250 Hz for 66 minutes)."""
REPLAY_WINDOW_NS = 250_000_000
"""How much older than the topic's newest message a sample from a publisher may be: the
interleaving of two live publishers on one key is milliseconds; a replay is older (the
fuzzer's are 0.5-3 s)."""


class SeqGate:
    """Seq plausibility per (topic, source). `check` returns '' (accepted) or the reason."""

    __slots__ = ("last", "max_first", "max_jump", "newest", "top", "window_ns")

    def __init__(self, max_first: int = MAX_FIRST_SEQ, max_jump: int = MAX_SEQ_JUMP,
                 window_ns: int = REPLAY_WINDOW_NS) -> None:
        self.max_first = max_first
        self.max_jump = max_jump
        self.window_ns = window_ns
        self.last: dict[tuple[str, str], tuple[int, int]] = {}  # (topic, source) -> (seq, sent_ns)
        self.top: dict[str, tuple[int, int]] = {}  # topic -> (highest seq, its sent_ns), any source
        self.newest: dict[str, int] = {}  # topic -> sent_ns of the last accepted, any source

    def _follows(self, prev: tuple[int, int] | None, seq: int, sent_ns: int) -> str:
        if prev is None:
            return "" if 0 <= seq <= self.max_first else "seq_implausible"
        last_seq, last_sent = prev
        if last_seq < seq <= last_seq + self.max_jump or (seq == 0 and sent_ns > last_sent):
            return ""
        return "stale_seq" if seq <= last_seq else "seq_implausible"

    def check(self, topic: str, seq: int, sent_ns: int, source: str = "") -> str:
        if not source:
            reason = self._follows(self.top.get(topic), seq, sent_ns)
        else:
            prev = self.last.get((topic, source))
            reason = self._follows(prev, seq, sent_ns)
            if not reason and prev is None and sent_ns < self.newest.get(topic, sent_ns) - self.window_ns:
                reason = "stale_seq"  # a new stream older than what is flowing: a replay
        if reason:
            return reason
        if source:
            self.last[(topic, source)] = (seq, sent_ns)
        top = self.top.get(topic)
        if top is None or seq > top[0] or not source:
            self.top[topic] = (seq, sent_ns)
        self.newest[topic] = sent_ns  # the last accepted, whatever a clock step did to it
        return ""

    def sources(self, topic: str) -> list[str]:
        """The identified publishers accepted on `topic` so far."""
        return [s for t, s in self.last if t == topic]


HANDOVER_MIN_NS = 500_000_000
"""A topic's channel passes to another publisher only after its owner has been silent this
long, and at least 3 of the owner's last intervals (a restarted node takes longer than that
to come back; a second live publisher never does)."""


class ChannelOwner:
    """Which publisher's stream a topic's recorded channel holds: the first one accepted, until
    it falls silent (HANDOVER_MIN_NS, or 3 of its last intervals if longer) and another
    takes over (a restarted node). A second publisher accepted by the gate while the owner
    is alive gets its own stream on the bus, but not in the channel, so the channel's seq
    accounting stays that of one publisher."""

    __slots__ = ("owners",)

    def __init__(self) -> None:
        self.owners: dict[str, tuple[str, int, int]] = {}  # topic -> (source, last recv, interval)

    def owns(self, topic: str, source: str, recv_ns: int) -> bool:
        o = self.owners.get(topic)
        if o is not None and o[0] == source:
            self.owners[topic] = (source, recv_ns, recv_ns - o[1])
            return True
        if o is None or recv_ns - o[1] > max(HANDOVER_MIN_NS, 3 * o[2]):
            self.owners[topic] = (source, recv_ns, 0)
            return True
        return False


__all__ = ["HANDOVER_MIN_NS", "MAX_FIRST_SEQ", "MAX_SEQ_JUMP", "ChannelOwner", "SeqGate"]
