"""Facts about the host and processes: CPU model, git commit, precise per-process CPU time."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

import psutil

REPO_ROOT = Path(__file__).resolve().parent.parent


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
    """CPU time a process has used, in ns, summed over its threads.

    From /proc/<pid>/task/*/schedstat (ns resolution) rather than the 10 ms clock ticks
    psutil reads, so 20 ms samples are not quantized to 0/50/100 %. None if unavailable.
    """
    total = 0
    try:
        for task in os.scandir(f"/proc/{pid}/task"):
            try:
                with open(f"{task.path}/schedstat", "rb") as f:
                    total += int(f.read().split()[0])
            except (OSError, ValueError, IndexError):
                continue
    except OSError:
        return None
    return total
