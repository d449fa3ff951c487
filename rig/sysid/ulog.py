"""Identification data from a real PX4 flight log (ULog), read with pyulog.

    data, used = load_ulog_data("flight.ulg", ts_s=0.1, payload="debug_vect.x")
    used.modes          # ('OFFBOARD',): the flight modes whose windows were used
    model = fit_dmdc(data.y, data.u, q=20, ...)

What PX4 logs that matches what the rig identifies from (rig/sysid/data.py):
- u, the North (and East) acceleration setpoint the fc applied: `vehicle_local_position_setpoint`
  `acceleration[0..1]`, the output of PX4's velocity loop (the rig's `fc/acc_setpoint`), by
  default; `input="trajectory_setpoint"` takes the setpoint the companion sent instead (finite
  only in acceleration offboard);
- y, the North (and East) velocity from `vehicle_local_position` `vx`, `vy`, and the payload's
  swing angle from a topic and field the user names (`payload="topic.field"`), where the
  vehicle logs one; without it the model has velocity outputs only.

The windows used are the offboard ones (`vehicle_status.nav_state` 14) when the log has any,
otherwise every armed window; `used.modes` names the modes the windows were flown in, since a
model identified in loiter or position mode sees PX4's own position loop closed around it.
Windows shorter than `min_window_s` are dropped; the rest are joined, as recordings are.

`write_ulog` writes a rig recording's signals in the same topics and fields, so a rig flight
opens in PX4's log tools (PlotJuggler, Flight Review) and the reader is tested against a
flight whose truth is known.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.errors import RecordingError
from rig.record import load_recording
from rig.sysid.iddata import IdData, resample, sha256_of

NAV_STATES = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER",
              5: "AUTO_RTL", 10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD",
              15: "STAB", 17: "AUTO_TAKEOFF", 18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET",
              20: "AUTO_PRECLAND", 21: "ORBIT", 22: "AUTO_VTOL_TAKEOFF"}
OFFBOARD = 14
ARMED = 2  # vehicle_status.arming_state
INPUTS = ("vehicle_local_position_setpoint", "trajectory_setpoint")


@dataclass(frozen=True)
class UlogWindows:
    """What `load_ulog_data` used: the modes flown, the windows (s from the log's start)."""

    modes: tuple[str, ...]
    windows: tuple[tuple[float, float], ...]
    input_topic: str

    def describe(self) -> str:
        spans = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in self.windows)
        note = "" if self.modes == ("OFFBOARD",) else (
            " (not offboard: PX4's own position loop was closed around the vehicle, so the model "
            "includes it)")
        return f"{self.input_topic} in {'/'.join(self.modes)}: {spans}{note}"


def _open(path: Path) -> object:
    from pyulog import ULog  # noqa: PLC0415 - imported here: `rig identify` on MCAP never needs it

    if not path.is_file():
        raise RecordingError(f"{path}: no such ULog file")
    try:
        return ULog(str(path))
    except Exception as exc:  # noqa: BLE001 - pyulog raises bare exceptions (struct, index, value) on bad files
        raise RecordingError(f"{path}: not a readable ULog ({type(exc).__name__}: {exc})") from None


def _topic(ulog: object, path: Path, name: str, fields: list[str]) -> tuple[np.ndarray, list[np.ndarray]]:
    """(t in s, [field arrays as float64]) of the first instance of topic `name`."""
    try:
        d = ulog.get_dataset(name)  # type: ignore[attr-defined]  # pyulog has no type hints
    except (KeyError, IndexError, ValueError):
        raise RecordingError(f"{path}: the log has no {name} topic") from None
    missing = [f for f in fields if f not in d.data]
    if missing:
        raise RecordingError(f"{path}: {name} has no field {missing[0]} "
                             f"(it has {', '.join(sorted(k for k in d.data if k != 'timestamp'))})")
    t = d.data["timestamp"].astype(np.float64) / 1e6
    return t, [d.data[f].astype(np.float64) for f in fields]


