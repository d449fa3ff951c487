"""Profiles: the typed schema of a run, loaded from YAML with clear, key-path errors.

Defaults live here, once, in the dataclasses below. A profile file names only what it
changes; unknown keys and bad values are errors naming the key path:

    >>> load_profile("profiles/step_pid.yaml", overrides=["nodes.companion.ts_s=0.03"])
    >>> # profiles/x.yaml: nodes.companion.ts_s: expected a number > 0, got "fast"

`profile_schema()` gives the JSON Schema (for editor completion); `to_dict(profile)` the
resolved profile that is written next to every recording.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

import yaml

from rig.errors import ProfileError


def _f(default: Any, doc: str, **rules: Any) -> Any:
    """A schema field: default, description (with unit) and rules (gt, ge, le, lt)."""
    meta = {"doc": doc, **rules}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    if dataclasses.is_dataclass(default) and isinstance(default, type):
        return field(default_factory=default, metadata=meta)
    return field(default=default, metadata=meta)


# -- the schema ------------------------------------------------------------------------
@dataclass
class VehicleCfg:
    name: Literal["honeybee", "heavy_x"] = _f("honeybee", "airframe (rig/physics/vehicles.py)")


@dataclass
class PayloadCfg:
    kind: Literal["none", "single", "double"] = _f("single", "payload variant")
    mass_kg: float = _f(0.2, "payload (upper) mass, kg", gt=0, le=5)
    length_m: float = _f(0.5, "cable (upper link) length, m", gt=0, le=5)
    damping_nms: float = _f(0.0, "cable joint damping, N m s/rad; the thesis's payload: 0.003 "
                            "(its reaction torque on the frame feeds the swing through the "
                            "attitude loop: profiles/*_joint_damped.yaml)", ge=0, le=1)
    mass2_kg: float = _f(0.1, "double pendulum: lower mass, kg", gt=0, le=5)
    length2_m: float = _f(0.6, "double pendulum: lower link, m", gt=0, le=5)
    drag_ns_m: float = _f(0.012, "linear air drag on each payload mass, N s/m (against the "
                          "wind); 0.012 on 0.5 m damps as the thesis's joint damping 0.003",
                          ge=0, le=10)
    hook_below_m: float = _f(0.0, "cable attachment point (hook) below the vehicle's CoM, m",
                             ge=0, le=1)


@dataclass
class WindCfg:
    mean_ned_mps: list[float] = _f([0.0, 0.0, 0.0], "mean wind, m/s, NED (3 values)", length=3)
    gust_std_mps: float = _f(0.0, "gust standard deviation, m/s", ge=0, le=20)
    gust_tau_s: float = _f(2.0, "gust correlation time, s", gt=0)


@dataclass
class NoiseCfg:
    pos_m: float = _f(0.005, "position noise std, m", ge=0)
    vel_mps: float = _f(0.01, "velocity noise std, m/s", ge=0)
    att_rad: float = _f(0.002, "attitude noise std, rad", ge=0)
    rate_radps: float = _f(0.005, "gyro noise std, rad/s", ge=0)
    swing_rad: float = _f(0.002, "cable-angle sensor noise std, rad", ge=0)


@dataclass
class ScenarioCfg:
    kind: Literal["step", "random_steps", "accel_pulse"] = _f(
        "step", "scenario driven by the companion; accel_pulse: a North acceleration pulse, then "
        "zero acceleration (a force-driven free swing, for rig estimate-length)")
    hover_alt_m: float = _f(2.0, "hover altitude above the start, m", gt=0, le=100)
    step_time_s: float = _f(5.0, "step: time of the North step, s", ge=0)
    step_velocity_mps: float = _f(1.0, "step: North velocity after the step, m/s", ge=-12, le=12)
    amplitude_mps: float = _f(1.5, "random_steps: max |velocity|, m/s", gt=0, le=12)
    hold_min_s: float = _f(2.0, "random_steps: shortest hold, s", gt=0)
    hold_max_s: float = _f(6.0, "random_steps: longest hold, s", gt=0)
    dither_mps2: float = _f(0.0, "pid: random North acceleration feed-forward (PRBS) amplitude, "
                            "m/s^2; excitation independent of the feedback, for identification",
                            ge=0, le=5)
    dither_hold_s: float = _f(0.3, "pid: dither switching period, s", gt=0, le=10)
    pulse_mps2: float = _f(1.0, "accel_pulse: North acceleration of the pulse, m/s^2", ge=-5, le=5)
    pulse_s: float = _f(0.5, "accel_pulse: pulse length, s", gt=0, le=10)


@dataclass
class SimNodeCfg:
    physics_hz: float = _f(1000.0, "physics rate, Hz", gt=0, le=10000)
    publish_hz: float = _f(250.0, "state publish rate, Hz (divides physics_hz)", gt=0)
    time_scale: float = _f(1.0, "sim seconds per wall second (>1: faster than real time; "
                           "pid pass-through only)", gt=0, le=10)


@dataclass
class FcNodeCfg:
    velocity_hz: float = _f(50.0, "velocity loop rate, Hz", gt=0, le=1000)
    offboard_timeout_s: float = _f(1.0, "COM_OF_LOSS_T: setpoint loss -> hold, s", gt=0, le=60)
    status_hz: float = _f(10.0, "fc/status rate, Hz", gt=0, le=100)
    odometry_hz: float = _f(125.0, "fc/odometry rate to the companion, Hz (divides publish_hz)",
                            gt=0, le=1000)


@dataclass
class MpcCfg:
    model: str = _f("", "model file (rig identify), relative to the repo; empty: "
                    "models/<method>_q<q>_ts<ms>_<plant>.npz, built from train_pid if absent")
    q: int = _f(50, "delay-embedding depth of the model (when the model is built here)", ge=1, le=200)
    method: Literal["dmdc", "havokc"] = _f("dmdc", "identification method (when built here)")
    formulation: Literal["condensed", "sparse"] = _f("condensed", "QP formulation")
    solver: Literal["daqp", "osqp"] = _f(
        "daqp", "QP solver: daqp (exact dual active set; the condensed formulation only) or osqp "
        "(ADMM; either formulation, the sparse one needs it)")
    horizon_s: float = _f(8.0, "prediction horizon, s", gt=0, le=60)
    control_horizon_s: float = _f(4.0, "control horizon, s", gt=0, le=60)
    w_velocity: float = _f(3.75, "velocity error weight (the thesis: 1.5; see profiles/step_mpc.yaml)",
                           ge=0)
    w_swing_rate: float = _f(15.0, "swing rate weight", ge=0)
    w_swing: float = _f(0.0, "swing angle weight", ge=0)
    w_input: float = _f(0.1, "input weight", ge=0)
    w_input_rate: float = _f(10.0, "input rate weight", ge=0)
    solve_time_frac: float = _f(0.5, "solver time limit as a fraction of Ts", gt=0, le=1)
    adaptive_rho: bool = _f(False, "OSQP re-tunes rho during solves (a refactorisation: an "
                            "occasional long solve); off: the same cost every tick", )
    estimator: Literal["kalman", "history"] = _f(
        "kalman", "state estimate fed to the MPC: kalman (steady-state Kalman filter on the delay "
        "model, sensor noise std from `noise`) or history (raw measured outputs)")
    disturbance_model: Literal["input", "outputs", "velocity"] = _f(
        "input", "offset-free disturbance: input (bias on the acceleration input, E = B; needs "
        "kalman), outputs or velocity (on the newest output rows)")
    dist_std: float = _f(0.003, "kalman: per-step random-walk std of the disturbance "
                         "(m/s^2 for input): how fast the bias estimate may move", gt=0)
    proc_std: list[float] = _f([0.001, 0.0005], "kalman: model one-step error std per step "
                               "[v m/s, swing rad] (model mismatch)")
    disturbance_gain: float = _f(0.1, "history: gain L of the disturbance update", gt=0, le=1)


@dataclass
class EmulationCfg:
    cpu_affinity: list[int] = _f([], "CPUs the companion may run on (empty: any)")
    isolate: bool = _f(False, "keep every other node (and the router) off the companion's "
                       "cpu_affinity CPUs, as if the companion were its own computer")
    cpu_quota_percent: float = _f(0.0, "cgroup CPU quota, % of one core (0: none)", ge=0, le=100)
    slowdown: float = _f(1.0, "spin (slowdown - 1) x solve CPU time after each solve", ge=1, le=100)
    basis: Literal["work", "cpu"] = _f(
        "work", "what slowdown multiplies: work = solver iterations x this machine's low-percentile "
        "CPU time per iteration (the slow CPU's cost of the same work); cpu = each solve's measured "
        "CPU time (also multiplies this machine's jitter)")


@dataclass
class ComputeCfg:
    model: Literal["auto", "measured", "work", "fixed"] = _f(
        "auto", "the companion's compute time (rig/control/compute.py): measured = each update's "
        "wall time; work = slowdown x (base_s + iterations x per_iter_s) + a seeded residual; "
        "fixed = slowdown x fixed_s; auto = work in lockstep, measured in real time")
    base_s: float = _f(0.000374, "work: one controller update without the solver's iterations, s "
                       "(rig calibrate; default: step_mpc with DAQP in real time on the "
                       "development machine)", ge=0, le=1)
    per_iter_s: float = _f(3.5e-6, "work: one solver iteration, s (rig calibrate; default: DAQP's "
                           "on the q = 50 QP, rig bench mpc)", ge=0, le=0.1)
    residual_quantiles_s: list[float] = _f(
        [], "work: quantiles 0..1 (evenly spaced) of the residual time per update, s; drawn "
        "seeded by inverse CDF (rig calibrate); empty: none")
    fixed_s: float = _f(0.001, "fixed: the time of every update, s", ge=0, le=1)


@dataclass
class CompanionNodeCfg:
    controller: Literal["pid", "mpc"] = _f("pid", "pid: velocity pass-through; mpc: acceleration")
    ts_s: float = _f(0.02, "controller sample time, s", gt=0, le=1)
    mpc: MpcCfg = _f(MpcCfg, "MPC settings")
    emulation: EmulationCfg = _f(EmulationCfg, "slower-companion emulation")
    compute: ComputeCfg = _f(ComputeCfg, "compute model (lockstep's virtual time)")


@dataclass
class MonitorNodeCfg:
    rate_hz: float = _f(50.0, "sampling rate, Hz", gt=0, le=1000)


@dataclass
class RecorderNodeCfg:
    flush_s: float = _f(1.0, "longest time between chunk flushes, s", gt=0, le=10)
    chunk_kib: int = _f(1024, "MCAP chunk size, KiB", gt=0)


@dataclass
class NodesCfg:
    sim: SimNodeCfg = _f(SimNodeCfg, "simulator node")
    fc: FcNodeCfg = _f(FcNodeCfg, "flight-controller node")
    companion: CompanionNodeCfg = _f(CompanionNodeCfg, "companion node")
    monitor: MonitorNodeCfg = _f(MonitorNodeCfg, "resource monitor node")
    recorder: RecorderNodeCfg = _f(RecorderNodeCfg, "MCAP recorder node")


@dataclass
class ZenohCfg:
    listen: list[str] = _f([], "router endpoints (empty: tcp/127.0.0.1:<free port>)")
    connect: list[str] = _f([], "connect to another host's router instead of hosting one")
    config_file: str = _f("", "Zenoh JSON5 config merged under ours (TLS, access control)")


RESTARTABLE = Literal["companion", "monitor"]


@dataclass
class SuperviseCfg:
    """What `rig up` does when a node fails (the per-node `restart` / `on_failure` policy).

    Default (both lists empty): `restart: never` and the run ends with exit 3. A companion
    failure ends it after the fc's offboard timeout (+0.5 s), so the failsafe is recorded.
    """

    restart: list[RESTARTABLE] = _f([], "nodes restarted when they fail (restart: on-failure); "
                                    "offboard then re-engages under PX4's rules")
    continue_on_failure: list[RESTARTABLE] = _f(
        [], "nodes whose failure is reported but does not end the run (on_failure: continue), "
        "e.g. companion: observe the fc holding position")
    max_restarts: int = _f(3, "restarts per node before its failure ends the run", ge=0, le=100)
    restart_delay_s: float = _f(0.2, "wait before restarting a failed node, s", ge=0, le=60)


@dataclass
class LinkCfg:
    """How the companion talks to the fc (issue 6; rig/mavlink/). Default: Zenoh topics."""

    mode: Literal["zenoh", "mavlink"] = _f("zenoh", "zenoh: fc/odometry + fc/setpoint topics; "
                                           "mavlink: PX4 MAVLink (ODOMETRY in, "
                                           "SET_POSITION_TARGET_LOCAL_NED out)")
    transport: Literal["udp", "uart"] = _f("udp", "mavlink: udp on 127.0.0.1, or a uart (an "
                                           "emulated pty pair throttled to baud, or `device`)")
    baud: int = _f(921600, "uart: baud rate (10 bits a byte: capacity baud/10 bytes/s)",
                   ge=300, le=20000000)
    device: str = _f("", "uart: real serial device for the fc (e.g. /dev/ttyUSB0); empty: "
                     "rig up makes a pseudo-terminal pair")
    buffer_bytes: int = _f(4096, "uart emulation: per-direction buffer; bytes beyond it are "
                           "dropped (and counted)", ge=64, le=16777216)
    fc_url: str = _f("", "udp: the fc's endpoint (pymavlink URL, e.g. udpout:127.0.0.1:14540); "
                     "empty: a free loopback port")
    companion_url: str = _f("", "udp: the companion's endpoint; empty: the peer of fc_url")
    gcs_url: str = _f("", "second fc endpoint for a ground station, e.g. "
                      "udpout:127.0.0.1:14550 (empty: none)")
    odometry_hz: float = _f(100.0, "ODOMETRY (and swing DEBUG_VECT) rate the companion "
                            "requests with SET_MESSAGE_INTERVAL", gt=0, le=250)
    lockstep_latency_s: float = _f(0.0003, "lockstep: the link's one-way latency, s (a loopback "
                                   "UDP hop; add a UART adapter's own)", ge=0, le=1)


@dataclass
class FoxgloveCfg:
    """Seeing the flight (rig/viz/): the 3D scene in every recording, and the live view."""

    enabled: bool = _f(False, "serve the run live to Foxglove from a node of its own "
                       "(rig up --foxglove)")
    port: int = _f(8765, "live view: WebSocket port on 127.0.0.1 (0: a free port)", ge=0, le=65535)
    scene_hz: float = _f(30.0, "3D scene rate (sim time) in every recording and the live view, "
                         "Hz (0: no scene)", ge=0, le=250)


@dataclass
class ExpectCfg:
    verdict: Literal["any", "stable", "marginal", "unstable", "not_stable", "not_unstable"] = _f(
        "any", "verdict this run is expected to reach (exit 1 if not)")


@dataclass
class Profile:
    name: str = _f("run", "profile name (used in the run directory)")
    duration_s: float = _f(20.0, "sim time to run, s", gt=0, le=7200)
    seed: int = _f(0, "seed for wind gusts, sensor noise and scenarios", ge=0)
    vehicle: VehicleCfg = _f(VehicleCfg, "vehicle")
    payload: PayloadCfg = _f(PayloadCfg, "payload")
    wind: WindCfg = _f(WindCfg, "wind")
    noise: NoiseCfg = _f(NoiseCfg, "sensor noise on what the fc sees")
    scenario: ScenarioCfg = _f(ScenarioCfg, "velocity scenario")
    nodes: NodesCfg = _f(NodesCfg, "per-node settings")
    zenoh: ZenohCfg = _f(ZenohCfg, "Zenoh endpoints")
    link: LinkCfg = _f(LinkCfg, "companion <-> fc link (zenoh or mavlink)")
    supervise: SuperviseCfg = _f(SuperviseCfg, "node failure policy (restart / continue)")
    foxglove: FoxgloveCfg = _f(FoxgloveCfg, "Foxglove: 3D scene and live view")
    expect: ExpectCfg = _f(ExpectCfg, "expected outcome")


# -- loading and validation -------------------------------------------------------------
def _describe(value: Any) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if value is None:
        return "nothing"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return repr(value)


def _rules_text(meta: dict[str, Any]) -> str:
    parts = []
    for rule, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if rule in meta:
            parts.append(f"{sym} {meta[rule]:g}")
    return " and ".join(parts)


def _check_number(path: str, value: Any, is_int: bool, meta: dict[str, Any]) -> float | int:
    kind = "a whole number" if is_int else "a number"
    rules = _rules_text(meta)
    expected = f"expected {kind}{' ' + rules if rules else ''}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProfileError(f"{path}: {expected}, got {_describe(value)}")
    if is_int and not (isinstance(value, int) or float(value).is_integer()):
        raise ProfileError(f"{path}: {expected}, got {value!r}")
    if not math.isfinite(value):
        raise ProfileError(f"{path}: {expected}, got {value!r}")
    ok = all(
        (
            ("gt" not in meta or value > meta["gt"]),
            ("ge" not in meta or value >= meta["ge"]),
            ("lt" not in meta or value < meta["lt"]),
            ("le" not in meta or value <= meta["le"]),
        )
    )
    if not ok:
        raise ProfileError(f"{path}: {expected}, got {value!r}")
    return int(value) if is_int else float(value)


def _convert(path: str, tp: Any, value: Any, meta: dict[str, Any]) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            opts = ", ".join(str(c) for c in choices)
            raise ProfileError(f"{path}: expected one of {opts}, got {_describe(value)}")
        return value
    if tp is float or tp is int:
        return _check_number(path, value, tp is int, meta)
    if tp is str:
        if not isinstance(value, str):
            raise ProfileError(f"{path}: expected text, got {_describe(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ProfileError(f"{path}: expected true or false, got {_describe(value)}")
        return value
    if origin is list:
        (item_tp,) = get_args(tp)
        if not isinstance(value, list):
            raise ProfileError(f"{path}: expected a list, got {_describe(value)}")
        if "length" in meta and len(value) != meta["length"]:
            raise ProfileError(f"{path}: expected {meta['length']} values, got {len(value)}")
        return [_convert(f"{path}[{i}]", item_tp, v, {}) for i, v in enumerate(value)]
    if origin in (Union, types.UnionType):
        raise ProfileError(f"{path}: unsupported schema type")  # pragma: no cover
    raise ProfileError(f"{path}: unsupported schema type {tp!r}")  # pragma: no cover


def _build(cls: type, data: Any, path: str) -> Any:
    where = f"{path}: " if path else ""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProfileError(f"{where}expected a mapping, got {_describe(data)}".strip())
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if k not in fields:
            known = ", ".join(fields)
            raise ProfileError(f"{path + '.' if path else ''}{k}: unknown key (known: {known})")
    kwargs = {}
    for name, fld in fields.items():
        if name in data:
            sub = f"{path}.{name}" if path else name
            kwargs[name] = _convert(sub, hints[name], data[name], dict(fld.metadata))
    return cls(**kwargs)


def _check_cross_fields(p: Profile) -> None:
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
    if p.scenario.hold_min_s > p.scenario.hold_max_s:
        raise ProfileError("scenario.hold_min_s: must not exceed scenario.hold_max_s")
    mpc = p.nodes.companion.mpc
    if mpc.control_horizon_s > mpc.horizon_s:
        raise ProfileError("nodes.companion.mpc.control_horizon_s: must not exceed horizon_s")
    if mpc.solver == "daqp" and mpc.formulation != "condensed":
        raise ProfileError("nodes.companion.mpc.solver: daqp solves the condensed formulation only; "
                           "set solver: osqp for formulation: sparse")
    emu = p.nodes.companion.emulation
    if emu.isolate and not emu.cpu_affinity:
        raise ProfileError("nodes.companion.emulation.isolate: needs cpu_affinity (the CPUs to isolate)")
    for i, cpu in enumerate(p.nodes.companion.emulation.cpu_affinity):
        if cpu < 0:
            raise ProfileError(f"nodes.companion.emulation.cpu_affinity[{i}]: expected a CPU index >= 0, got {cpu}")


def _parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise ProfileError(f"--set {text}: expected key.path=value")
    path, raw = text.split("=", 1)
    keys = [k for k in path.strip().split(".") if k]
    if not keys:
        raise ProfileError(f"--set {text}: expected key.path=value")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    if isinstance(value, str):  # YAML 1.1 reads 1e-3 as text; a number is what was meant
        try:
            value = float(value)
        except ValueError:
            pass
    return keys, value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Set `a.b.c=value` entries (values parsed as YAML) in a raw profile mapping."""
    for text in overrides:
        keys, value = _parse_override(text)
        node = data
        for k in keys[:-1]:
            nxt = node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            if not isinstance(nxt, dict):
                raise ProfileError(f"--set {text}: {k} is not a mapping")
            node = nxt
        node[keys[-1]] = value
    return data


