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

from pathlib import Path

import numpy as np

from rig.errors import RecordingError
from rig.record import load_recording
from rig.sysid.iddata import IdData, resample, sha256_of
from rig.sysid.ulog import load_ulog_data

AXES = {
    "n": (("v_n", "swing_n"), ("acc_sp_n",)),
    "ne": (("v_n", "v_e", "swing_n", "swing_e"), ("acc_sp_n", "acc_sp_e")),
}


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
