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
processes (``rig up``, the test suite) calls :func:`warm` once first.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

CACHE_DIR = Path(os.environ.get("NUMBA_CACHE_DIR") or Path.home() / ".cache" / "hitl-rig" / "numba")
os.environ.setdefault("NUMBA_CACHE_DIR", str(CACHE_DIR))

import numba  # noqa: E402  (after NUMBA_CACHE_DIR: numba reads it at import)

_WARMERS: list[Callable[[], None]] = []


def njit(fn: Callable[..., Any]) -> Any:
    """``numba.njit(cache=True)``: compiled once per machine, cached in :data:`CACHE_DIR`."""
    return numba.njit(cache=True)(fn)


def warmer(fn: Callable[[], None]) -> Callable[[], None]:
    """Register a function that calls a module's kernels once, so they compile (or load)."""
    _WARMERS.append(fn)
    return fn


def warm() -> None:
    """Compile (or load from the cache) every registered kernel, in this process."""
    for fn in _WARMERS:
        fn()
