"""companion node: the offboard controller on its own clock (Ts), like the thesis's Jetson.

Every Ts (absolute deadlines): take the newest `fc/odometry`, evaluate the scenario's North
velocity reference at the odometry's sim time, run the controller and send `fc/setpoint`:
- `pid`: velocity pass-through, tracked by the fc's velocity PID (PX4's default behaviour);
- `mpc`: a North acceleration setpoint from the MPC on the identified model.
East and Down are left to the fc (null fields: position hold). `companion/stats` carries
solve time, CPU time, status and deadline per tick.

With `link.mode: mavlink` (issue 6) odometry comes in and setpoints go out over PX4's
MAVLink instead (rig/mavlink/companion_link.py: ODOMETRY + the swing DEBUG_VECT requested at
`link.odometry_hz`, SET_POSITION_TARGET_LOCAL_NED, DO_SET_MODE offboard, TIMESYNC); the
controller, its clock and `companion/stats` are the same. The odometry it got is recorded
on `companion/odometry`, the link's statistics on `mavlink/companion` once a second.
"""

from __future__ import annotations

import time

from rig.clock import Ticker
from rig.control.companion import make_controller
from rig.errors import RigError
from rig.messages import CompanionStats, TrajectorySetpoint, VehicleOdometry
from rig.badinput import BadInputReporter, bad_input_report
from rig.node import NodeContext, log, run_node
from rig.scenario import make_reference


