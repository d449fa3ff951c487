"""Profiles: the typed schema of a run, loaded from YAML with clear, key-path errors.

Defaults live here, once, in the msgspec structs below. A profile file names only what it
changes; unknown keys and bad values are errors naming the key path, what was expected and
what was given:

    >>> load_profile("profiles/step_pid.yaml", overrides=["nodes.companion.ts_s=0.03"])
    >>> # profiles/x.yaml: nodes.companion.ts_s: expected a number >= 0.005 and <= 1, got "fast"

Every number has bounds (finite, and within what the rig can run: no rate can starve the
machine whatever the controller); lists have their lengths; `name` is a safe path component.
Adding a key is one line: `key: Annotated[type, Meta(ge=.., le=.., description="...")] = default`.

`--set a.b.c=value` overrides one value (parsed as YAML); a mapping value is merged into
the mapping at that path (`--set nodes.companion={ts_s: 0.03}` sets ts_s and keeps the
rest), any other value replaces what was there.

`profile_schema()` gives the JSON Schema (msgspec.json.schema: descriptions, bounds; for
editor completion); `to_dict(profile)` the resolved profile written next to every recording.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta, field

from rig.config import apply_overrides, convert, describe, read_yaml
from rig.errors import ProfileError

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9 _.+-]{0,63}$"
"""A profile name is one safe path component (it names the run folder): no `/`, no `..`,
no NUL, at most 64 characters."""


class _Cfg(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """Base of every profile section: unknown keys are errors."""


Hz = float  # documentation aliases for the annotations below
Seconds = float


# -- the schema ------------------------------------------------------------------------
class VehicleCfg(_Cfg):
    """vehicle"""

    name: Annotated[Literal["honeybee", "heavy_x"], Meta(description="airframe (rig/physics/vehicles.py)")] = "honeybee"


class PayloadCfg(_Cfg):
    """payload"""

    kind: Annotated[Literal["none", "single", "double"], Meta(description="payload variant")] = "single"
    mass_kg: Annotated[float, Meta(gt=0, le=5, description="payload (upper) mass, kg")] = 0.2
    length_m: Annotated[float, Meta(gt=0, le=5, description="cable (upper link) length, m")] = 0.5
    damping_nms: Annotated[float, Meta(ge=0, le=1, description=(
        "cable joint damping, N m s/rad; the thesis's payload: 0.003 (its reaction torque on the "
        "frame feeds the swing through the attitude loop: profiles/*_joint_damped.yaml)"))] = 0.0
    mass2_kg: Annotated[float, Meta(gt=0, le=5, description="double pendulum: lower mass, kg")] = 0.1
    length2_m: Annotated[float, Meta(gt=0, le=5, description="double pendulum: lower link, m")] = 0.6
    drag_ns_m: Annotated[float, Meta(ge=0, le=10, description=(
        "linear air drag on each payload mass, N s/m (against the wind); 0.012 on 0.5 m damps "
        "as the thesis's joint damping 0.003"))] = 0.012
    hook_below_m: Annotated[float, Meta(ge=0, le=1, description=(
        "cable attachment point (hook) below the vehicle's CoM, m"))] = 0.0


WindComponent = Annotated[float, Meta(ge=-50, le=50)]


class WindCfg(_Cfg):
    """wind"""

    mean_ned_mps: Annotated[list[WindComponent], Meta(min_length=3, max_length=3, description=(
        "mean wind, m/s, NED (3 values, each within +-50)"))] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    gust_std_mps: Annotated[float, Meta(ge=0, le=20, description="gust standard deviation, m/s")] = 0.0
    gust_tau_s: Annotated[Seconds, Meta(ge=0.01, le=600, description="gust correlation time, s")] = 2.0


class NoiseCfg(_Cfg):
    """sensor noise on what the fc sees"""

    pos_m: Annotated[float, Meta(ge=0, le=10, description="position noise std, m")] = 0.005
    vel_mps: Annotated[float, Meta(ge=0, le=10, description="velocity noise std, m/s")] = 0.01
    att_rad: Annotated[float, Meta(ge=0, le=1, description="attitude noise std, rad")] = 0.002
    rate_radps: Annotated[float, Meta(ge=0, le=10, description="gyro noise std, rad/s")] = 0.005
    swing_rad: Annotated[float, Meta(ge=0, le=1, description="cable-angle sensor noise std, rad")] = 0.002


class ScenarioCfg(_Cfg):
    """velocity scenario"""

    kind: Annotated[Literal["step", "random_steps", "accel_pulse"], Meta(description=(
        "scenario driven by the companion; accel_pulse: a North acceleration pulse, then zero "
        "acceleration (a force-driven free swing, for rig estimate-length)"))] = "step"
    hover_alt_m: Annotated[float, Meta(gt=0, le=100, description="hover altitude above the start, m")] = 2.0
    start: Annotated[Literal["air", "ground"], Meta(description=(
        "air: the vehicle starts armed, hovering at hover_alt_m; ground: landed and disarmed on "
        "the ground, for a script that arms and takes off (to MIS_TAKEOFF_ALT = hover_alt_m)"))] = "air"
    step_time_s: Annotated[Seconds, Meta(ge=0, le=7200, description="step: time of the North step, s")] = 5.0
    step_velocity_mps: Annotated[float, Meta(ge=-12, le=12, description="step: North velocity after the step, m/s")] = 1.0
    amplitude_mps: Annotated[float, Meta(gt=0, le=12, description="random_steps: max |velocity|, m/s")] = 1.5
    hold_min_s: Annotated[Seconds, Meta(ge=0.05, le=3600, description="random_steps: shortest hold, s")] = 2.0
    hold_max_s: Annotated[Seconds, Meta(ge=0.05, le=3600, description="random_steps: longest hold, s")] = 6.0
    dither_mps2: Annotated[float, Meta(ge=0, le=5, description=(
        "pid: random North acceleration feed-forward (PRBS) amplitude, m/s^2; excitation "
        "independent of the feedback, for identification"))] = 0.0
    dither_hold_s: Annotated[Seconds, Meta(ge=0.005, le=10, description="pid: dither switching period, s")] = 0.3
    pulse_mps2: Annotated[float, Meta(ge=-5, le=5, description="accel_pulse: North acceleration of the pulse, m/s^2")] = 1.0
    pulse_s: Annotated[Seconds, Meta(gt=0, le=10, description="accel_pulse: pulse length, s")] = 0.5


class SimNodeCfg(_Cfg):
    """simulator node"""

    physics_hz: Annotated[Hz, Meta(ge=100, le=10000, description="physics rate, Hz")] = 1000.0
    publish_hz: Annotated[Hz, Meta(ge=10, le=10000, description="state publish rate, Hz (divides physics_hz)")] = 250.0
    time_scale: Annotated[float, Meta(ge=0.01, le=10, description=(
        "sim seconds per wall second (>1: faster than real time; pid pass-through only)"))] = 1.0
    esc_timeout_s: Annotated[Seconds, Meta(ge=0.01, le=10, description=(
        "ESC signal loss: the last motor command is held this long (sim time), then the motors "
        "stop until zero throttle re-arms them (AM32: 0.5 s; rig/physics/esc.py)"))] = 0.5


class FcNodeCfg(_Cfg):
    """flight-controller node"""

    velocity_hz: Annotated[Hz, Meta(ge=1, le=1000, description="velocity loop rate, Hz")] = 50.0
    offboard_timeout_s: Annotated[Seconds, Meta(ge=0.05, le=60, description="COM_OF_LOSS_T: setpoint loss -> hold, s")] = 1.0
    status_hz: Annotated[Hz, Meta(ge=0.1, le=100, description="fc/status rate, Hz")] = 10.0
    odometry_hz: Annotated[Hz, Meta(ge=1, le=1000, description="fc/odometry rate to the companion, Hz (divides publish_hz)")] = 125.0
    params_file: Annotated[str, Meta(max_length=1024, description=(
        "PX4 parameter file (QGroundControl's format) setting the fc's parameters by PX4 name, "
        "relative to the profile's folder; empty: PX4 defaults fitted to the vehicle"))] = ""
    home_lat_deg: Annotated[float, Meta(ge=-90, le=90, description="home (the local origin) latitude, deg")] = 47.397742
    home_lon_deg: Annotated[float, Meta(ge=-180, le=180, description="home longitude, deg")] = 8.545594
    home_alt_m: Annotated[float, Meta(ge=-500, le=9000, description="home altitude AMSL, m")] = 488.0


Std = Annotated[float, Meta(ge=0, le=10)]
Weight = Annotated[float, Meta(ge=0, le=1e6)]


class MpcCfg(_Cfg):
    """MPC settings"""

    model: Annotated[str, Meta(max_length=1024, description=(
        "model file (rig identify), relative to the repo; empty: "
        "models/<method>_q<q>_ts<ms>_<plant>.npz, built from train_pid if absent"))] = ""
    q: Annotated[int, Meta(ge=1, le=200, description="delay-embedding depth of the model (when the model is built here)")] = 50
    method: Annotated[Literal["dmdc", "havokc"], Meta(description="identification method (when built here)")] = "dmdc"
    formulation: Annotated[Literal["condensed", "sparse"], Meta(description="QP formulation")] = "condensed"
    solver: Annotated[Literal["daqp", "osqp"], Meta(description=(
        "QP solver: daqp (exact dual active set; the condensed formulation only) or osqp (ADMM; "
        "either formulation, the sparse one needs it)"))] = "daqp"
    horizon_s: Annotated[Seconds, Meta(ge=0.01, le=60, description="prediction horizon, s")] = 8.0
    control_horizon_s: Annotated[Seconds, Meta(ge=0.01, le=60, description="control horizon, s")] = 4.0
    w_velocity: Annotated[Weight, Meta(description="velocity error weight (the thesis: 1.5; see profiles/step_mpc.yaml)")] = 3.75
    w_swing_rate: Annotated[Weight, Meta(description="swing rate weight")] = 15.0
    w_swing: Annotated[Weight, Meta(description="swing angle weight")] = 0.0
    w_input: Annotated[Weight, Meta(description="input weight")] = 0.1
    w_input_rate: Annotated[Weight, Meta(description="input rate weight")] = 10.0
    solve_time_frac: Annotated[float, Meta(gt=0, le=1, description="solver time limit as a fraction of Ts")] = 0.5
    adaptive_rho: Annotated[bool, Meta(description=(
        "OSQP re-tunes rho during solves (a refactorisation: an occasional long solve); off: "
        "the same cost every tick"))] = False
    estimator: Annotated[Literal["kalman", "history"], Meta(description=(
        "state estimate fed to the MPC: kalman (steady-state Kalman filter on the delay model, "
        "sensor noise std from `noise`) or history (raw measured outputs)"))] = "kalman"
    disturbance_model: Annotated[Literal["input", "outputs", "velocity"], Meta(description=(
        "offset-free disturbance: input (bias on the acceleration input, E = B; needs kalman), "
        "outputs or velocity (on the newest output rows)"))] = "input"
    dist_std: Annotated[float, Meta(gt=0, le=10, description=(
        "kalman: per-step random-walk std of the disturbance (m/s^2 for input): how fast the "
        "bias estimate may move"))] = 0.003
    proc_std: Annotated[list[Std], Meta(min_length=2, max_length=2, description=(
        "kalman: model one-step error std per step [v m/s, swing rad] (model mismatch)"))] = field(
        default_factory=lambda: [0.001, 0.0005])
    disturbance_gain: Annotated[float, Meta(gt=0, le=1, description="history: gain L of the disturbance update")] = 0.1


Cpu = Annotated[int, Meta(ge=0, le=4095)]


class EmulationCfg(_Cfg):
    """slower-companion emulation"""

    cpu_affinity: Annotated[list[Cpu], Meta(max_length=4096, description=(
        "CPUs the companion may run on (empty: any); each must be one this machine lets us use"))] = []
    isolate: Annotated[bool, Meta(description=(
        "keep every other node (and the router) off the companion's cpu_affinity CPUs, as if "
        "the companion were its own computer"))] = False
    cpu_quota_percent: Annotated[float, Meta(ge=0, le=100, description="cgroup CPU quota, % of one core (0: none)")] = 0.0
    slowdown: Annotated[float, Meta(ge=1, le=100, description="spin (slowdown - 1) x solve CPU time after each solve")] = 1.0
    basis: Annotated[Literal["work", "cpu", "model"], Meta(description=(
        "what slowdown multiplies: work = solver iterations x this machine's low-percentile CPU "
        "time per iteration (the slow CPU's cost of the same work); cpu = each solve's measured "
        "CPU time (also multiplies this machine's jitter); model = the profile's compute model "
        "(nodes.companion.compute: base_s + iterations x per_iter_s), so the emulated companion "
        "is as fast on any machine, and its time limit cuts on the modelled time as in lockstep"))] = "work"


class ComputeCfg(_Cfg):
    """compute model (lockstep's virtual time)"""

    model: Annotated[Literal["auto", "measured", "work", "fixed"], Meta(description=(
        "the companion's compute time in lockstep (rig/control/compute.py): measured = each "
        "update's wall time; work = slowdown x (base_s + iterations x per_iter_s) + a seeded "
        "residual; fixed = slowdown x fixed_s; auto = work. In real time the compute is real "
        "(measured, slowed by `emulation`)"))] = "auto"
    base_s: Annotated[Seconds, Meta(ge=0, le=1, description=(
        "work: one controller update without the solver's iterations, s (rig calibrate; default: "
        "step_mpc with DAQP in real time on the development machine)"))] = 0.000374
    per_iter_s: Annotated[Seconds, Meta(ge=0, le=0.1, description=(
        "work: one solver iteration, s (rig calibrate; default: DAQP's on the q = 50 QP, rig bench mpc)"))] = 3.5e-6
    residual_quantiles_s: Annotated[list[Annotated[float, Meta(ge=-1, le=1)]], Meta(max_length=1001, description=(
        "work: quantiles 0..1 (evenly spaced) of the residual time per update, s; drawn seeded by "
        "inverse CDF (rig calibrate); empty: none"))] = []
    fixed_s: Annotated[Seconds, Meta(ge=0, le=1, description="fixed: the time of every update, s")] = 0.001


class CompanionNodeCfg(_Cfg):
    """companion node"""

    controller: Annotated[Literal["pid", "mpc"], Meta(description="pid: velocity pass-through; mpc: acceleration")] = "pid"
    ts_s: Annotated[Seconds, Meta(ge=0.005, le=1, description="controller sample time, s (whole ms)")] = 0.02
    mpc: MpcCfg = field(default_factory=MpcCfg)
    emulation: EmulationCfg = field(default_factory=EmulationCfg)
    compute: ComputeCfg = field(default_factory=ComputeCfg)


class MonitorNodeCfg(_Cfg):
    """resource monitor node"""

    rate_hz: Annotated[Hz, Meta(ge=1, le=1000, description="sampling rate, Hz")] = 50.0


class RecorderNodeCfg(_Cfg):
    """MCAP recorder node"""

    flush_s: Annotated[Seconds, Meta(ge=0.01, le=10, description="longest time between chunk flushes, s")] = 1.0
    chunk_kib: Annotated[int, Meta(ge=1, le=1048576, description="MCAP chunk size, KiB")] = 1024


class NodesCfg(_Cfg):
    """per-node settings"""

    sim: SimNodeCfg = field(default_factory=SimNodeCfg)
    fc: FcNodeCfg = field(default_factory=FcNodeCfg)
    companion: CompanionNodeCfg = field(default_factory=CompanionNodeCfg)
    monitor: MonitorNodeCfg = field(default_factory=MonitorNodeCfg)
    recorder: RecorderNodeCfg = field(default_factory=RecorderNodeCfg)


Endpoint = Annotated[str, Meta(min_length=1, max_length=256)]


class ZenohCfg(_Cfg):
    """Zenoh endpoints"""

    listen: Annotated[list[Endpoint], Meta(max_length=16, description="router endpoints (empty: tcp/127.0.0.1:<free port>)")] = []
    connect: Annotated[list[Endpoint], Meta(max_length=16, description="connect to another host's router instead of hosting one")] = []
    config_file: Annotated[str, Meta(max_length=1024, description="Zenoh JSON5 config merged under ours (TLS, access control)")] = ""


RESTARTABLE = Literal["companion", "monitor"]


class SuperviseCfg(_Cfg):
    """What `rig up` does when a node fails (the per-node `restart` / `on_failure` policy).

    Default (both lists empty): `restart: never` and the run ends with exit 3. A companion
    failure ends it after the fc's offboard timeout (+0.5 s), so the failsafe is recorded.
    """

    restart: Annotated[list[RESTARTABLE], Meta(max_length=2, description=(
        "nodes restarted when they fail (restart: on-failure); offboard then re-engages under PX4's rules"))] = []
    continue_on_failure: Annotated[list[RESTARTABLE], Meta(max_length=2, description=(
        "nodes whose failure is reported but does not end the run (on_failure: continue), e.g. "
        "companion: observe the fc holding position"))] = []
    max_restarts: Annotated[int, Meta(ge=0, le=100, description="restarts per node before its failure ends the run")] = 3
    restart_delay_s: Annotated[Seconds, Meta(ge=0, le=60, description="wait before restarting a failed node, s")] = 0.2


class LinkCfg(_Cfg):
    """How the companion talks to the fc (rig/mavlink/). Default: Zenoh topics."""

    mode: Annotated[Literal["zenoh", "mavlink"], Meta(description=(
        "zenoh: fc/odometry + fc/setpoint topics; mavlink: PX4 MAVLink (ODOMETRY in, "
        "SET_POSITION_TARGET_LOCAL_NED out)"))] = "zenoh"
    transport: Annotated[Literal["udp", "uart"], Meta(description=(
        "mavlink: udp on 127.0.0.1, or a uart (an emulated pty pair throttled to baud, or `device`)"))] = "udp"
    baud: Annotated[int, Meta(ge=300, le=20000000, description="uart: baud rate (10 bits a byte: capacity baud/10 bytes/s)")] = 921600
    device: Annotated[str, Meta(max_length=1024, description=(
        "uart: real serial device for the fc (e.g. /dev/ttyUSB0); empty: rig up makes a pseudo-terminal pair"))] = ""
    buffer_bytes: Annotated[int, Meta(ge=64, le=16777216, description=(
        "uart emulation: per-direction buffer; bytes beyond it are dropped (and counted)"))] = 4096
    fc_url: Annotated[str, Meta(max_length=256, description=(
        "udp: the fc's endpoint (pymavlink URL, e.g. udpout:127.0.0.1:14540); empty: a free loopback port"))] = ""
    companion_url: Annotated[str, Meta(max_length=256, description="udp: the companion's endpoint; empty: the peer of fc_url")] = ""
    gcs_url: Annotated[str, Meta(max_length=256, description=(
        "second fc endpoint for a ground station, e.g. udpout:127.0.0.1:14550 (empty: none)"))] = ""
    odometry_hz: Annotated[Hz, Meta(ge=1, le=250, description=(
        "ODOMETRY (and swing DEBUG_VECT) rate the companion requests with SET_MESSAGE_INTERVAL"))] = 100.0
    lockstep_latency_s: Annotated[Seconds, Meta(ge=0, le=1, description=(
        "lockstep: the link's one-way latency, s (a loopback UDP hop; add a UART adapter's own)"))] = 0.0003
    # trust (rig/mavlink/trust.py, docs/mavlink.md)
    bind: Annotated[str, Meta(max_length=64, description=(
        "address the MAVLink UDP sockets bind to; beyond loopback only with rig up --listen"))] = "127.0.0.1"
    signing: Annotated[bool, Meta(description=(
        "MAVLink 2 signing on the fc-companion link with a per-run key; unsigned frames dropped"))] = True
    gcs_signing: Annotated[bool, Meta(description=(
        "sign the ground-station link too (its client needs the run's secrets/mavlink.key)"))] = False
    companion_sysid: Annotated[int, Meta(ge=1, le=255, description="system id the fc takes commands from on the companion link")] = 1
    companion_compid: Annotated[int, Meta(ge=0, le=255, description=(
        "component id of the companion (191 onboard computer; MAVSDK's is 195; 0: any)"))] = 191
    gcs_sysid: Annotated[int, Meta(ge=1, le=255, description="system id of the ground station (QGC 255, MAVSDK 245)")] = 255
    gcs_compid: Annotated[int, Meta(ge=0, le=255, description="component id of the ground station (0: any)")] = 0
    odometry_stale_s: Annotated[Seconds, Meta(ge=0.01, le=10, description=(
        "a setpoint computed on odometry older than this is refused (stale); the companion re-requests its streams"))] = 0.25


class FoxgloveCfg(_Cfg):
    """Seeing the flight (rig/viz/): the 3D scene in every recording, and the live view."""

    enabled: Annotated[bool, Meta(description="serve the run live to Foxglove from a node of its own (rig up --foxglove)")] = False
    port: Annotated[int, Meta(ge=0, le=65535, description="live view: WebSocket port on 127.0.0.1 (0: a free port)")] = 8765
    scene_hz: Annotated[Hz, Meta(ge=0, le=250, description=(
        "3D scene rate (sim time) in every recording and the live view, Hz (0: no scene)"))] = 30.0


VERDICTS = Literal["any", "stable", "marginal", "unstable", "not_stable", "not_unstable"]


class ExpectCfg(_Cfg):
    """expected outcome"""

    verdict: Annotated[VERDICTS, Meta(description=(
        "verdict this run is expected to reach (exit 1 if not); any: any verdict of a flight "
        "that stayed in the air and under control (a crash, lost control, a fly-away or "
        "non-finite state is never as expected)"))] = "any"
    flyaway_m: Annotated[float, Meta(gt=0, le=10000, description=(
        "fly-away bound, m: a vehicle farther than this from where its reference would have "
        "put it (the start point plus the integrated velocity reference) is lost, never as "
        "expected. Controlled flights of these profiles stay within a few m (tracking lag); "
        "a fly-away at 5 m/s passes 50 m in 10 s"))] = 50.0


class Profile(_Cfg):
    """hitl-rig run profile"""

    name: Annotated[str, Meta(pattern=NAME_PATTERN, description=(
        "profile name (names the run folder: a letter or digit, then letters, digits, space, _ . + -; at most 64)"))] = "run"
    duration_s: Annotated[Seconds, Meta(gt=0, le=7200, description="sim time to run, s")] = 20.0
    seed: Annotated[int, Meta(ge=0, le=2**32 - 1, description="seed for wind gusts, sensor noise and scenarios")] = 0
    vehicle: VehicleCfg = field(default_factory=VehicleCfg)
    payload: PayloadCfg = field(default_factory=PayloadCfg)
    wind: WindCfg = field(default_factory=WindCfg)
    noise: NoiseCfg = field(default_factory=NoiseCfg)
    scenario: ScenarioCfg = field(default_factory=ScenarioCfg)
    nodes: NodesCfg = field(default_factory=NodesCfg)
    zenoh: ZenohCfg = field(default_factory=ZenohCfg)
    link: LinkCfg = field(default_factory=LinkCfg)
    supervise: SuperviseCfg = field(default_factory=SuperviseCfg)
    foxglove: FoxgloveCfg = field(default_factory=FoxgloveCfg)
    expect: ExpectCfg = field(default_factory=ExpectCfg)


# -- loading and validation -------------------------------------------------------------
def _usable_cpus() -> set[int]:
    """The CPUs the run may use: the launcher's (RIG_CPUS, set for its nodes, which it may have
    pinned to fewer: `isolate`), else this process's."""
    given = os.environ.get("RIG_CPUS", "")
    if given:
        return {int(c) for c in given.split(",") if c.strip().isdigit()}
    try:
        return os.sched_getaffinity(0)
    except (AttributeError, OSError):  # not Linux
        return set(range(os.cpu_count() or 1))


def _check_cross_fields(p: Profile) -> None:
    from rig.linkcheck import check_link_fields  # noqa: PLC0415 - one module for the link's rules

    """Rules between keys (the per-key bounds are in the schema)."""
    sim = p.nodes.sim
    if not (1e9 / sim.physics_hz).is_integer():
        raise ProfileError(
            f"nodes.sim.physics_hz: {sim.physics_hz:g} Hz gives a step that is not a whole number of ns")
    ratio = sim.physics_hz / sim.publish_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ProfileError(
            f"nodes.sim.publish_hz: {sim.publish_hz:g} Hz does not divide physics_hz "
            f"{sim.physics_hz:g} Hz into whole physics steps")
    if p.nodes.fc.velocity_hz > sim.publish_hz:
        raise ProfileError(
            f"nodes.fc.velocity_hz: {p.nodes.fc.velocity_hz:g} Hz is faster than the state rate "
            f"nodes.sim.publish_hz {sim.publish_hz:g} Hz")
    odo = sim.publish_hz / p.nodes.fc.odometry_hz
    if abs(odo - round(odo)) > 1e-9 or round(odo) < 1:
        raise ProfileError(
            f"nodes.fc.odometry_hz: {p.nodes.fc.odometry_hz:g} Hz does not divide the state rate "
            f"nodes.sim.publish_hz {sim.publish_hz:g} Hz")
    ts_ns = p.nodes.companion.ts_s * 1e9
    if abs(ts_ns - round(ts_ns / 1e6) * 1e6) > 1.0:
        raise ProfileError(f"nodes.companion.ts_s: {p.nodes.companion.ts_s:g} s is not a whole "
                           "number of milliseconds")
    if sim.time_scale != 1.0 and p.nodes.companion.controller != "pid":
        raise ProfileError("nodes.sim.time_scale: only the pid pass-through may run faster than "
                           "real time (the MPC's compute is measured in real time)")
    if p.scenario.start == "ground" and p.payload.kind != "none":
        raise ProfileError("scenario.start: ground needs payload.kind none (the cable model is "
                           "rigid links: a payload cannot rest on the ground)")
    if p.scenario.hold_min_s > p.scenario.hold_max_s:
        raise ProfileError("scenario.hold_min_s: must not exceed scenario.hold_max_s")
    mpc = p.nodes.companion.mpc
    if mpc.control_horizon_s > mpc.horizon_s:
        raise ProfileError("nodes.companion.mpc.control_horizon_s: must not exceed horizon_s")
    if mpc.solver == "daqp" and mpc.formulation != "condensed":
        raise ProfileError("nodes.companion.mpc.solver: daqp solves the condensed formulation only; "
                           "set solver: osqp for formulation: sparse")
    check_link_fields(p)
    emu = p.nodes.companion.emulation
    if emu.isolate and not emu.cpu_affinity:
        raise ProfileError("nodes.companion.emulation.isolate: needs cpu_affinity (the CPUs to isolate)")
    usable = _usable_cpus()
    for i, cpu in enumerate(emu.cpu_affinity):
        if cpu not in usable:
            raise ProfileError(f"nodes.companion.emulation.cpu_affinity[{i}]: expected a CPU this "
                               f"machine lets us use ({', '.join(map(str, sorted(usable)))}), got {cpu}")


def profile_from_dict(data: Any, *, source: str = "profile") -> Profile:
    """Validate a raw mapping into a Profile; errors are prefixed with `source`."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: expected a mapping at the top level, got {describe(data)}")
    prof = convert(data, Profile, source)
    try:
        _check_cross_fields(prof)
    except ProfileError as exc:
        raise ProfileError(f"{source}: {exc}") from None
    return prof


def safe_name(text: str) -> str:
    """`text` as a profile name (a safe path component): other characters become `_`."""
    name = re.sub(r"[^A-Za-z0-9 _.+-]", "_", text)[:64]
    return name if re.match(NAME_PATTERN, name) else ("p" + name)[:64]


def _resolve_params_file(data: Any, folder: Path) -> None:
    """nodes.fc.params_file relative to the profile's folder (nodes read the resolved copy)."""
    fc = data.get("nodes", {}).get("fc", {}) if isinstance(data.get("nodes"), dict) else {}
    pf = fc.get("params_file") if isinstance(fc, dict) else None
    if isinstance(pf, str) and pf and not Path(pf).is_absolute():
        fc["params_file"] = str((folder / pf).resolve())


def load_profile(path: str | Path, overrides: list[str] | None = None) -> Profile:
    """Read, override and validate a profile YAML file (the check `rig up` makes before
    anything starts)."""
    p = Path(path)
    data = read_yaml(p, "profile")
    data.setdefault("name", safe_name(p.stem))
    try:
        data = apply_overrides(data, overrides or [])
    except ProfileError as exc:
        raise ProfileError(f"{p}: {exc}") from None
    _resolve_params_file(data, p.parent)
    return profile_from_dict(data, source=str(p))


def to_dict(obj: Any) -> Any:
    """The resolved profile as plain data (written as `profile.yaml` in the run dir)."""
    return msgspec.to_builtins(obj)


def profile_schema() -> dict[str, Any]:
    """JSON Schema of a profile file (msgspec.json.schema: descriptions, defaults, bounds)."""
    defs = msgspec.json.schema(Profile)["$defs"]
    top = defs.pop("Profile")
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **top,
            "title": "hitl-rig profile", "$defs": defs}
