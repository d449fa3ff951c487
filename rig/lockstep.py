"""Lockstep: the rig's cores in one process, on virtual time. Faster than real time, bit-identical.

    result = run_lockstep(profile, run_dir, model_file)   # -> run_dir/run.mcap, the topics of `rig up`

A scheduler, not a second implementation: it steps the same cores the processes run
(rig/cores: `SimCore`, `FcCore`, `CompanionCore`) in sim-time order, and writes every message
they return to the MCAP, stamped as the bus would stamp it (seq per topic; `sent_ns` is sim
time). From event to event: the physics runs in one C call (`SimCore.step(n=...)`) up to the
next physics step where anything happens (a state or clock sample, the companion's tick, the
monitor's sample), the same bits as stepping one physics step at a time:
- when the sim emits a state, the fc core steps on it, with the setpoints that have reached
  it by then, and its motor command goes into the next physics step;
- the companion core ticks on its own deadlines (a `Ticker` on virtual time: overruns and
  skipped ticks follow the same rule as on the wall clock) with the newest odometry;
- over MAVLink (`link.mode: mavlink`), the fc's endpoint and the companion's link talk
  through a virtual wire: pymavlink packs and parses every message, with the link's latency
  and, on a UART, its byte budget (rig/mavlink/virtual.py);
- the companion's compute time comes from its compute model (rig/control/compute.py; by
  default `work`: iterations x a calibrated cost x the slowdown, seeded residual). The
  setpoint reaches the fc that much later, a tick that overran delays the next one, the
  solver's time limit acts on the modelled time, and `monitor/companion` carries the
  modelled %CPU (busy time over the last 0.2 s, as the monitor measures it).

What lockstep does not model: transport latency (zero), other nodes' compute (zero), the
companion's memory (`ram_percent` and `rss_bytes` are 0), host noise (none: that is the point).
Nothing here reads a wall clock into a message, so two runs of one profile give the same
bytes (`rig hash`); the wall time is reported beside the recording (`LockstepResult`).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from rig.clock import Ticker
from rig.control.compute import ComputeModel
from rig.cores.companion import CompanionCore
from rig.cores.fc import FcCore, FcInputs, event_msg
from rig.cores.sim import SimCore
from rig.messages import (
    Message,
    ProcessStats,
    TrajectorySetpoint,
    VehicleOdometry,
    encode,
)
from rig.profile import Profile, to_dict
from rig.record import McapRecorder, Recording
from rig.viz.recording import scene_for
from rig.viz.scene import SceneBuilder

if TYPE_CHECKING:
    from rig.mavlink.virtual import LockstepMavlink

MONITOR_WINDOW_NS = 200_000_000
"""%CPU window, as nodes/monitor.py measures it (0.2 s)."""


class _Topics:
    """Stamps seq/sent_ns like `Publisher` and writes straight to the MCAP."""

    def __init__(self, rec: McapRecorder, scene: SceneBuilder | None = None) -> None:
        self.rec = rec
        self.seq: dict[str, int] = {}
        self.scene = scene  # the 3D scene (rig/viz/scene.py), written next to the messages
        self._scene_wants: dict[str, bool] = {}  # topic -> whether the scene takes it

    def put(self, topic: str, msg: Message) -> None:
        seq = self.seq.get(topic, 0)
        msg.seq = seq
        self.seq[topic] = seq + 1
        t = msg.sent_ns = msg.stamp_ns  # lockstep: "wall" time is sim time
        self.rec.write(topic, encode(msg), log_time_ns=t, publish_time_ns=t)
        scene = self.scene
        if scene is None:
            return
        wants = self._scene_wants.get(topic)
        if wants is None:
            wants = self._scene_wants[topic] = scene.wants(topic)
        if wants:
            for viz in scene.on_message(topic, msg, t):
                self.rec.write(viz.topic, viz.data, log_time_ns=t, publish_time_ns=t)


@dataclass
class LockstepResult:
    mcap: Path
    wall_s: float  # how long the flight took here
    sim_s: float
    recording: Recording | None = None  # what was written, decoded (the summary's input)

    @property
    def speed(self) -> float:
        """Sim seconds per wall second."""
        return self.sim_s / max(1e-9, self.wall_s)


class _CpuWindow:
    """Busy intervals of the companion; %CPU over the trailing window, as the monitor samples."""

    def __init__(self) -> None:
        self.busy: deque[tuple[int, int]] = deque()

    def add(self, start_ns: int, dur_ns: int) -> None:
        if dur_ns > 0:
            self.busy.append((start_ns, start_ns + dur_ns))

    def percent(self, now_ns: int) -> float:
        lo = now_ns - MONITOR_WINDOW_NS
        while self.busy and self.busy[0][1] <= lo:
            self.busy.popleft()
        used = sum(max(0, min(b, now_ns) - max(a, lo)) for a, b in self.busy)
        return 100.0 * used / MONITOR_WINDOW_NS


def _steps_until(when_ns: int, t_ns: int, dt_ns: int) -> int:
    """Physics steps from `t_ns` to the first step at or after `when_ns` (at least 1)."""
    return max(1, -((t_ns - when_ns) // dt_ns))


def run_lockstep(profile: Profile, run_dir: Path, model_file: Path | None = None, *,
                 metadata: dict[str, Any] | None = None, compute_delay: bool = True,
                 progress: Any = None, keep: bool = False) -> LockstepResult:
    """Fly `profile` in lockstep into `run_dir/run.mcap`.

    `model_file`: the MPC's model (rig/models.py stages it). `compute_delay=False` delivers
    setpoints at once (the compute model still gives the times in companion/stats). `keep`:
    the result carries the recording decoded from what was written (no reading it back)."""
    prof = profile
    run_dir.mkdir(parents=True, exist_ok=True)
    sim = SimCore(prof)
    mavlink_mode = prof.link.mode == "mavlink"
    fc = FcCore(prof, auto_offboard=not mavlink_mode)  # over MAVLink: DO_SET_MODE, as on PX4
    mav: LockstepMavlink | None = None
    if mavlink_mode:
        from rig.mavlink.virtual import LockstepMavlink  # noqa: PLC0415 - pymavlink only over MAVLink

        mav = LockstepMavlink(prof, fc.fc, fc.commander)
    compute = ComputeModel.from_profile(prof, lockstep=True)
    companion = CompanionCore(prof, model_file, compute)
    ticker = Ticker(prof.nodes.companion.ts_s, t0_ns=0)
    monitor_every_ns = round(1e9 / prof.nodes.monitor.rate_hz)
    dt_ns = round(1e9 / prof.nodes.sim.physics_hz)
    cpu = _CpuWindow()
    wall0 = time.monotonic()
    with McapRecorder(run_dir / "run.mcap", metadata=metadata or {}, keep=keep) as rec:
        if model_file is not None:
            rec.attach("model.npz", model_file.read_bytes())
        rec.attach_profile(yaml.safe_dump(to_dict(prof), sort_keys=False))
        out = _Topics(rec, scene_for(prof, rec))
        pending: deque[tuple[int, TrajectorySetpoint]] = deque()  # (reaches the fc at, setpoint)
        newest_odom: VehicleOdometry | None = None
        seen_odom = False
        next_tick_ns = 0
        last_tick_ns: int | None = None
        next_monitor_ns = 0
        s = sim.start()
        while True:
            t_ns = sim.t_ns
            actuators = []
            if s.state is not None:
                out.put("sim/state", s.state)
                out.put("sim/payload", s.payload)  # type: ignore[arg-type]  # the sim core makes a payload sample with every state
                arrived = []
                while pending and pending[0][0] <= t_ns:
                    arrived.append(pending.popleft()[1])
                if mav is not None:
                    mav.fc_receive(t_ns)
                f = fc.step(FcInputs(s.state, s.payload, arrived))
                assert f is not None  # sim time always moves forward here
                out.put("fc/actuators", f.actuators)
                actuators.append(f.actuators)
                if f.odometry is not None:
                    out.put("fc/odometry", f.odometry)
                    if mav is None:
                        newest_odom, seen_odom = f.odometry, True
                if f.acc_setpoint is not None:
                    out.put("fc/acc_setpoint", f.acc_setpoint)
                for ev in f.events:
                    out.put("fc/event", event_msg(ev))
                if f.status is not None:
                    out.put("fc/status", f.status)
                if mav is not None:
                    mav.fc_send(t_ns, f.estimate, f.events)
            if mav is not None and t_ns >= next_tick_ns:  # the companion polls its link at its ticks
                od = mav.companion_receive(t_ns)
                if od is not None:
                    out.put("companion/odometry", od)
                    newest_odom, seen_odom = od, True
            if seen_odom and t_ns >= next_tick_ns:
                ticker.advance(t_ns)
                period = (t_ns - last_tick_ns) / 1e9 if last_tick_ns is not None else prof.nodes.companion.ts_s
                last_tick_ns = t_ns
                c = companion.step(t_ns, newest_odom, period_s=period, overruns=ticker.overruns,
                                   received_ns=None if mav is not None or newest_odom is None
                                   else newest_odom.stamp_ns)
                newest_odom = None
                busy_ns = math.ceil(c.compute_s * 1e9)
                cpu.add(t_ns, busy_ns)
                sent_ns = t_ns + (busy_ns if compute_delay else 0)
                if c.setpoint is not None and mav is not None:
                    mav.companion_send(sent_ns, c.setpoint, c.setpoint.stamp_ns)
                elif c.setpoint is not None:
                    out.put("fc/setpoint", c.setpoint)
                    pending.append((sent_ns, c.setpoint))
                for ev in c.events:
                    out.put("companion/event", ev)
                if c.stats is not None:
                    out.put("companion/stats", c.stats)
                next_tick_ns = ticker.next_start_ns(t_ns + (busy_ns if compute_delay else 0))
            if compute.modelled and t_ns >= next_monitor_ns:
                next_monitor_ns += monitor_every_ns
                out.put(f"monitor/{'companion'}", ProcessStats(
                    stamp_ns=t_ns, node="companion", pid=0, cpu_percent=cpu.percent(t_ns),
                    ram_percent=0.0, rss_bytes=0, threads=1, ctx_voluntary=0, ctx_involuntary=0))
            if s.clock is not None:
                out.put("sim/clock", s.clock)
                if progress is not None:
                    progress(t_ns / 1e9)
            if s.done:
                break
            n = sim.steps_to_output()
            if mav is not None and not seen_odom:
                n = 1  # the companion polls its link on every physics step until odometry comes
            elif seen_odom:
                n = min(n, _steps_until(next_tick_ns, t_ns, dt_ns))
            if compute.modelled:
                n = min(n, _steps_until(next_monitor_ns, t_ns, dt_ns))
            s = sim.step(actuators, n=n)
        companion.close()
    wall_s = time.monotonic() - wall0
    return LockstepResult(run_dir / "run.mcap", wall_s=wall_s, sim_s=sim.t_ns / 1e9,
                          recording=rec.recording() if keep else None)
