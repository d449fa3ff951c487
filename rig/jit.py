"""Compiled per-tick kernels: the one place the rig imports numba.

Use ``from rig.jit import njit`` and decorate plain functions over float64 arrays and scalars::

    @njit
    def biquad_step(state, coeffs, x):
        ...

Every kernel is compiled with ``cache=True`` into a folder the user can write
(``NUMBA_CACHE_DIR``; the rig sets ``~/.cache/hitl-rig/numba`` when it is unset), never into
site-packages, so a machine compiles each kernel once. ``NUMBA_DISABLE_JIT=1`` runs the same
source as plain Python, for debugging: a switch, not a second implementation.

No jitclass (its types cannot be cached) and no per-call conversion of tuples to arrays: the
caller keeps its state, parameters and outputs in preset arrays that a kernel updates in place.
Several processes building the same cache entry at once can crash numba, so whoever starts
processes (``rig up``, the test suite) calls :func:`warm` once first::

    from rig.jit import warm
    compiled_s = warm()   # imports KERNEL_MODULES, runs their warmers; > 0: seconds spent compiling

A module with kernels registers a :func:`warmer` (a function that calls each kernel once on
its real argument types) and is named in :data:`KERNEL_MODULES`, so :func:`warm` finds it.
"""

from __future__ import annotations

import fcntl
import importlib
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

CACHE_DIR = Path(os.environ.get("NUMBA_CACHE_DIR") or Path.home() / ".cache" / "hitl-rig" / "numba")
os.environ.setdefault("NUMBA_CACHE_DIR", str(CACHE_DIR))

import numba  # noqa: E402  (after NUMBA_CACHE_DIR: numba reads it at import)


def _numpy_support_without_scipy_linalg() -> None:
    """numba's numpy support, imported once with scipy.linalg out of sight.

    On its first kernel (compiled or loaded from the cache) numba imports its numpy support,
    whose BLAS check imports scipy.linalg (and through it numpy.f2py): 0.15-0.3 s of CPU in
    every process, measured here, that the rig otherwise never pays (rig/control/observer.py
    and rig/sysid/havokc.py import scipy.linalg only when they need it). The kernels call no
    BLAS (no ``np.dot`` or ``@`` inside a kernel: their sums are written out, in order), so
    numba is told there is none. A process that imported scipy.linalg already keeps its BLAS."""
    if "scipy.linalg" in sys.modules:
        return
    hidden = ("scipy.linalg", "scipy.linalg.cython_blas")
    sys.modules.update(dict.fromkeys(hidden))  # None: `import` raises ImportError
    try:
        import numba.np.arraymath  # noqa: F401, PLC0415 - the check runs at its import
    finally:
        for name in hidden:
            del sys.modules[name]


_numpy_support_without_scipy_linalg()

KERNEL_MODULES: tuple[str, ...] = (
    "rig.physics.kernels",  # the plant's state extraction and the sensor model
    "rig.control.px4.kernels",  # the fc's cascade: validity, position/velocity, attitude, rate, mixer
)
"""The modules that define kernels; importing one registers its warmer."""

_WARMERS: list[Callable[[], None]] = []
_KERNELS: list[Any] = []  # every dispatcher made here: warm() reads their cache statistics


def njit(fn: Callable[..., Any]) -> Any:
    """``numba.njit(cache=True)``: compiled once per machine, cached in :data:`CACHE_DIR`."""
    kernel = numba.njit(cache=True)(fn)
    _KERNELS.append(kernel)
    return kernel


def warmer(fn: Callable[[], None]) -> Callable[[], None]:
    """Register a function that calls a module's kernels once, so they compile (or load)."""
    _WARMERS.append(fn)
    return fn


def _uncached() -> int:
    """How many kernels have no cache index yet (a cold cache: they will compile). Reads
    numba's private cache layout; 0 if this numba version has another."""
    try:
        return sum(not Path(k._cache._cache_file._index_path).is_file() for k in _KERNELS)
    except AttributeError:
        return 0


def warm(all_modules: bool = True, say: Callable[[str], None] | None = None) -> float:
    """Compile (or load from the cache) every kernel of :data:`KERNEL_MODULES`, in this process.

    Returns the seconds it took if anything had to be compiled (a cold cache: the one-time
    cost a caller should state), else 0.0 (everything loaded from the cache). Processes that
    warm at once take turns (a file lock in the cache folder): the first compiles, the others
    load what it wrote. ``all_modules=False``: only the kernels of the modules this process
    has imported already, without the lock (a node started after its launcher warmed).
    `say`: told before a compile starts (a fresh clone waits for it)."""
    t0 = time.perf_counter()
    if all_modules:
        for name in KERNEL_MODULES:
            importlib.import_module(name)
        try:
            CACHE_DIR.mkdir(parents=True, exist_ok=True)
            lock = open(CACHE_DIR / ".warm.lock", "w")  # noqa: SIM115 - closed below
        except OSError:  # a cache folder we cannot write: numba warns and compiles in memory
            lock = None
        try:
            if lock is not None:
                fcntl.flock(lock, fcntl.LOCK_EX)
            n = _uncached() if say is not None else 0
            if n:
                say(f"numba: compiling {n} of the rig's kernels once into {CACHE_DIR} (later runs load them)")
            for fn in _WARMERS:
                fn()
        finally:
            if lock is not None:
                lock.close()  # releases the lock
    else:
        for fn in _WARMERS:
            fn()
    compiled = any(sum(k.stats.cache_misses.values()) for k in _KERNELS)
    return time.perf_counter() - t0 if compiled else 0.0


def compile_note(seconds: float) -> str:
    """What a run says when :func:`warm` compiled: the one-time cost."""
    return f"numba: compiled in {seconds:.1f} s (once per machine; cached in {CACHE_DIR})"
