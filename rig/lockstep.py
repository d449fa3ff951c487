"""Lockstep: the whole rig in one process, on sim time, faster than real time, deterministic.

    path = run_lockstep(profile, run_dir)      # -> run_dir/run.mcap, same topics as `rig up`

The same cores as the processes (Plant, FlightController with its sensor model, the
companion's controller) are stepped in order: physics every 1/physics_hz, the fc on every
state sample, the companion every Ts of sim time on the newest odometry. Nothing waits on a
wall clock, so a 20 s flight takes about 2 s and two runs with one seed are identical.

Compute stays visible: the companion's measured solve wall time is applied as actuation
delay (the setpoint reaches the fc that much sim time later, as it would in real time), and
a solve longer than Ts delays the next tick. `compute_delay=False` turns that off (then the
run is bit-for-bit deterministic). Resource use (%CPU) needs processes: use `rig up`.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import yaml

from nodes.fc import acc_setpoint_msg, fc_params, odometry_msg, status_msg, to_plant_state, to_setpoint
from nodes.sim import build_plant, state_msgs
from rig import __version__
from rig.control.companion import make_controller
from rig.control.px4 import Estimate, FlightController
from rig.messages import ActuatorMotors, CompanionStats, Message, SimClock, VehicleOdometry, encode
from rig.physics import SensorNoise
from rig.profile import Profile, to_dict
from rig.record import McapRecorder
from rig.scenario import make_reference
from rig.sysinfo import git_commit, host_facts


class _Topics:
    """Stamps seq/sent_ns like `Publisher` and writes straight to the MCAP."""

    def __init__(self, rec: McapRecorder) -> None:
        self.rec = rec
        self.seq: dict[str, int] = {}

    def put(self, topic: str, msg: Message) -> None:
        msg.seq = self.seq.get(topic, 0)
        self.seq[topic] = msg.seq + 1
        msg.sent_ns = msg.stamp_ns  # lockstep: "wall" time is sim time
        self.rec.write(topic, encode(msg), log_time_ns=msg.stamp_ns, publish_time_ns=msg.stamp_ns)


def run_lockstep(profile: Profile, run_dir: Path, *, compute_delay: bool = True,
                 progress=None) -> Path:  # type: ignore[no-untyped-def]
    prof = profile
    run_dir.mkdir(parents=True, exist_ok=True)
    plant = build_plant(prof)
    fc = FlightController(fc_params(prof), initial_pos_ned=(0.0, 0.0, -prof.scenario.hover_alt_m))
    n = prof.noise
    noise = SensorNoise(pos_m=n.pos_m, vel_mps=n.vel_mps, att_rad=n.att_rad, rate_radps=n.rate_radps,
                        swing_rad=n.swing_rad, seed=prof.seed + 1)
    controller = make_controller(prof, run_dir)
    reference = make_reference(prof.scenario, seed=prof.seed, duration_s=prof.duration_s)
    dt_ns = round(1e9 / prof.nodes.sim.physics_hz)
    pub_every = round(prof.nodes.sim.physics_hz / prof.nodes.sim.publish_hz)
    odom_every = round(prof.nodes.sim.publish_hz / prof.nodes.fc.odometry_hz)
    ts_ns = round(prof.nodes.companion.ts_s * 1e9)
    status_ns = round(1e9 / prof.nodes.fc.status_hz)
    metadata = {
        "profile": {"yaml": yaml.safe_dump(to_dict(prof), sort_keys=False), "name": prof.name},
        "rig": {"version": __version__, "git_commit": git_commit(), "ns": "lockstep",
                "time": "lockstep", "compute_delay": str(compute_delay)},
        "host": host_facts(),
    }
    n_steps = round(prof.duration_s * prof.nodes.sim.physics_hz)
    wall0 = time.monotonic()
    with McapRecorder(run_dir / "run.mcap", metadata=metadata) as rec:
        model = run_dir / "model.npz"
        if model.is_file():
            rec.attach("model.npz", model.read_bytes())
        out = _Topics(rec)
        cmd = np.full(4, plant.hover_cmd)
        odom: VehicleOdometry | None = None
        pending: list[tuple[int, object]] = []  # (deliver at t_ns, setpoint)
        next_tick_ns = 0
        last_tick_ns = None
        last_status = -status_ns
        k_state = 0
        for k in range(n_steps + 1):
            t_ns = k * dt_ns
            if k % pub_every == 0:
                s = plant.state()
                state, payload = state_msgs(s)
                state.stamp_ns = payload.stamp_ns = t_ns
                out.put("sim/state", state)
                out.put("sim/payload", payload)
                # fc: setpoints that have arrived, then the cascade on the estimate
                while pending and pending[0][0] <= t_ns:
                    fc.submit_setpoint(t_ns, to_setpoint(pending.pop(0)[1]))  # type: ignore[arg-type]
                est = noise.apply(to_plant_state(state, payload))
                last_vel = fc._last_vel_ns
                cmd = fc.update(t_ns, Estimate(est.pos_ned, est.vel_ned, est.quat, est.omega_frd))
                out.put("fc/actuators", ActuatorMotors(stamp_ns=t_ns, control=cmd.tolist(),
                                                       state_seq=state.seq))
                if k_state % odom_every == 0:
                    odom = odometry_msg(t_ns, est)
                    out.put("fc/odometry", odom)
                k_state += 1
                if fc._last_vel_ns != last_vel:
                    out.put("fc/acc_setpoint", acc_setpoint_msg(t_ns, fc))
                for ev in fc.pop_events():
                    out.put("fc/event", _event(ev))
                if t_ns - last_status >= status_ns:
                    last_status = t_ns
                    out.put("fc/status", status_msg(t_ns, fc, bad_messages=0))
            # companion: every Ts of sim time (later if the last solve overran)
            if t_ns >= next_tick_ns and odom is not None:
                r = reference(t_ns / 1e9)
                res = controller.update(odom, r, t_ns / 1e9)
                delay_ns = math.ceil(res.solve_wall_s * 1e9) if compute_delay else 0
                pending.append((t_ns + delay_ns, res.setpoint))
                period = (t_ns - last_tick_ns) / 1e9 if last_tick_ns is not None else prof.nodes.companion.ts_s
                last_tick_ns = t_ns
                overran = delay_ns > ts_ns
                next_tick_ns += ts_ns * (1 + (delay_ns // ts_ns if overran else 0))
                out.put("companion/stats", CompanionStats(
                    stamp_ns=t_ns, controller=controller.name, status=res.status, iterations=res.iterations,
                    solve_wall_s=res.solve_wall_s, solve_cpu_s=res.solve_cpu_s, cycle_s=res.solve_wall_s,
                    period_s=period, deadline_met=res.deadline_met, overruns=0, fallbacks=res.fallbacks,
                    objective=res.objective, u=res.u, reference_velocity=r, odom_age_s=(t_ns - odom.stamp_ns) / 1e9))
            if k % round(prof.nodes.sim.physics_hz / 10) == 0:
                out.put("sim/clock", SimClock(stamp_ns=t_ns, realtime_factor=(t_ns / 1e9) / max(1e-9, time.monotonic() - wall0),
                                              overruns=0, done=k == n_steps))
                if progress is not None:
                    progress(t_ns / 1e9)
            if k < n_steps:
                plant.step(cmd)
        close = getattr(controller, "close", None)
        if close is not None:
            close()
    return run_dir / "run.mcap"


def _event(ev) -> Message:  # type: ignore[no-untyped-def]
    from rig.messages import Event  # noqa: PLC0415

    return Event(stamp_ns=ev.t_ns, node="fc", kind=ev.kind, detail=ev.detail)
