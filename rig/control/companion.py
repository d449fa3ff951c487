"""The companion's controllers behind one interface: `update(odometry, r, t) -> CompanionOutput`.

- `VelocityPassThrough` (controller: pid): sends the reference as a North velocity setpoint
  (East velocity 0, altitude by position, as PX4 needs every axis); the fc's PX4 velocity
  PID does the control. This is the baseline and the training flight.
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
        self.alt_z = -profile.scenario.hover_alt_m  # PX4 needs every axis: altitude by position
        self.dither = make_dither(profile.scenario, seed=profile.seed, duration_s=profile.duration_s)
        self.with_dither = profile.scenario.dither_mps2 > 0
        self.pulse = make_accel_pulse(profile.scenario) if profile.scenario.kind == "accel_pulse" else None

    def update(self, odom: VehicleOdometry, r_mps: float, t_s: float) -> CompanionOutput:
        del odom
        z = [None, None, self.alt_z]
        if self.pulse is not None:  # acceleration only: the North axis is force-driven
            a = self.pulse(t_s)
            return CompanionOutput(setpoint=TrajectorySetpoint(position=z, acceleration=[a, 0.0, None]), u=[a])
        # PX4's rules: x and y in pairs, every axis set (East velocity 0, altitude by position)
        acc = [self.dither(t_s), 0.0, None] if self.with_dither else [None, None, None]
        sp = TrajectorySetpoint(position=z, velocity=[r_mps, 0.0, None], acceleration=acc)
        return CompanionOutput(setpoint=sp, u=[r_mps])