class _MavlinkLink:
    """The companion's MAVLink side: one pymavlink connection and the CompanionLink core."""

    def __init__(self, ctx: NodeContext) -> None:
        from rig.mavlink import px4  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.companion_link import CompanionLink  # noqa: PLC0415
        from rig.mavlink.io import MavIO  # noqa: PLC0415
        from rig.mavlink.link import resolve  # noqa: PLC0415
        from rig.messages import LinkStats  # noqa: PLC0415

        urls = resolve(ctx.profile, ctx.run_dir)
        if not urls.companion:
            raise RigError("link.companion_url: no companion endpoint for the MAVLink link")
        self.io = MavIO.open(urls.companion, source_system=px4.SYSID,
                             source_component=px4.COMPANION_COMPID, side="companion",
                             baud=urls.baud, capacity_bytes_per_s=urls.capacity_bytes_per_s)
        self.core = CompanionLink(odometry_hz=ctx.profile.link.odometry_hz)
        self.pub_odom = ctx.bus.publisher("companion/odometry", VehicleOdometry)
        self.pub_stats = ctx.bus.publisher("mavlink/companion", LinkStats)
        self._last_stats = time.monotonic()
        self._lat: list[float] = []
        log(f"mavlink: companion on {urls.companion}")

    def receive(self) -> VehicleOdometry | None:
        wall = time.time_ns()
        newest = None
        for msg in self.io.poll():
            od = self.core.handle(msg, wall)
            if od is not None:
                newest = od
        self.io.send_all(self.core.tick(wall))
        if newest is not None:
            self.pub_odom.put(newest)
        now = time.monotonic()
        if now - self._last_stats >= 1.0:
            self._last_stats = now
            lat = sorted(self.core.take_latencies())
            c = self.core
            self.io.ignored_msgs = c.ignored
            st = self.io.stats(latency_ms=lat[len(lat) // 2] if lat else 0.0, latency_n=len(lat),
                               detail=(f"fc mode {_mode_name(c.fc_custom_mode)}, setpoints sent "
                                       f"{c.setpoints_sent}, offboard requests {c.mode_requests}"))
            st.stamp_ns = newest.stamp_ns if newest is not None else 0
            self.pub_stats.put(st)
        return newest

    def send(self, sp: TrajectorySetpoint, stamp_ns: int) -> None:
        self.io.send(self.core.setpoint_message(sp, stamp_ns // 1_000_000))

    def close(self) -> None:
        self.io.close()


def _mode_name(custom_mode: int | None) -> str:
    if custom_mode is None:
        return "unknown"
    from rig.mavlink.px4 import custom_mode_name  # noqa: PLC0415

    return custom_mode_name(custom_mode)


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    cfg = prof.nodes.companion
    bus = ctx.bus
    controller = make_controller(prof, ctx.run_dir)
    reference = make_reference(prof.scenario, seed=prof.seed, duration_s=prof.duration_s)
    link = _MavlinkLink(ctx) if prof.link.mode == "mavlink" else None
    odometry = bus.subscribe("fc/odometry", VehicleOdometry, maxsize=16) if link is None else None
    pub_sp = bus.publisher("fc/setpoint", TrajectorySetpoint, control=True) if link is None else None
    pub_stats = bus.publisher("companion/stats", CompanionStats)
    bus.announce()
    log(f"controller {controller.name}, Ts {cfg.ts_s * 1e3:.0f} ms")
    latest: VehicleOdometry | None = None
    latest_wall = 0.0
    ticker = Ticker(cfg.ts_s)
    last_tick = time.monotonic()
    reporter = BadInputReporter(ctx)
    stale_rejects: dict[str, int] = {}
    stale = False
    last_setpoint: TrajectorySetpoint | None = None
    while not ctx.stopping:
        ticker.wait()
        tick = time.monotonic()
        period, last_tick = tick - last_tick, tick
        newest = link.receive() if link is not None else odometry.latest()  # type: ignore[union-attr]
        if newest is not None and latest is not None and newest.stamp_ns <= latest.stamp_ns:
            stale_rejects["stamp_out_of_order"] = stale_rejects.get("stamp_out_of_order", 0) + 1
            newest = None  # sim time only moves forward: a replayed or forged odometry
        if newest is not None:
            latest, latest_wall = newest, tick
        ctx.beat()
        reporter.maybe(lambda: bad_input_report(bus, {"fc/odometry": stale_rejects}),
                       latest.stamp_ns if latest else 0)
        if latest is None:
            continue
        age = tick - latest_wall
        if age > 3 * cfg.ts_s:
            # Stale measurement: the controller would act on the past. Hold the last safe
            # command (resent, so the fc does not fail over to hold on this side's account).
            if not stale:
                stale = True
                ctx.event("odometry_stale", f"no fresh fc/odometry for {age * 1e3:.0f} ms (> 3 Ts)",
                          stamp_ns=latest.stamp_ns)
            if last_setpoint is not None:
                if link is not None:
                    link.send(last_setpoint, latest.stamp_ns)
                else:
                    pub_sp.put(last_setpoint)  # type: ignore[union-attr]
            continue
        if stale:
            stale = False
            ctx.event("odometry_fresh", f"fc/odometry back after {age * 1e3:.0f} ms", stamp_ns=latest.stamp_ns)
        t_s = latest.stamp_ns / 1e9 + (tick - latest_wall) * prof.nodes.sim.time_scale
        r = reference(t_s)
        out = controller.update(latest, r, t_s)
        last_setpoint = out.setpoint
        if link is not None:
            link.send(out.setpoint, latest.stamp_ns)
        else:
            pub_sp.put(out.setpoint)  # type: ignore[union-attr]
        pub_stats.put(CompanionStats(
            stamp_ns=latest.stamp_ns, controller=controller.name, status=out.status,
            iterations=out.iterations, solve_wall_s=out.solve_wall_s, solve_cpu_s=out.solve_cpu_s,
            cycle_s=time.monotonic() - tick, period_s=period, deadline_met=out.deadline_met,
            overruns=ticker.overruns, fallbacks=out.fallbacks, objective=out.objective,
            u=out.u, reference_velocity=r, odom_age_s=tick - latest_wall))
    close = getattr(controller, "close", None)
    if close is not None:
        close()
    if link is not None:
        link.close()


def main() -> None:
    run_node("companion", run)


if __name__ == "__main__":
    main()
