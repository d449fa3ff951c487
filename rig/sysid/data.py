"""Identification data from recordings: what the thesis's model sees, resampled to Ts.

    data = load_id_data(["recordings/<train>/run.mcap"], ts_s=0.03)
    train, test = data.split(test_s=50.0)
    model = fit_dmdc(train.y, train.u, q=50, ts_s=0.03, ...)

- u: the North acceleration setpoint the fc applied (`fc/acc_setpoint`), zero-order hold
  (it is piecewise constant between the fc's velocity-loop ticks);
- y: [North velocity, payload swing angle towards North] from `fc/odometry`, i.e. what the
  companion receives (with sensor noise), linearly interpolated;
- two-axis form (`axes="ne"`): y = [vN, vE, thetaN, thetaE], u = [aN, aE].
Only the part flown in offboard/hold after `skip_s` is used (the first second is take-over).
Means are *not* removed here: `fit_dmdc` removes and stores them.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig.errors import RecordingError
from rig.record import load_recording

AXES = {
    "n": (("v_n", "swing_n"), ("acc_sp_n",)),
    "ne": (("v_n", "v_e", "swing_n", "swing_e"), ("acc_sp_n", "acc_sp_e")),
}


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


def _one(path: Path, ts_s: float, axes: str, skip_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rec = load_recording(path, topics=["fc/odometry", "fc/acc_setpoint"])
    odom, acc = rec.get("fc/odometry"), rec.get("fc/acc_setpoint")
    if len(odom) < 10 or len(acc) < 10:
        raise RecordingError(f"{path}: no fc/odometry or fc/acc_setpoint to identify from")
    t_o = np.array([m.stamp_ns for m in odom]) / 1e9
    t_a = np.array([m.stamp_ns for m in acc]) / 1e9
    dt = float(np.median(np.diff(t_o)))
    if ts_s < 0.999 * dt:  # a finer grid adds no information, only memory
        raise RecordingError(f"{path}: --ts {ts_s:g} s is finer than the recorded odometry "
                             f"({dt * 1e3:.1f} ms a sample)")
    t0 = max(t_o[0], t_a[0]) + skip_s
    t1 = min(t_o[-1], t_a[-1])
    grid = t0 + ts_s * np.arange(int(np.floor((t1 - t0) / ts_s)) + 1)
    vel = np.array([m.velocity for m in odom])
    sw = np.array([[m.swing_n, m.swing_e] for m in odom])
    a = np.array([m.acceleration for m in acc])
    if axes == "n":
        y = np.column_stack([resample(t_o, vel[:, 0], grid, hold=False),
                             resample(t_o, sw[:, 0], grid, hold=False)])
        u = resample(t_a, a[:, 0], grid, hold=True)[:, None]
    else:
        y = np.column_stack([resample(t_o, vel[:, 0], grid, hold=False),
                             resample(t_o, vel[:, 1], grid, hold=False),
                             resample(t_o, sw[:, 0], grid, hold=False),
                             resample(t_o, sw[:, 1], grid, hold=False)])
        u = np.column_stack([resample(t_a, a[:, 0], grid, hold=True),
                             resample(t_a, a[:, 1], grid, hold=True)])
    return grid, y, u


def load_id_data(paths: list[str | Path], *, ts_s: float, axes: str = "n", skip_s: float = 1.0,
                 ulog: dict[str, str | None] | None = None) -> IdData:
    """Identification data from one or more recordings, concatenated in the order given.
    A `.ulg` path is a PX4 flight log, read by rig/sysid/ulog.py (`ulog`: its `payload` and
    `input_topic` options); `IdData.notes` says which windows and modes it used.

    Concatenating recordings joins unrelated flights; the delay embedding then sees q - 1
    snapshots that straddle the join. With one long training flight (the usual case) there
    is no join.
    """
    if axes not in AXES:
        raise RecordingError(f"axes: expected one of {', '.join(AXES)}, got {axes!r}")
    ts, ys, us, sources, notes = [], [], [], [], []
    out_names, in_names = AXES[axes]
    for p in paths:
        path = Path(p)
        path = path / "run.mcap" if path.is_dir() else path
        if path.suffix == ".ulg":
            from rig.sysid.ulog import load_ulog_data

            d, used = load_ulog_data(path, ts_s=ts_s, axes=axes, **{k: v for k, v in (ulog or {}).items() if v})
            t, y, u, names = d.t, d.y, d.u, d.output_names
            notes.append(f"{path.name}: {used.describe()}")
        else:
            (t, y, u), names = _one(path, ts_s, axes, skip_s), AXES[axes][0]
        if ts and names != out_names:
            raise RecordingError(f"{path}: its outputs ({', '.join(names)}) differ from the other "
                                 f"recordings' ({', '.join(out_names)})")
        out_names = names
        ts.append(t - t[0] + (ts[-1][-1] + ts_s if ts else 0.0))
        ys.append(y)
        us.append(u)
        sources.append({"path": str(path), "sha256": sha256_of(path)})
    return IdData(np.concatenate(ts), np.concatenate(ys), np.concatenate(us), ts_s, out_names,
                  in_names, sources, notes)
