"""A PX4 parameter file (QGroundControl's "Save to file") as the fc's tuning.

    pf = read_params_file("vehicle.params")     # ParamsFileError: one line, file:line and why
    pf.values          # {"MPC_XY_VEL_P_ACC": 2.5, ...}  the names this fc has
    pf.unknown         # ["SYS_AUTOSTART", ...]          names it has not (warnings, not errors)
    apply_params_file(params, pf)                 # FcParams changed in place (range-checked)

The format QGroundControl writes: `#` comment lines, then one parameter a line, tab-separated
(any whitespace is accepted)::

    # Vehicle-Id Component-Id Name Value Type
    1	1	MPC_XY_VEL_P_ACC	2.500000000000000000	9

Type is MAV_PARAM_TYPE (6 INT32, 9 REAL32; 1-10 accepted). Only the autopilot's lines
(component 1) are the fc's: lines of other components (a camera, a gimbal) are skipped.
A value out of range (param_names.RANGES) or a line that is not five fields is an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from rig.control.px4.param_names import RANGES, check_value, set_px4
from rig.control.px4.params import FcParams
from rig.errors import RigError


class ParamsFileError(RigError):
    """A parameter file that cannot be used (one line: where and why)."""


@dataclass
class ParamsFile:
    path: str
    values: dict[str, float] = field(default_factory=dict)  # known names, in file order
    unknown: list[str] = field(default_factory=list)  # names this fc does not have
    extra: dict[str, float] = field(default_factory=dict)  # names `extra_names` accepts (commander)

    def warnings(self) -> list[str]:
        return [f"{self.path}: parameter {n} is not one of this fc's (ignored)" for n in self.unknown]


def read_params_file(path: str | Path, extra_names: dict[str, tuple[float, float]] | None = None
                     ) -> ParamsFile:
    """Parse and range-check a parameter file; `extra_names`: further names (and ranges)
    this run accepts besides the fc's (the commander's MIS_TAKEOFF_ALT ...)."""
    p = Path(path)
    extra_names = extra_names or {}
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParamsFileError(f"nodes.fc.params_file: {p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsFileError(f"nodes.fc.params_file: {p}: cannot read it ({exc.__class__.__name__})") from None
    out = ParamsFile(str(p))
    probe = FcParams()
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{p}:{no}"
        parts = line.split()
        if len(parts) != 5:
            raise ParamsFileError(f"{where}: expected 5 fields (vehicle-id component-id name value "
                                  f"type), got {len(parts)}")
        vid, cid, name, sval, stype = parts
        try:
            int(vid)
            comp = int(cid)
            ptype = int(stype)
            value = float(sval)
        except ValueError:
            raise ParamsFileError(f"{where}: {name}: ids and type must be integers and the value a "
                                  f"number, got {' '.join(parts[:2])} {sval} {stype}") from None
        if not 1 <= ptype <= 10:
            raise ParamsFileError(f"{where}: {name}: type {ptype} is not a MAV_PARAM_TYPE (1-10)")
        if comp != 1:
            continue  # another component's parameter (camera, gimbal ...)
        if not math.isfinite(value):
            raise ParamsFileError(f"{where}: {name} = {sval}: not a finite number")
        if name in extra_names:
            lo, hi = extra_names[name]
            if not lo <= value <= hi:
                raise ParamsFileError(f"{where}: {name} = {value:g} is out of range [{lo:g}, {hi:g}]")
            out.extra[name] = value
        elif name in RANGES:
            why = check_value(probe, name, value)
            if why:
                raise ParamsFileError(f"{where}: {why}")
            out.values[name] = value
        else:
            out.unknown.append(name)
    return out


def apply_params_file(params: FcParams, pf: ParamsFile) -> None:
    """Set every known parameter of `pf` on `params` (in file order). MC_*RATE_K before the
    integrator limits, so MC_xR_INT_LIM keeps the value the file gives."""
    order = sorted(pf.values, key=lambda n: 0 if n.endswith("RATE_K") else 1)
    for name in order:
        set_px4(params, name, pf.values[name])


__all__ = ["ParamsFile", "ParamsFileError", "apply_params_file", "read_params_file"]
