"""companion node: the offboard controller on its own clock (Ts), like the thesis's Jetson.

Every Ts (absolute deadlines): take the newest `fc/odometry`, evaluate the scenario's North
velocity reference at the odometry's sim time, run the controller and send `fc/setpoint`:
- `pid`: velocity pass-through, tracked by the fc's velocity PID (PX4's default behaviour);
- `mpc`: a North acceleration setpoint from the MPC on the identified model.
East and Down are left to the fc (null fields: position hold). `companion/stats` carries
solve time, CPU time, status and deadline per tick.
"""

from __future__ import annotations

import time

from rig.clock import Ticker
from rig.control.companion import make_controller
from rig.messages import CompanionStats, TrajectorySetpoint, VehicleOdometry
from rig.node import NodeContext, log, run_node
from rig.scenario import make_reference


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    cfg = prof.nodes.companion
    bus = ctx.bus
    controller = make_controller(prof, ctx.run_dir)
    reference = make_reference(prof.scenario, seed=prof.seed, duration_s=prof.duration_s)
    odometry = bus.subscribe("fc/odometry", VehicleOdometry, maxsize=16)
    pub_sp = bus.publisher("fc/setpoint", TrajectorySetpoint, control=True)
    pub_stats = bus.publisher("companion/stats", CompanionStats)
    bus.announce()
    log(f"controller {controller.name}, Ts {cfg.ts_s * 1e3:.0f} ms")
    latest: VehicleOdometry | None = None
    latest_wall = 0.0
    ticker = Ticker(cfg.ts_s)
    last_tick = time.monotonic()
    while not ctx.stopping:
        ticker.wait()
        tick = time.monotonic()
        period, last_tick = tick - last_tick, tick
        newest = odometry.latest()
        if newest is not None:
            latest, latest_wall = newest, tick
        ctx.beat()
        if latest is None:
            continue
        t_s = latest.stamp_ns / 1e9 + (tick - latest_wall) * prof.nodes.sim.time_scale
        r = reference(t_s)
        out = controller.update(latest, r, t_s)
        pub_sp.put(out.setpoint)
        pub_stats.put(CompanionStats(
            stamp_ns=latest.stamp_ns, controller=controller.name, status=out.status,
            iterations=out.iterations, solve_wall_s=out.solve_wall_s, solve_cpu_s=out.solve_cpu_s,
            cycle_s=time.monotonic() - tick, period_s=period, deadline_met=out.deadline_met,
            overruns=ticker.overruns, fallbacks=out.fallbacks, objective=out.objective,
            u=out.u, reference_velocity=r, odom_age_s=tick - latest_wall))
    close = getattr(controller, "close", None)
    if close is not None:
        close()


def main() -> None:
    run_node("companion", run)


if __name__ == "__main__":
    main()
