"""The companion's whole tick as one core: the newest odometry in, a setpoint and stats out.

    core = CompanionCore(profile, model_file, compute)
    out = core.step(now_ns, odometry, period_s=..., overruns=...)
    out.setpoint, out.stats, out.events, out.compute_s

One tick (every Ts on the companion's own clock; `now_ns` is that clock):
- a new odometry whose sim time does not move forward is a replayed or forged one: counted
  in `rejected`, not used;
- an odometry older than 3 Ts means the controller would act on the past: the last safe
  setpoint is sent again (so the fc does not fail over on this side's account), with an
  `odometry_stale` event, and `odometry_fresh` when it is back;
- otherwise the scenario's reference at the odometry's sim time plus its age, the controller
  (PID pass-through or MPC), the setpoint and `companion/stats`.

`compute_s` is how long the update took: measured in real time, the compute model's in
lockstep (rig/control/compute.py). A scheduler that runs on virtual time delays the setpoint
by it; the wall-clock driver has already spent it. The fields only a scheduler knows (the
period since the last tick, overruns, the cycle time) come in as arguments or are its to set.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rig.control.companion import VelocityPassThrough
from rig.control.compute import ComputeModel
from rig.control.mpc_companion import MpcCompanion
from rig.control.plugin import PluginCompanion, is_plugin
from rig.messages import CompanionStats, Event, TrajectorySetpoint, VehicleOdometry
from rig.profile import Profile
from rig.scenario import make_reference

STALE_PERIODS = 3
"""An odometry older than this many Ts is stale."""


@dataclass
class CompanionTick:
    setpoint: TrajectorySetpoint | None  # None before the first odometry
    stats: CompanionStats | None
    events: list[Event] = field(default_factory=list)
    compute_s: float = 0.0  # the controller update's time (0 when nothing was computed)


def make_controller(profile: Profile, model_file: Path | None, compute: ComputeModel,
                    emulation_name: str = "hitl-rig") -> VelocityPassThrough | MpcCompanion | PluginCompanion:
    """The profile's controller (each one a `CompanionController`: rig/control/protocol.py)."""
    controller = profile.nodes.companion.controller
    if controller == "pid":
        return VelocityPassThrough(profile)
    if is_plugin(controller):
        return PluginCompanion(profile, model_file, compute, emulation_name)
    if model_file is None:
        raise ValueError("the MPC needs its model file (rig/models.py stages it)")
    return MpcCompanion(profile, model_file, compute, emulation_name)


class CompanionCore:
    """The companion node's tick; see the module docstring."""

    def __init__(self, profile: Profile, model_file: Path | None, compute: ComputeModel, *,
                 clock_scale: float = 1.0, emulation_name: str = "hitl-rig") -> None:
        """`clock_scale`: sim seconds per second of `now_ns` (the wall clock's time_scale)."""
        cfg = profile.nodes.companion
        self.controller = make_controller(profile, model_file, compute, emulation_name)
        self.reference = make_reference(profile.scenario, seed=profile.seed, duration_s=profile.duration_s)
        self.ts_s = cfg.ts_s
        self.clock_scale = clock_scale
        self.rejected: dict[str, int] = {}  # fc/odometry, by reason
        self.latest: VehicleOdometry | None = None
        self._latest_ns = 0  # `now_ns` when `latest` arrived
        self._stale = False
        self._last_setpoint: TrajectorySetpoint | None = None

    @property
    def name(self) -> str:
        return self.controller.name

    def step(self, now_ns: int, odometry: VehicleOdometry | None, *, received_ns: int | None = None,
             period_s: float = 0.0, overruns: int = 0) -> CompanionTick:
        """One tick at `now_ns`; `odometry`: the newest one since the last tick (or None),
        which arrived at `received_ns` on the same clock (default: now)."""
        if odometry is not None and self.latest is not None and odometry.stamp_ns <= self.latest.stamp_ns:
            self.rejected["stamp_out_of_order"] = self.rejected.get("stamp_out_of_order", 0) + 1
            odometry = None  # sim time only moves forward: a replayed or forged odometry
        if odometry is not None:
            self.latest, self._latest_ns = odometry, now_ns if received_ns is None else received_ns
        latest = self.latest
        if latest is None:
            return CompanionTick(None, None)
        age_ns = now_ns - self._latest_ns
        if age_ns > STALE_PERIODS * self.ts_s * 1e9:
            events = []
            if not self._stale:
                self._stale = True
                events.append(Event(stamp_ns=latest.stamp_ns, node="companion", kind="odometry_stale",
                                    detail=f"no fresh fc/odometry for {age_ns / 1e6:.0f} ms (> 3 Ts)"))
            return CompanionTick(self._last_setpoint, None, events)
        events = []
        if self._stale:
            self._stale = False
            events.append(Event(stamp_ns=latest.stamp_ns, node="companion", kind="odometry_fresh",
                                detail=f"fc/odometry back after {age_ns / 1e6:.0f} ms"))
        # integer ns, one division: in lockstep (scale 1) exactly the tick's sim time
        tick_ns = latest.stamp_ns + round(age_ns * self.clock_scale)  # the tick's sim time
        t_s = tick_ns / 1e9
        r = self.reference(t_s)
        out = self.controller.update(latest, r, t_s)
        out.setpoint.stamp_ns = tick_ns
        self._last_setpoint = out.setpoint
        stats = CompanionStats(
            stamp_ns=tick_ns, controller=self.controller.name, status=out.status,
            iterations=out.iterations, solve_wall_s=out.solve_wall_s, solve_cpu_s=out.solve_cpu_s,
            cycle_s=out.solve_wall_s, period_s=period_s, deadline_met=out.deadline_met,
            overruns=overruns, fallbacks=out.fallbacks, objective=out.objective, u=out.u,
            reference_velocity=r, odom_age_s=age_ns / 1e9, plan=out.plan, plan_dt_s=out.plan_dt_s)
        return CompanionTick(out.setpoint, stats, events, compute_s=out.solve_wall_s)

    def close(self) -> None:
        close = getattr(self.controller, "close", None)
        if close is not None:
            close()
