"""The identification data set: outputs y and inputs u on one Ts grid, whatever they came
from (a rig recording, rig/sysid/data.py, or a PX4 flight log, rig/sysid/ulog.py).

    train, test = data.split(test_s=50.0)
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig.errors import RecordingError


@dataclass
class IdData:
    t: np.ndarray  # (N,) s, sim time on the Ts grid
    y: np.ndarray  # (N, ny)
    u: np.ndarray  # (N, nu)
    ts_s: float
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    sources: list[dict[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # what a ULog's windows were (rig/sysid/ulog.py)

    def split(self, test_s: float) -> tuple[IdData, IdData]:
        """(train, test): the last `test_s` seconds are held out."""
        n_test = int(round(test_s / self.ts_s))
        if n_test <= 0 or n_test >= len(self.t) - 10:
            raise RecordingError(f"identification data: {len(self.t) * self.ts_s:.1f} s is too short "
                                 f"for a {test_s:g} s test window")
        cut = len(self.t) - n_test
        return self._slice(0, cut), self._slice(cut, len(self.t))

    def _slice(self, a: int, b: int) -> IdData:
        return IdData(self.t[a:b], self.y[a:b], self.u[a:b], self.ts_s, self.output_names,
                      self.input_names, self.sources, self.notes)


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def resample(t_src: np.ndarray, x_src: np.ndarray, t_grid: np.ndarray, *, hold: bool) -> np.ndarray:
    """Values at `t_grid`: zero-order hold (the last sample at or before) or linear."""
    if hold:
        idx = np.searchsorted(t_src, t_grid, side="right") - 1
        return x_src[np.clip(idx, 0, len(t_src) - 1)]
    return np.interp(t_grid, t_src, x_src)