def _windows(ulog: object, path: Path, t_ok: tuple[float, float], min_window_s: float
             ) -> tuple[list[tuple[float, float]], tuple[str, ...]]:
    t, (nav, arm) = _topic(ulog, path, "vehicle_status", ["nav_state", "arming_state"])
    nav_i = nav.astype(int)
    want = nav_i == OFFBOARD if np.any((nav_i == OFFBOARD) & (arm == ARMED)) else np.ones_like(nav_i, bool)
    want &= arm == ARMED
    ends = np.append(t[1:], np.inf)
    spans: list[tuple[float, float]] = []
    modes: set[int] = set()
    for i in np.flatnonzero(want):
        a, b = max(t[i], t_ok[0]), min(ends[i], t_ok[1])
        if b <= a:
            continue
        if spans and abs(spans[-1][1] - a) < 1e-9:
            spans[-1] = (spans[-1][0], b)
        else:
            spans.append((a, b))
        modes.add(int(nav_i[i]))
    spans = [s for s in spans if s[1] - s[0] >= min_window_s]
    if not spans:
        raise RecordingError(f"{path}: no armed window of at least {min_window_s:g} s to identify from")
    return spans, tuple(NAV_STATES.get(m, f"nav_state {m}") for m in sorted(modes))


def load_ulog_data(path: str | Path, *, ts_s: float, axes: str = "n", payload: str | None = None,
                   input_topic: str = INPUTS[0], min_window_s: float = 5.0
                   ) -> tuple[IdData, UlogWindows]:
    """Identification data from a ULog, resampled to `ts_s` (see the module docstring)."""
    path = Path(path)
    if axes not in ("n", "ne"):
        raise RecordingError(f"axes: expected n or ne, got {axes!r}")
    if input_topic not in INPUTS:
        raise RecordingError(f"--ulog-input: expected one of {', '.join(INPUTS)}, got {input_topic!r}")
    ulog = _open(path)
    n_ax = 1 if axes == "n" else 2
    t_v, vel = _topic(ulog, path, "vehicle_local_position", ["vx", "vy"][:n_ax])
    dt = float(np.median(np.diff(t_v))) if len(t_v) > 1 else np.inf
    if ts_s < 0.999 * dt:  # as for a recording: a finer grid adds no information
        raise RecordingError(f"{path}: --ts {ts_s:g} s is finer than the logged "
                             f"vehicle_local_position ({dt * 1e3:.0f} ms a sample)")
    t_u, acc = _topic(ulog, path, input_topic, [f"acceleration[{i}]" for i in range(n_ax)])
    sw: list[np.ndarray] = []
    t_p = t_v
    if payload:
        topic, _, fld = payload.rpartition(".")
        if not topic or not fld:
            raise RecordingError(f"--payload: expected TOPIC.FIELD (e.g. debug_vect.x), got {payload!r}")
        fields = [fld] if n_ax == 1 else [fld, fld.replace("x", "y") if fld.endswith("x") else fld]
        t_p, sw = _topic(ulog, path, topic, fields[:n_ax])
    ok = np.all(np.isfinite(np.column_stack(acc)), axis=1)
    if ok.sum() < 10:
        raise RecordingError(f"{path}: {input_topic} has no finite acceleration setpoint "
                             f"(it is set only in acceleration offboard; try --ulog-input "
                             f"{INPUTS[0]})")
    t_u, acc = t_u[ok], [a[ok] for a in acc]
    span = (max(t_v[0], t_u[0], t_p[0]), min(t_v[-1], t_u[-1], t_p[-1]))
    spans, modes = _windows(ulog, path, span, min_window_s)
    ts, ys, us = [], [], []
    for a, b in spans:
        grid = a + ts_s * np.arange(int(np.floor((b - a) / ts_s)) + 1)
        y = [resample(t_v, v, grid, hold=False) for v in vel]
        y += [resample(t_p, s, grid, hold=False) for s in sw]
        u = [resample(t_u, x, grid, hold=True) for x in acc]
        ts.append(grid - grid[0] + (ts[-1][-1] + ts_s if ts else 0.0))
        ys.append(np.column_stack(y))
        us.append(np.column_stack(u))
    names_v = ("v_n", "v_e")[:n_ax]
    names_s = ("swing_n", "swing_e")[:n_ax] if payload else ()
    data = IdData(np.concatenate(ts), np.concatenate(ys), np.concatenate(us), ts_s,
                  names_v + names_s, ("acc_sp_n", "acc_sp_e")[:n_ax],
                  [{"path": str(path), "sha256": sha256_of(path)}])
    t0 = float(ulog.start_timestamp) / 1e6  # type: ignore[attr-defined]  # pyulog: no hints
    used = UlogWindows(modes, tuple((a - t0, b - t0) for a, b in spans), input_topic)
    return data, used


