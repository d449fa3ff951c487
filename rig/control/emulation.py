"""Companion-computer emulation: make the desktop behave like a slower companion.

Three knobs (profile `nodes.companion.emulation`), applied by the companion node to itself:
- `cpu_affinity`: pin the process to these CPUs (`os.sched_setaffinity`).
- `cpu_quota_percent`: a CFS bandwidth limit through a cgroup (v2 `cpu.max`, or v1
  `cpu.cfs_quota_us`), where this machine lets us create one; otherwise a clear error.
- `slowdown`: after each solve, spin so that the solve costs `slowdown` times what it costs
  here: by default times the *work* (iterations x calibrated CPU per iteration, `basis:
  work`), or times the measured CPU time (`basis: cpu`, the literal design, which also
  scales this machine's jitter). The work model is per solver (FIXED_WORK_ITERS): an OSQP
  solve costs a fixed part (the ADMM set-up of the solve, ~5 iterations' worth) plus its
  iterations; a DAQP iteration (one active-set change) is ~2-7 us against OSQP's ~12 us and a
  warm DAQP solve needs ~1 of them against OSQP's 10-30, so the calibration must not carry
  one solver's cost per iteration over to the other. The solver's time limit is divided by the same
  factor, so the solver gives up when a slow CPU would have. Reported %CPU (the monitor's)
  and the solve times in `companion/stats` are then the emulated ones.
"""

from __future__ import annotations

import os
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig.errors import RigError
from rig.profile import EmulationCfg

CGROUP_V2 = Path("/sys/fs/cgroup")
CGROUP_V1_CPU = Path("/sys/fs/cgroup/cpu")
PERIOD_US = 100_000


def spin_cpu(seconds: float) -> None:
    """Burn `seconds` of this thread's CPU time (not wall time: preemption does not count)."""
    if seconds <= 0:
        return
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass


WORK_WINDOW = 200
"""Solves over which the CPU time per solver iteration is calibrated (basis "work")."""
WORK_PERCENTILE = 20.0
"""The calibration takes this low percentile of CPU per iteration: what the work costs when
this shared VM does not steal time or evict caches, i.e. the work itself."""
FIXED_WORK_ITERS = {"osqp": 5.0, "daqp": 0.0}
"""A solve's work in iterations is `iterations + FIXED_WORK_ITERS[solver]`. Calibrated on the
condensed q = 50 QP (Np 267, Nc 133) by forcing 1..200 iterations with the iteration limit and
fitting CPU = a + b * iterations to the 20th percentile of 30 solves each: OSQP a = 60 us,
b = 12.1 us (a / b = 5.0); DAQP has no fixed part (1 iteration 2.1 us; 119 iterations 800 us:
its iterations grow dearer with the active set), so its work is its iterations."""


@dataclass
class Emulation:
    slowdown: float = 1.0
    basis: str = "work"
    cgroup: Path | None = None
    solver: str = "daqp"  # whose iterations are counted (see FIXED_WORK_ITERS)
    _per_iter: deque[float] = field(default_factory=lambda: deque(maxlen=WORK_WINDOW))

    def emulated_cpu_s(self, solve_cpu_s: float, iterations: int) -> float:
        """CPU time the slow companion spends on this solve.

        basis "cpu": slowdown x the measured CPU time. That also multiplies this machine's own
        jitter (a 2x hiccup here becomes 2x of a 55x slower solve). basis "work": slowdown x
        iterations x the low-percentile CPU time per iteration seen so far here, so the slow
        CPU's time depends on the work (iterations) as a real slower CPU's would, not on
        this VM's noise."""
        if self.basis == "cpu" or iterations <= 0:
            return self.slowdown * solve_cpu_s
        work = iterations + FIXED_WORK_ITERS.get(self.solver, 0.0)
        self._per_iter.append(solve_cpu_s / work)
        c_ref = float(np.percentile(self._per_iter, WORK_PERCENTILE))
        return self.slowdown * c_ref * work

    def after_solve(self, solve_cpu_s: float, iterations: int = 0) -> float:
        """Spin for the extra CPU a slower companion would need; return the emulated CPU (s)."""
        if self.slowdown <= 1.0:
            return solve_cpu_s
        target = self.emulated_cpu_s(solve_cpu_s, iterations)
        spin_cpu(target - solve_cpu_s)
        return target

    def release(self) -> None:
        """Remove the cgroup (move ourselves back to the root first)."""
        if self.cgroup is None:
            return
        root = self.cgroup.parent
        try:
            (root / "cgroup.procs").write_text(str(os.getpid()))
            self.cgroup.rmdir()
        except OSError:
            pass
        self.cgroup = None


def _quota_cgroup(name: str, percent: float) -> Path:
    quota = max(1000, int(PERIOD_US * percent / 100.0))
    v2 = CGROUP_V2 / "cgroup.controllers"
    if v2.is_file() and "cpu" in v2.read_text().split():
        base, files = CGROUP_V2, {"cpu.max": f"{quota} {PERIOD_US}"}
    elif (CGROUP_V1_CPU / "cpu.cfs_quota_us").is_file():
        base, files = CGROUP_V1_CPU, {"cpu.cfs_period_us": str(PERIOD_US), "cpu.cfs_quota_us": str(quota)}
    else:
        raise RigError("nodes.companion.emulation.cpu_quota_percent: this machine has no cgroup CPU "
                       "controller we can use; set it to 0 and use slowdown instead")
    group = base / name
    try:
        group.mkdir(exist_ok=True)
        for fname, value in files.items():
            (group / fname).write_text(value)
        (group / "cgroup.procs").write_text(str(os.getpid()))
    except OSError as exc:
        raise RigError(f"nodes.companion.emulation.cpu_quota_percent: cannot create cgroup {group} "
                       f"({exc.strerror}); run as root or set it to 0 and use slowdown") from None
    return group


def apply_emulation(cfg: EmulationCfg, name: str, solver: str = "daqp") -> Emulation:
    """Apply affinity and quota to this process; return the per-solve slowdown for `solver`."""
    if cfg.cpu_affinity:
        cpus = set(cfg.cpu_affinity)
        avail = os.sched_getaffinity(0)
        if not cpus <= avail:
            raise RigError(f"nodes.companion.emulation.cpu_affinity: CPUs {sorted(cpus - avail)} do not "
                           f"exist here (available: {sorted(avail)})")
        os.sched_setaffinity(0, cpus)
    group = _quota_cgroup(name, cfg.cpu_quota_percent) if cfg.cpu_quota_percent > 0 else None
    return Emulation(slowdown=cfg.slowdown, basis=cfg.basis, cgroup=group, solver=solver)
