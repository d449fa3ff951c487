"""How long each process of a run waited for a CPU: Linux's /proc/<pid>/schedstat.

    stats = {"fc": read(pid), ...}            # SchedStat or None (gone, or not Linux)
    write(run_dir / "logs" / SCHED_FILE, stats)
    print(describe(run_dir / "logs" / SCHED_FILE))

The kernel counts, per task, the time it ran on a CPU, the time it was runnable but waited
in the run queue, and how many times it was given a CPU. A real-time run that failed because
the host took the CPU shows it here: the control path's run-queue wait is a large part of
its run time. `rig up` writes one file per run when it stops the nodes (rig/nodeproc.py);
the test suite prints it beside a failed real-time test (tests/conftest.py).

Only the main thread's counters are read (schedstat of the process): each node does its work
on its main thread; Zenoh's own threads are not counted.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

SCHED_FILE = "sched.json"


@dataclass(frozen=True)
class SchedStat:
    cpu_s: float  # time on a CPU
    wait_s: float  # time runnable but waiting in the run queue
    slices: int  # times it was given a CPU

    @property
    def wait_frac(self) -> float:
        """Run-queue wait as a share of the time it wanted the CPU (ran or waited)."""
        busy = self.cpu_s + self.wait_s
        return self.wait_s / busy if busy > 0 else 0.0


def read(pid: int | str = "self") -> SchedStat | None:
    """The counters of process `pid`; None if it is gone or the kernel has no schedstat."""
    try:
        run_ns, wait_ns, slices = Path(f"/proc/{pid}/schedstat").read_text().split()[:3]
    except (OSError, ValueError):
        return None
    return SchedStat(int(run_ns) / 1e9, int(wait_ns) / 1e9, int(slices))


def write(path: Path, stats: dict[str, SchedStat | None]) -> None:
    """One JSON object, process name -> counters (null where they could not be read)."""
    path.write_text(json.dumps({k: asdict(v) if v else None for k, v in stats.items()}, indent=1) + "\n")


def describe(path: Path) -> str:
    """One line per process: CPU time, run-queue wait and its share, e.g.
    `fc: ran 3.21 s, waited 0.40 s for a CPU (11 %), 8512 slices`."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        return f"{path}: unreadable ({exc})"
    lines = []
    for name, v in data.items():
        if v is None:
            lines.append(f"{name}: no counters (had exited)")
            continue
        s = SchedStat(**v)
        lines.append(f"{name}: ran {s.cpu_s:.2f} s, waited {s.wait_s:.2f} s for a CPU "
                     f"({100 * s.wait_frac:.0f} %), {s.slices} slices")
    return "\n".join(lines)
