"""The companion's controllers behind one interface: `update(odometry, r, t) -> CompanionOutput`.

- `VelocityPassThrough` (controller: pid): sends the reference as a North velocity setpoint;
  the fc's PX4 velocity PID does the control. This is the baseline and the training flight.
- `MpcCompanion` (controller: mpc): rig/control/mpc_companion.py.

rig/cores/companion.py picks one for a profile and runs it on the companion's tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rig.messages import TrajectorySetpoint, VehicleOdometry
from rig.profile import Profile
from rig.scenario import make_accel_pulse, make_dither


@dataclass
class CompanionOutput:
    setpoint: TrajectorySetpoint
    u: list[float]
    status: str = "pass-through"
    iterations: int = 0
    solve_wall_s: float = 0.0
    solve_cpu_s: float = 0.0
    deadline_met: bool = True
    fallbacks: int = 0
    objective: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)
    plan: list[float] = field(default_factory=list)  # planned inputs (for the 3D scene)
    plan_dt_s: float = 0.0


class VelocityPassThrough:
    """North velocity setpoint = the reference, plus an optional acceleration feed-forward
    dither (PX4: velocity and acceleration on one axis = PID with feed-forward)."""

    name = "pid"

    def __init__(self, profile: Profile) -> None:
        self.dither = make_dither(profile.scenario, seed=profile.seed, duration_s=profile.duration_s)
        self.with_dither = profile.scenario.dither_mps2 > 0
        self.pulse = make_accel_pulse(profile.scenario) if profile.scenario.kind == "accel_pulse" else None

    def update(self, odom: VehicleOdometry, r_mps: float, t_s: float) -> CompanionOutput:
        del odom
        if self.pulse is not None:  # acceleration only: the North axis is force-driven
            a = self.pulse(t_s)
            return CompanionOutput(setpoint=TrajectorySetpoint(acceleration=[a, None, None]), u=[a])
        acc = self.dither(t_s) if self.with_dither else None
        sp = TrajectorySetpoint(velocity=[r_mps, None, None], acceleration=[acc, None, None])
        return CompanionOutput(setpoint=sp, u=[r_mps])