def profile_from_dict(data: Any, *, source: str = "profile") -> Profile:
    """Validate a raw mapping into a Profile; errors are prefixed with `source`."""
    try:
        prof = _build(Profile, data, "")
        _check_cross_fields(prof)
    except ProfileError as exc:
        raise ProfileError(f"{source}: {exc}") from None
    return prof


def load_profile(path: str | Path, overrides: list[str] | None = None) -> Profile:
    """Read, override and validate a profile YAML file."""
    p = Path(path)
    if not p.is_file():
        raise ProfileError(f"{p}: no such profile file")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ProfileError(f"{p}: not valid YAML{where}: {problem}") from None
    except (UnicodeDecodeError, OSError) as exc:
        raise ProfileError(f"{p}: cannot read: {exc}") from None
    if not isinstance(data, dict):
        raise ProfileError(f"{p}: expected a mapping at the top level, got {_describe(data)}")
    data.setdefault("name", p.stem)
    try:
        data = apply_overrides(data, overrides or [])
    except ProfileError as exc:
        raise ProfileError(f"{p}: {exc}") from None
    return profile_from_dict(data, source=str(p))


def to_dict(obj: Any) -> Any:
    """The resolved profile as plain data (written as `profile.yaml` in the run dir)."""
    return dataclasses.asdict(obj)


