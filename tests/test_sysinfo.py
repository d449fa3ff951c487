"""The monitor's CPU accounting (rig/sysinfo.process_cpu_ns) against independent readings.

A child process burns CPU in a thread that then exits, and on its main thread; the per-process
CPU clock must count both, and agree with psutil's reading of the same process (10 ms clock
ticks: tolerance 30 ms, three ticks plus the time between the two reads) and with the child's
own time.process_time().
"""

from __future__ import annotations

import subprocess
import sys
import time

import psutil

from rig.sysinfo import process_cpu_ns

CHILD = r"""
import sys, threading, time
def burn(s):
    t0 = time.thread_time()
    while time.thread_time() - t0 < s:
        pass
th = threading.Thread(target=burn, args=(0.3,)); th.start(); th.join()   # exits before we read
burn(0.2)
print(time.process_time(), flush=True)
sys.stdin.readline()   # stay alive until the test has read our clock
"""


def test_process_cpu_clock_counts_exited_threads_and_matches_psutil() -> None:
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        own = float(child.stdout.readline())  # the child's own process_time, after burning
        ns = process_cpu_ns(child.pid)
        t = psutil.Process(child.pid).cpu_times()
        assert ns is not None
        assert own >= 0.5
        assert abs(ns / 1e9 - own) < 0.03, (ns / 1e9, own)
        assert abs(ns / 1e9 - (t.user + t.system)) < 0.03, (ns / 1e9, t)
    finally:
        child.stdin.close()
        child.wait(timeout=10)
    time.sleep(0.05)
    assert process_cpu_ns(child.pid) is None  # reaped: gone, not an error
