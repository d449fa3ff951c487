"""The companion's controller protocol: what a controller must be for the rig to fly it.

    nodes:
      companion:
        controller: "examples.lqr_companion:LqrCompanion"   # or pid, mpc

A controller is a class; the rig constructs it once per flight and calls `update` on every
companion tick (every `nodes.companion.ts_s`), in either scheduler:

    ctl = Cls(profile, model_file)            # model_file: Path if `needs_model`, else None
    out = ctl.update(odometry, r_mps, t_s)    # -> TrajectorySetpoint or CompanionOutput
    ctl.close()                               # optional, at the end of the flight

The rig's own controllers (`VelocityPassThrough`, `MpcCompanion`) are this protocol too.
rig/control/plugin.py loads and checks a user's class, and times it (its compute).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from rig.control.companion import CompanionOutput
from rig.messages import TrajectorySetpoint, VehicleOdometry


@runtime_checkable
class CompanionController(Protocol):
    """A companion controller: the odometry, the reference and the time in, a setpoint out.

    Construction: `Cls(profile, model_file)`. `profile` is the run's resolved `Profile`
    (rig/profile.py: `nodes.companion.ts_s`, `scenario.hover_alt_m`, `noise`, ...);
    `model_file` is the identified linear model of the plant (a `.npz`, load it with
    `rig.sysid.model.LinearModel.load`) when the class sets `needs_model = True`, built from a
    training flight if absent exactly as for the MPC, else None. Raise in the constructor
    for anything you cannot fly (a bad model, a missing setting): `rig up` then stops
    before anything starts (exit 2), with your exception's message.

    `update(odometry, r_mps, t_s)`, once per tick:
    - `odometry`: the fc's newest `VehicleOdometry` (NED, SI units: `position`,
      `velocity` [m/s], `q` attitude quaternion, `swing_n`/`swing_e` the payload's cable
      angles [rad], `stamp_ns` sim time);
    - `r_mps`: the scenario's North velocity reference at this tick, m/s;
    - `t_s`: the tick's sim time, s (the same in lockstep and real time).
    Return either
    - a `TrajectorySetpoint` (PX4's trajectory_setpoint: position / velocity / acceleration,
      NED, None for an axis left out; PX4 wants x and y in pairs and every axis set), or
    - a `CompanionOutput` (rig/control/companion.py): the setpoint plus optional stats,
      `u` (the inputs you applied), `status` (a short word, e.g. "optimal"), `iterations`
      (an iterative solver's work: what `rig calibrate` fits the compute model on),
      `deadline_met`, `fallbacks`, `objective`.
    The rig measures the call's wall and CPU time itself (real time), or takes it from the
    compute model (lockstep): do not sleep or time yourself. An exception raised here ends
    the run with exit 3, naming the companion and the exception.

    `name` (class attribute): a short label for summaries (default: the class name).
    `close()` (optional): release what the constructor took.
    """

    def update(self, odometry: VehicleOdometry, r_mps: float, t_s: float
               ) -> TrajectorySetpoint | CompanionOutput:
        """One tick: the setpoint to send now (see the class docstring)."""
        ...