# -- JSON Schema -----------------------------------------------------------------------
def _schema_of(tp: Any, meta: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if "doc" in meta:
        out["description"] = meta["doc"]
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        hints = typing.get_type_hints(tp)
        props = {}
        for f in dataclasses.fields(tp):
            sub = _schema_of(hints[f.name], dict(f.metadata))
            if f.default is not dataclasses.MISSING:
                sub["default"] = f.default
            elif f.default_factory is not dataclasses.MISSING and not dataclasses.is_dataclass(
                    hints[f.name]):
                sub["default"] = f.default_factory()
            props[f.name] = sub
        out.update(type="object", properties=props, additionalProperties=False)
    elif origin is Literal:
        out["enum"] = list(get_args(tp))
    elif tp is float or tp is int:
        out["type"] = "number" if tp is float else "integer"
        for rule, key in (("gt", "exclusiveMinimum"), ("ge", "minimum"), ("lt", "exclusiveMaximum"),
                          ("le", "maximum")):
            if rule in meta:
                out[key] = meta[rule]
    elif tp is str:
        out["type"] = "string"
    elif tp is bool:
        out["type"] = "boolean"
    elif origin is list:
        out["type"] = "array"
        out["items"] = _schema_of(get_args(tp)[0], {})
        if "length" in meta:
            out["minItems"] = out["maxItems"] = meta["length"]
    return out


def profile_schema() -> dict[str, Any]:
    """JSON Schema of a profile file."""
    schema = _schema_of(Profile, {"doc": "hitl-rig run profile"})
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "hitl-rig profile"
    return schema
