"""Time from a clock that does not jump: a step of the host's wall clock (NTP: -1 s, +5 s)
drops no message and fires no timer. The seq gate's rules on stamps stepped both ways.
"""

from __future__ import annotations

from rig.seqgate import SeqGate

MS = 1_000_000


def test_seq_gate_rides_through_wall_clock_steps() -> None:
    """A stream keeps flowing across a -1 s and a +5 s step of its stamps, and a publisher
    that starts after the step back is not refused for the step's length."""
    g = SeqGate()
    t = 1_000_000 * MS
    seq = 0
    for i in range(100):  # 250 Hz, then back 1 s, then forward 5 s
        sent = t + i * 4 * MS - (1000 * MS if i >= 30 else 0) + (5000 * MS if i >= 60 else 0)
        assert g.check("sim/state", seq, sent, "sim") == "", i
        seq += 1
    back = t + 100 * 4 * MS + 4000 * MS
    assert g.check("sim/state", 0, back, "restarted") == ""  # a new stream on the stepped clock
    assert g.check("sim/state", 0, back - 1000 * MS, "replay") == "stale_seq"  # still no replays
