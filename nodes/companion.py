"""companion node: the companion core (rig/cores/companion.py) on its own clock (Ts), like
the thesis's Jetson.

Every Ts (absolute deadlines): hand the newest `fc/odometry` to the core, which evaluates the
scenario's North velocity reference, runs the controller and returns `fc/setpoint`:
- `pid`: velocity pass-through, tracked by the fc's velocity PID (PX4's default behaviour);
- `mpc`: a North acceleration setpoint from the MPC on the identified model.
East and Down are left to the fc (null fields: position hold). `companion/stats` carries
solve time, CPU time, status and deadline per tick.

With `link.mode: mavlink` odometry comes in and setpoints go out over PX4's
MAVLink instead (rig/mavlink/companion_link.py: ODOMETRY + the swing DEBUG_VECT requested at
`link.odometry_hz`, SET_POSITION_TARGET_LOCAL_NED, DO_SET_MODE offboard, TIMESYNC); the
controller, its clock and `companion/stats` are the same. The odometry it got is recorded
on `companion/odometry`, the link's statistics on `mavlink/companion` once a second.
"""

from __future__ import annotations

import time

from rig.badinput import BadInputReporter, bad_input_report
from rig.clock import Ticker
from rig.control.compute import ComputeModel
from rig.cores.companion import CompanionCore
from rig.errors import RigError
from rig.messages import CompanionStats, LinkStats, TrajectorySetpoint, VehicleOdometry
from rig.node import NodeContext, log, run_node


class _MavlinkLink:
    """The companion's MAVLink side: one pymavlink connection and the CompanionLink core."""

    def __init__(self, ctx: NodeContext) -> None:
        from rig.mavlink import px4  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.companion_link import CompanionLink  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.io import MavIO  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.link import resolve  # noqa: PLC0415 - pymavlink only when asked
        from rig.mavlink.trust import companion_gate  # noqa: PLC0415 - pymavlink only when asked

        urls = resolve(ctx.profile, ctx.run_dir)
        ln = ctx.profile.link
        if not urls.companion:
            raise RigError("link.companion_url: no companion endpoint for the MAVLink link")
        # odometry only from the fc's (signed) stream; setpoints only to the fc's address
        self.io = MavIO.open(urls.companion, source_system=ln.companion_sysid,
                             source_component=ln.companion_compid or px4.COMPANION_COMPID,
                             side="companion", baud=urls.baud,
                             capacity_bytes_per_s=urls.capacity_bytes_per_s,
                             gate=companion_gate(ln, px4.SYSID, px4.COMPID), bind=urls.bind,
                             allow_remote=urls.remote)
        self.core = CompanionLink(odometry_hz=ln.odometry_hz, stale_s=ln.odometry_stale_s)
        self.pub_odom = ctx.bus.publisher("companion/odometry", VehicleOdometry)
        self.pub_stats = ctx.bus.publisher("mavlink/companion", LinkStats)
        self._last_stats = time.monotonic()
        self._lat: list[float] = []
        log(f"mavlink: companion on {urls.companion}")

    def receive(self) -> VehicleOdometry | None:
        now_ns = time.monotonic_ns()  # its timers and TIMESYNC round trips: never the wall clock
        newest = None
        # all the fc's streams of one Ts (~400 frames/s): a budget of its own, larger than the
        # fc's per state, so a companion starved of CPU catches up instead of flying on ever
        # older odometry (the fc would refuse its setpoints as stale)
        for msg in self.io.poll(limit=1000, max_datagrams=4000, max_s=0.005):
            od = self.core.handle(msg, now_ns)
            if od is not None:
                newest = od
        self.io.send_all(self.core.tick(now_ns))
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
                                       f"{c.setpoints_sent}, offboard requests {c.mode_requests}, "
                                       f"stream re-requests {c.stream_rerequests}"))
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
    from rig.mavlink.px4 import custom_mode_name  # noqa: PLC0415 - pymavlink only over MAVLink

    return custom_mode_name(custom_mode)


def run(ctx: NodeContext) -> None:
    prof = ctx.profile
    cfg = prof.nodes.companion
    bus = ctx.bus
    model = ctx.run_dir / "model.npz" if cfg.controller == "mpc" else None  # staged by fly()
    core = CompanionCore(prof, model, ComputeModel.from_profile(prof, lockstep=False),
                         clock_scale=prof.nodes.sim.time_scale,
                         emulation_name=f"hitl-rig-{ctx.run_dir.name}")
    link = _MavlinkLink(ctx) if prof.link.mode == "mavlink" else None
    odometry = bus.subscribe("fc/odometry", VehicleOdometry, maxsize=16) if link is None else None
    pub_sp = bus.publisher("fc/setpoint", TrajectorySetpoint, control=True) if link is None else None
    pub_stats = bus.publisher("companion/stats", CompanionStats)
    bus.announce()
    log(f"controller {core.name}, Ts {cfg.ts_s * 1e3:.0f} ms")
    ticker = Ticker(cfg.ts_s)
    last_tick = time.monotonic_ns()
    reporter = BadInputReporter(ctx)
    rejects = {"fc/odometry": core.rejected}
    while not ctx.stopping:
        ticker.wait()
        tick = time.monotonic_ns()
        period_s, last_tick = (tick - last_tick) / 1e9, tick
        newest = link.receive() if link is not None else odometry.latest()  # type: ignore[union-attr]  # the link or the inbox, whichever the mode opened
        out = core.step(tick, newest, period_s=period_s, overruns=ticker.overruns)
        ctx.beat()
        reporter.maybe(lambda: bad_input_report(bus, rejects),
                       core.latest.stamp_ns if core.latest else 0)
        for ev in out.events:
            ctx.publish_event(ev)
        if out.setpoint is not None:
            if link is not None:
                link.send(out.setpoint, core.latest.stamp_ns)  # type: ignore[union-attr]  # the link or the inbox, whichever the mode opened
            else:
                pub_sp.put(out.setpoint)  # type: ignore[union-attr]  # the link or the inbox, whichever the mode opened
        if out.stats is not None:
            out.stats.cycle_s = (time.monotonic_ns() - tick) / 1e9
            pub_stats.put(out.stats)
    core.close()
    if link is not None:
        link.close()


def main() -> None:
    run_node("companion", run)


if __name__ == "__main__":
    main()
