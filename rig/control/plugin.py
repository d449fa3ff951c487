"""A user's controller class as the companion's controller (`controller: "package.module:Class"`).

    cls = load_class("examples.lqr_companion:LqrCompanion")   # RigError (exit 2) if unusable
    check_plugin(profile, model_file)                          # built once before a flight
    ctl = PluginCompanion(profile, model_file, compute)        # in the companion core
    out = ctl.update(odometry, r_mps, t_s)                     # -> CompanionOutput, timed

The protocol the class implements is rig/control/protocol.py. The module is imported with
the directory the rig was started from on the path (and `$RIG_PLUGIN_PATH`, which the
launcher's first load sets so that the companion process finds the same module).

Its compute: in real time each update's wall and CPU time are measured around the call
(emulation `slowdown` spins on top of it as for the MPC, `basis: cpu`); in lockstep the
profile's compute model gives the time (`fixed`, `measured`: the call timed in-process, or
`work`: fitted by `rig calibrate` from a real-time run of the same plug-in).
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
import time
from pathlib import Path

from rig.control.companion import CompanionOutput
from rig.control.compute import ComputeModel
from rig.control.emulation import Emulation, apply_emulation
from rig.errors import RigError
from rig.messages import TrajectorySetpoint, VehicleOdometry
from rig.profile import Profile

PATH_ENV = "RIG_PLUGIN_PATH"
"""Directories (os.pathsep) searched first for a plug-in's module."""

WHERE = "nodes.companion.controller"


class ControllerFailed(RigError):
    """The plug-in raised while flying: the run ends with exit 3, naming it."""

    exit_code = 3


def is_plugin(controller: str) -> bool:
    return ":" in controller


def _search_path() -> None:
    """The start directory on sys.path (and on the nodes' $RIG_PLUGIN_PATH)."""
    os.environ.setdefault(PATH_ENV, os.getcwd())
    for d in reversed(os.environ[PATH_ENV].split(os.pathsep)):
        if d and d not in sys.path:
            sys.path.insert(0, d)


def load_class(spec: str) -> type:
    """The class `spec` ("package.module:Class") names, checked against the protocol."""
    module_name, _, attr = spec.partition(":")
    _search_path()
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 - any import failure is the user's to fix
        raise RigError(f"{WHERE}: cannot import {module_name!r} ({type(exc).__name__}: {exc})") from None
    obj = module
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise RigError(f"{WHERE}: module {module_name!r} has no {attr!r}")
    if not inspect.isclass(obj):
        raise RigError(f"{WHERE}: {spec!r} is a {type(obj).__name__}, not a class")
    if not callable(getattr(obj, "update", None)):
        raise RigError(f"{WHERE}: class {spec!r} has no update(odometry, r_mps, t_s) method "
                       "(the protocol: rig/control/protocol.py)")
    try:
        inspect.signature(obj).bind(None, None)
        inspect.signature(obj.update).bind(None, None, None, None)
    except (TypeError, ValueError):
        raise RigError(f"{WHERE}: class {spec!r} must be constructed as Cls(profile, model_file) "
                       "and have update(self, odometry, r_mps, t_s) (rig/control/protocol.py)") from None
    return obj


def needs_model(profile: Profile) -> bool:
    """Whether the plug-in asks for the identified model (`needs_model = True`)."""
    return bool(getattr(load_class(profile.nodes.companion.controller), "needs_model", False))


def construct(profile: Profile, model_file: Path | None) -> object:
    """`Cls(profile, model_file)`; an exception there is bad input (exit 2), in one line."""
    spec = profile.nodes.companion.controller
    cls = load_class(spec)
    try:
        return cls(profile, model_file)
    except Exception as exc:  # noqa: BLE001 - the user's constructor, whatever it raises
        raise RigError(f"{WHERE}: {spec} raised at construction: {type(exc).__name__}: {exc}") from None


def check_plugin(profile: Profile, model_file: Path | None) -> None:
    """Build the plug-in once and close it: a class that cannot be built fails before a flight."""
    ctl = construct(profile, model_file)
    close = getattr(ctl, "close", None)
    if callable(close):
        close()


class PluginCompanion:
    """A user's controller behind the companion's interface, timed as the MPC is."""

    def __init__(self, profile: Profile, model_file: Path | None, compute: ComputeModel,
                 emulation_name: str = "hitl-rig") -> None:
        self.spec = profile.nodes.companion.controller
        self.ctl = construct(profile, model_file)
        self.name = str(getattr(self.ctl, "name", type(self.ctl).__name__))
        self.compute = compute
        emu = profile.nodes.companion.emulation
        self.emulation = Emulation() if compute.modelled else apply_emulation(emu, emulation_name)
        self.emulation.basis = "cpu"  # a plug-in's iterations have no calibrated cost here
        self.budget_s = profile.nodes.companion.mpc.solve_time_frac * profile.nodes.companion.ts_s

    def update(self, odom: VehicleOdometry, r_mps: float, t_s: float) -> CompanionOutput:
        w0, c0 = time.perf_counter(), time.thread_time()
        try:
            got = self.ctl.update(odom, r_mps, t_s)  # type: ignore[attr-defined]
        except Exception as exc:  # noqa: BLE001 - the user's code: named, exit 3
            raise ControllerFailed(f"companion: controller {self.spec} raised at t={t_s:.3f} s: "
                                   f"{type(exc).__name__}: {exc}") from None
        out = _as_output(got, self.spec, t_s)
        cpu = self.emulation.after_solve(time.thread_time() - c0, out.iterations)
        wall = time.perf_counter() - w0
        if self.compute.modelled:
            wall = cpu = self.compute.update_time_s(out.iterations, wall)
        out.solve_wall_s, out.solve_cpu_s = wall, cpu
        out.deadline_met = out.deadline_met and wall <= self.budget_s
        return out

    def close(self) -> None:
        close = getattr(self.ctl, "close", None)
        if callable(close):
            close()
        self.emulation.release()


def _as_output(got: object, spec: str, t_s: float) -> CompanionOutput:
    if isinstance(got, CompanionOutput):
        if not isinstance(got.setpoint, TrajectorySetpoint):
            raise ControllerFailed(f"companion: controller {spec} returned a CompanionOutput whose "
                                   f"setpoint is a {type(got.setpoint).__name__} at t={t_s:.3f} s")
        if got.status == "pass-through":
            got.status = "ok"  # calibrate skips pass-through ticks
        return got
    if isinstance(got, TrajectorySetpoint):
        acc = got.acceleration or [None]
        return CompanionOutput(setpoint=got, u=[float(acc[0])] if acc[0] is not None else [], status="ok")
    raise ControllerFailed(f"companion: controller {spec} returned a {type(got).__name__} at "
                           f"t={t_s:.3f} s, not a TrajectorySetpoint or CompanionOutput")
