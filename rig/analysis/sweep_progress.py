"""A sweep's progress for a person: points done, running, failed and re-flown, and the ETA.

On a terminal it is a rich progress bar, with one line above it for each point that fails
or is flown again; elsewhere (CI logs, a pipe) one plain line per event; `quiet` prints
nothing. The ETA is the remaining points at the rate points have finished so far in this
run (so it counts every worker).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn


class SweepProgress:
    def __init__(self, total: int, *, live: bool, quiet: bool, say: Callable[[str], None]) -> None:
        self.total = total
        self.done = self.failed = self.reflown = 0
        self.running: set[int] = set()  # point indices
        self._ended: set[int] = set()  # a start event may arrive after its result
        self.live = live and not quiet
        self.quiet = quiet
        self._say = say
        self.t0 = time.monotonic()
        self.flown = 0  # points finished by this run (not done before)
        self.bar: Progress | None = None
        if self.live:
            self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("running {task.fields[running]}, failed {task.fields[failed]}, "
                                           "re-flown {task.fields[reflown]}"),
                                TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                console=Console(), speed_estimate_period=3600, transient=False)
            self.task = self.bar.add_task("sweep", total=total, running=0, failed=0, reflown=0)

    def __enter__(self) -> SweepProgress:
        if self.bar is not None:
            self.bar.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()

    def say(self, msg: str) -> None:
        """A line a person should see (a failure, a re-flight): above the bar, or plain."""
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.console.print(msg, highlight=False, markup=False)
        else:
            self._say(msg)

    def log(self, msg: str) -> None:
        """A routine line: plain output only (the bar already shows it)."""
        if not self.quiet and self.bar is None:
            self._say(msg)

    def _update(self) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=self.done, running=len(self.running), failed=self.failed,
                            reflown=self.reflown)

    def eta(self) -> str:
        if not self.flown:
            return ""
        left = self.total - self.done
        per = (time.monotonic() - self.t0) / self.flown
        return f", ETA {per * left / 60:.1f} min" if left else ""

    def started(self, index: int, text: str) -> None:
        if index not in self._ended:
            self.running.add(index)
        self.log(text)
        self._update()

    def finished(self, index: int, text: str, *, skipped: bool = False, failed: bool = False) -> None:
        self.running.discard(index)
        self._ended.add(index)
        self.done += 1
        if not skipped:
            self.flown += 1
        if failed:
            self.failed += 1
            self.say(text)
        else:
            self.log(text + ("" if skipped else self.eta()))
        self._update()

    def reflight(self, text: str) -> None:
        self.reflown += 1
        self.say(text)
        self._update()
