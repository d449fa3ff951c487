"""What the ESCs do when the fc's motor commands stop: AM32's signal-loss rule.

    esc = Esc(timeout_s=0.5, step_s=0.001)
    u = esc.update(cmd, token=gate.last_state_seq, late_s=ticker_lateness)   # each physics step

The model is AM32 (the open DShot ESC firmware; BLHeli_32 and BLHeli_S behave alike, with
timeouts of the same order). AM32 counts the time since the last valid input frame in its
20 kHz loop and, armed, after half a second (`signaltimeout > LOOP_FREQUENCY_HZ >> 1`,
"half second timeout when armed") turns every phase off, disarms and resets; it arms again
only after a run of zero-throttle frames. So an ESC neither cuts at the first missing frame
nor spins for ever: it holds the last command for 0.5 s, then the motors stop and stay
stopped while the fc keeps commanding flight thrust (a flying fc never sends zero). A
frozen fc therefore loses the vehicle after 0.5 s, as it would on the bench.

Time is sim time (the ESC is part of the plant). A physics step the sim itself ran late
(catching up after its own stall, `late_s` above `LATE_S`) does not count: the fc could not
have answered it, so a stall of the whole machine is not blamed on the fc.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

TIMEOUT_S = 0.5
"""AM32: half a second without a valid frame while armed -> all off, disarmed."""

REARM_ZERO_S = 0.02
"""Zero-throttle input needed to arm again after a cut (AM32 counts zero frames)."""

LATE_S = 0.05
"""A physics step run more than this late is the sim's own catch-up, not the fc's silence."""


class Esc:
    """Four ESCs fed one motor command vector (0..1 each), with AM32's signal-loss cut."""

    def __init__(self, timeout_s: float = TIMEOUT_S, step_s: float = 0.001,
                 on_event: Callable[[str, str], Any] | None = None) -> None:
        self.timeout_s = timeout_s
        self.step_s = step_s
        self.on_event = on_event
        self.armed = True
        self._silent = 0  # counted steps since the last new command
        self._limit = round(timeout_s / step_s)  # whole steps: no float drift at the edge
        self._zero = 0  # steps of zero-throttle input while disarmed
        self.cuts = 0
        self._token: Any = None
        self._off = None

    @property
    def silent_s(self) -> float:
        """Time counted since the last new command, s."""
        return self._silent * self.step_s

    def hold(self, n: int, late_s: float = 0.0) -> int:
        """Take up to `n` further steps with no new command at once, while `update` would
        return the same command and raise no event; return how many it took (0..n). The
        caller applies the command it got last for those steps: the same as n `update` calls
        with an unchanged token, without the Python per step (rig/lockstep.py)."""
        if not self.armed:
            return 0  # counting zero-throttle frames towards re-arming: step by step
        if late_s > LATE_S:
            return n  # a late step does not count
        k = max(0, min(n, self._limit - self._silent))  # the cut comes at silent > limit
        self._silent += k
        return k

    def update(self, cmd: np.ndarray, token: Any, late_s: float = 0.0) -> np.ndarray:
        """The command the motors get this step. `token` changes when a new command arrived."""
        fresh = token != self._token
        self._token = token
        if fresh:
            self._silent = 0
        elif late_s <= LATE_S:
            self._silent += 1
        if self.armed and self._silent > self._limit:
            self.armed = False
            self.cuts += 1
            self._zero = 0
            if self.on_event is not None:
                self.on_event("esc_cut", f"no motor command for {self.silent_s:.3f} s (timeout "
                              f"{self.timeout_s:g} s): motors off, disarmed until zero throttle")
        if not self.armed:  # commands arriving, and all of them zero throttle
            quiet = self._silent <= self._limit and not np.any(cmd > 0.0)
            self._zero = self._zero + 1 if quiet else 0
            if self._zero * self.step_s >= REARM_ZERO_S:
                self.armed = True
                if self.on_event is not None:
                    self.on_event("esc_armed", "zero throttle seen: armed again")
        if self.armed:
            return cmd
        if self._off is None or self._off.shape != np.shape(cmd):
            self._off = np.zeros(np.shape(cmd))
        return self._off
