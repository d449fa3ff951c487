"""Facts about the host and processes: CPU model, git commit, precise per-process CPU time."""

from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path

import psutil

from rig.paths import REPO_ROOT


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5, check=False)
        commit = out.stdout.strip()
        if commit:
            dirty = subprocess.run(["git", "-C", str(REPO_ROOT), "status", "--porcelain", "-uno"],
                                   capture_output=True, text=True, timeout=5, check=False).stdout
            return commit + ("-dirty" if dirty.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return "unknown"


def host_facts() -> dict[str, str]:
    return {
        "cpu_model": cpu_model(),
        "cores": str(psutil.cpu_count(logical=True) or os.cpu_count() or 0),
        "memory_bytes": str(psutil.virtual_memory().total),
        "hostname": platform.node(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def process_cpu_ns(pid: int) -> int | None:
    """CPU time a process has used, in ns, over all its threads (exited ones included).

    Read from the process's CPU-time clock (clock_gettime on the clock id of
    clock_getcpuclockid(pid): the kernel's per-thread-group sum of sched run time, ns
    resolution), not from psutil's 10 ms clock ticks, so 20 ms samples are not quantized
    to 0/50/100 %. One syscall: summing /proc/<pid>/task/*/schedstat cost ~8 file reads
    per sample and lost the CPU time of threads that had exited. None if the process is
    gone (or not visible from this pid namespace).
    """
    try:
        return time.clock_gettime_ns(_process_cpu_clock(pid))
    except OSError:
        return None


def _process_cpu_clock(pid: int) -> int:
    """clock_getcpuclockid(pid) as the kernel encodes it (linux/posix-timers.h: the
    negated pid shifted by 3, CPUCLOCK_SCHED = 2, process-wide); Python has no binding."""
    return ((~pid) << 3) | 2