# --- writing ------------------------------------------------------------------------------

_TYPES = {"uint64_t": "Q", "float": "f", "uint8_t": "B", "bool": "?"}


class _Topic:
    def __init__(self, msg_id: int, name: str, fields: list[tuple[str, str]]):
        self.msg_id, self.name, self.fields = msg_id, name, fields
        fmt = "<"
        for typ, _name in fields:
            base, _, n = typ.partition("[")
            fmt += (n.rstrip("]") if n else "") + _TYPES[base]
        self.struct = struct.Struct(fmt)


def _msg(kind: bytes, body: bytes) -> bytes:
    return struct.pack("<HB", len(body), kind[0]) + body


def write_ulog(path: Path, topics: dict[str, tuple[list[tuple[str, str]], list[tuple]]],
               *, sys_name: str = "hitl-rig") -> None:
    """Write a ULog (format version 1) with the given topics: name -> (fields as (type, name)
    with `uint64_t timestamp` first, rows of values). Rows of all topics are written in
    timestamp order, as PX4's logger does."""
    tops = [_Topic(i, name, fields) for i, (name, (fields, _rows)) in enumerate(topics.items())]
    rows = sorted(((r[0], i, r) for i, (_f, rs) in enumerate(topics.values()) for r in rs),
                  key=lambda x: (x[0], x[1]))
    t_start = rows[0][0] if rows else 0
    out = bytearray(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", t_start))
    out += _msg(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    key = b"char[%d] sys_name" % len(sys_name)
    out += _msg(b"I", bytes([len(key)]) + key + sys_name.encode())
    for tp in tops:
        out += _msg(b"F", f"{tp.name}:{''.join(f'{t} {n};' for t, n in tp.fields)}".encode())
    for tp in tops:
        out += _msg(b"A", struct.pack("<BH", 0, tp.msg_id) + tp.name.encode())
    for _t, i, r in rows:
        tp = tops[i]
        out += _msg(b"D", struct.pack("<H", tp.msg_id) + tp.struct.pack(*r))
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(bytes(out))
    tmp.replace(path)


def recording_to_ulog(mcap: Path, out: Path) -> int:
    """A rig recording's identification signals as a ULog in PX4's topics (see the module
    docstring); the payload angle goes to `debug_vect` x (North) and y (East). Returns the
    number of data messages written."""
    rec = load_recording(mcap, topics=["fc/odometry", "fc/acc_setpoint"])
    odom, acc = rec.get("fc/odometry"), rec.get("fc/acc_setpoint")
    if len(odom) < 10 or len(acc) < 10:
        raise RecordingError(f"{mcap}: no fc/odometry or fc/acc_setpoint to export")
    us = [m.stamp_ns // 1000 for m in odom]
    lpos = [(t, *m.position, *m.velocity) for t, m in zip(us, odom)]
    dbg = [(t, m.swing_n, m.swing_e, 0.0) for t, m in zip(us, odom)]
    sp = [(m.stamp_ns // 1000, *m.acceleration) for m in acc]
    # armed from the first sample, offboard from the same instant as the MCAP path's window
    # (rig/sysid/data.py skips the first second, the take-over)
    t_off = max(odom[0].stamp_ns, acc[0].stamp_ns) // 1000 + 1_000_000
    status = [(us[0], 4, ARMED), (t_off, OFFBOARD, ARMED)]
    write_ulog(out, {
        "vehicle_local_position": ([("uint64_t", "timestamp"), ("float", "x"), ("float", "y"),
                                    ("float", "z"), ("float", "vx"), ("float", "vy"),
                                    ("float", "vz")], lpos),
        "vehicle_local_position_setpoint": ([("uint64_t", "timestamp"),
                                             ("float[3]", "acceleration")], sp),
        "debug_vect": ([("uint64_t", "timestamp"), ("float", "x"), ("float", "y"),
                        ("float", "z")], dbg),
        "vehicle_status": ([("uint64_t", "timestamp"), ("uint8_t", "nav_state"),
                            ("uint8_t", "arming_state")], status),
    })
    return len(lpos) + len(sp) + len(dbg) + len(status)
