"""Periodic loops paced on absolute deadlines, with overruns counted, never absorbed.

    ticker = Ticker(period_s=0.03)
    while running:
        late = ticker.wait()          # sleeps until the next absolute deadline
        ...                           # work; if it runs past the next deadline,
    ticker.overruns                   # the next wait() returns at once and counts it

The k-th deadline is `t0 + k * period`, so jitter in one tick never shifts the ones after
it (no drift). A tick that starts after its deadline has passed by more than one period is
an overrun; the ticker then skips the missed deadlines (`skipped`) instead of bursting,
unless `catch_up=True` (the sim: sim time must keep pace with the wall clock).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field


@dataclass
class Ticker:
    """Absolute-deadline pacing on the monotonic clock."""

    period_s: float
    catch_up: bool = False  # True: run missed ticks back to back (sim time must keep up)
    t0_ns: int = field(default_factory=time.monotonic_ns)
    k: int = 0
    overruns: int = 0
    skipped: int = 0
    _period_ns: int = field(init=False)

    def __post_init__(self) -> None:
        if self.period_s <= 0:
            raise ValueError("period_s must be > 0")
        self._period_ns = round(self.period_s * 1e9)

    @property
    def next_deadline_ns(self) -> int:
        return self.t0_ns + self.k * self._period_ns

    def wait(self) -> float:
        """Sleep until the next deadline; return how late we woke, in s (>= 0)."""
        deadline = self.next_deadline_ns
        now = time.monotonic_ns()
        if now < deadline:
            _sleep_until(deadline)
            now = time.monotonic_ns()
        return self.advance(now)

    def next_start_ns(self, free_ns: int) -> int:
        """When the next tick starts if the loop is free again at `free_ns` (virtual time:
        a lockstep scheduler's wait). Call `advance` with it when the tick runs."""
        return max(self.next_deadline_ns, free_ns)

    def advance(self, now_ns: int) -> float:
        """The tick starts at `now_ns`: count an overrun, skip missed deadlines; s late."""
        deadline = self.next_deadline_ns
        now = now_ns
        late_ns = now - deadline
        if late_ns > self._period_ns:
            self.overruns += 1
            if not self.catch_up:
                missed = late_ns // self._period_ns
                self.skipped += int(missed)
                self.k += int(missed)
        self.k += 1
        return max(0, late_ns) / 1e9


def _sleep_until(deadline_ns: int) -> None:
    """Sleep until `deadline_ns` (monotonic). The OS wakes us ~0.1 ms late: that is jitter,
    not drift, because the next deadline is absolute. No spinning: it would cost a core."""
    remaining = deadline_ns - time.monotonic_ns()
    if remaining > 0:
        time.sleep(remaining / 1e9)
