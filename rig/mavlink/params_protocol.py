"""The MAVLink parameter protocol on the fc, as PX4 answers it.

    ps = ParamServer(fc, commander)
    ps.handle(t_ns, msg)         # PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET
    ps.pending(max_n=20)         # PARAM_VALUE replies due (a list request streams, not bursts)

- The parameters are the ones `rig params` prints (param_names.px4_table), plus the
  commander's MIS_TAKEOFF_ALT, MPC_TKO_SPEED, MPC_LAND_SPEED, COM_DISARM_LAND, in that order;
  param_index is the position in it and param_count its length.
- Types as PX4 sends them: MAV_PARAM_TYPE_REAL32 as the float; MAV_PARAM_TYPE_INT32 with the
  int32's bytes in param_value (PX4's "bytewise" encoding, what MAVSDK and QGroundControl
  expect from PX4).
- PARAM_SET of a known name within range sets it (gains, limits and timeouts at once: the fc
  flies the new value from its next step; filters and loop rates are refused live, set them
  from a parameter file) and answers PARAM_VALUE with the value now in force. An unknown
  name gets no PARAM_VALUE (as PX4: the client times out) and a STATUSTEXT; a value out of
  range or a read-only parameter gets the unchanged value back and a STATUSTEXT saying why.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from typing import Any

from rig.control.px4.commander import COMMANDER_PARAMS, Commander
from rig.control.px4.param_names import INT32, LIVE, REAL32, check_value, px4_table, refresh, set_px4
from rig.mavlink.px4 import mavlink


def encode(value: float, ptype: int) -> float:
    """param_value for PX4: INT32 as its bytes read as a float, REAL32 as is."""
    if ptype == INT32:
        return struct.unpack("<f", struct.pack("<i", int(round(value))))[0]
    return float(value)


def decode(param_value: float, ptype: int) -> float:
    """The number a PARAM_SET / PARAM_VALUE carries (inverse of `encode`)."""
    if ptype == INT32:
        return float(struct.unpack("<i", struct.pack("<f", param_value))[0])
    return float(param_value)


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


class ParamServer:
    def __init__(self, fc: Any, commander: Commander | None = None) -> None:
        self.fc = fc
        self.commander = commander
        self._queue: deque[tuple[str, int]] = deque()  # (name, index) replies due
        self.texts: list[str] = []  # refusals to tell (the endpoint sends them as STATUSTEXT)
        self.sets: dict[str, int] = {}  # name -> accepted PARAM_SETs

    # ------------------------------------------------------------ the table
    def names(self) -> list[str]:
        out = list(px4_table(self.fc.params))
        if self.commander is not None:
            out += list(COMMANDER_PARAMS)
        return out

    def value(self, name: str) -> tuple[float, int]:
        if name in COMMANDER_PARAMS and self.commander is not None:
            return self.commander.param(name), REAL32
        p = px4_table(self.fc.params)[name]
        return p.value, p.ptype

    def message(self, name: str, index: int, count: int) -> Any:
        value, ptype = self.value(name)
        return mavlink.MAVLink_param_value_message(name.encode(), encode(value, ptype), ptype, count, index)

    # ------------------------------------------------------------ requests
    def handle(self, t_ns: int, msg: Any) -> bool:
        """One message; True if it was a parameter message (answered or refused)."""
        mtype = msg.get_type()
        if mtype == "PARAM_REQUEST_LIST":
            self._queue.extend((n, i) for i, n in enumerate(self.names()))
            return True
        if mtype == "PARAM_REQUEST_READ":
            names = self.names()
            idx = int(msg.param_index)
            if idx >= 0:
                if idx < len(names):
                    self._queue.append((names[idx], idx))
                return True
            name = _name(msg.param_id)
            if name in names:
                self._queue.append((name, names.index(name)))
            else:
                self.texts.append(f"Parameter {name} not found")
            return True
        if mtype == "PARAM_SET":
            self._set(_name(msg.param_id), float(msg.param_value), int(msg.param_type))
            return True
        return False

    def _set(self, name: str, raw: float, ptype: int) -> None:
        names = self.names()
        if name not in names:
            self.texts.append(f"Parameter {name} not found")
            return
        _, own_type = self.value(name)
        value = decode(raw, INT32 if ptype in (mavlink.MAV_PARAM_TYPE_INT32, INT32) else REAL32)
        if own_type == INT32 and ptype not in (mavlink.MAV_PARAM_TYPE_INT32,):
            value = float(raw)  # a client that sends an int parameter as a float
        why = self._apply(name, value)
        if why:
            self.texts.append(f"Param {why}"[:50])
        else:
            self.sets[name] = self.sets.get(name, 0) + 1
        self._queue.append((name, names.index(name)))  # the value now in force

    def _apply(self, name: str, value: float) -> str:
        if not math.isfinite(value):
            return f"{name}: not a finite number"
        if name in COMMANDER_PARAMS and self.commander is not None:
            return self.commander.set_param(name, value)
        if name not in LIVE:
            return f"{name} is set at start only"
        why = check_value(self.fc.params, name, value)
        if why:
            return why
        set_px4(self.fc.params, name, value)
        refresh(self.fc)
        return ""

    def pending(self, max_n: int = 20) -> list[Any]:
        """PARAM_VALUE messages due now, at most `max_n` (the rest on the next call)."""
        out = []
        count = len(self.names())
        while self._queue and len(out) < max_n:
            name, idx = self._queue.popleft()
            out.append(self.message(name, idx, count))
        return out


__all__ = ["ParamServer", "decode", "encode"]
