"""The MPC as the companion runs it: model file, MPC core, compute emulation, setpoints.

    ensure_model(profile, say=print)       # before launch: build the model if it is absent
    ctl = MpcCompanion(profile, run_dir)   # in the companion node
    out = ctl.update(odometry, r_mps, t_s) # -> CompanionOutput with an acceleration setpoint

The model is checked against the profile (Ts, outputs, input) before anything flies. A
missing model named by default is built the way the thesis did it: a PID training flight
(profiles/train_pid.yaml with this profile's vehicle, payload, wind and noise), then DMDc.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

from rig.control.companion import CompanionOutput
from rig.control.emulation import apply_emulation
from rig.control.mpc import MpcConfig, MpcController
from rig.control.px4 import FcParams
from rig.errors import ModelFileError
from rig.messages import TrajectorySetpoint, VehicleOdometry
from rig.profile import Profile, load_profile, to_dict
from rig.sysid.model import LinearModel

REPO_ROOT = Path(__file__).resolve().parents[2]
OUTPUTS = ("v_n", "swing_n")
INPUTS = ("acc_sp_n",)
TRAINING_PROFILE = REPO_ROOT / "profiles" / "train_pid.yaml"
MEAS_STD_FLOOR = (1e-4, 2e-5)  # m/s, rad: Kalman measurement std when the profile has no noise


def plant_key(profile: Profile) -> str:
    """A short hash of what the model depends on: vehicle, payload, wind, noise."""
    d = to_dict(profile)
    key = json.dumps({k: d[k] for k in ("vehicle", "payload", "wind", "noise")}, sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:8]


def model_path(profile: Profile) -> Path:
    mpc = profile.nodes.companion.mpc
    if mpc.model:
        p = Path(mpc.model)
        return p if p.is_absolute() else REPO_ROOT / p
    ms = round(profile.nodes.companion.ts_s * 1e3)
    # The name changes with the plant and with the training profile, so a stale model is
    # never picked up after either changes.
    return REPO_ROOT / "models" / f"{mpc.method}_q{mpc.q}_ts{ms}_{plant_key(profile)}{training_key()}.npz"


def check_model(profile: Profile, path: Path) -> LinearModel:
    model = LinearModel.load(path)
    model.check_compatible(profile.nodes.companion.ts_s, OUTPUTS, INPUTS)
    return model


def training_key() -> str:
    """A short hash of the training profile: a changed profile means a new training flight."""
    return hashlib.sha256(TRAINING_PROFILE.read_bytes()).hexdigest()[:6]


def ensure_model(profile: Profile, say: Callable[[str], None] = print) -> Path:
    """The profile's model file, built (training flight + identification) if it is absent."""
    path = model_path(profile)
    if path.exists():
        check_model(profile, path)
        return path
    if profile.nodes.companion.mpc.model:
        raise ModelFileError(f"model {path}: no such file (nodes.companion.mpc.model); "
                             f"build it with `rig identify`")
    from rig.lockstep import run_lockstep  # noqa: PLC0415
    from rig.sysid.workflow import identify  # noqa: PLC0415

    rec_dir = REPO_ROOT / "recordings" / "training" / f"{plant_key(profile)}_{training_key()}"
    rec = rec_dir / "run.mcap"
    if not rec.exists():
        say(f"model {path.name} not found: flying the training profile {TRAINING_PROFILE.name} "
            f"in lockstep (120 s of sim time, about 15 s) ...")
        d = to_dict(profile)
        train = load_profile(TRAINING_PROFILE, [
            f"{k}={json.dumps(d[k])}" for k in ("vehicle", "payload", "wind", "noise")])
        (rec_dir / "logs").mkdir(parents=True, exist_ok=True)
        import yaml  # noqa: PLC0415

        (rec_dir / "profile.yaml").write_text(yaml.safe_dump(to_dict(train), sort_keys=False))
        # The training flight is the PID pass-through: nothing to measure in real time, so it
        # runs in lockstep (same cores, deterministic). `rig up profiles/train_pid.yaml` flies
        # the same thing with processes.
        run_lockstep(train, rec_dir, compute_delay=False)
    mpc = profile.nodes.companion.mpc
    say(f"identifying {mpc.method} q={mpc.q} at Ts={profile.nodes.companion.ts_s * 1e3:.0f} ms from {rec}")
    res = identify([rec], method=mpc.method, q=mpc.q, p=None, ts_s=profile.nodes.companion.ts_s,
                   out=path, plot=True)
    nm = res.model.fit["test"]["nmae"]
    say("model " + path.name + ": held-out NMAE " + ", ".join(f"{k} {v * 100:.1f} %" for k, v in nm.items()))
    return path


def mpc_config(profile: Profile) -> MpcConfig:
    m = profile.nodes.companion.mpc
    slow = profile.nodes.companion.emulation.slowdown
    # The Kalman filter's measurement noise is the sensor noise the fc's estimate carries
    # (profile `noise`: the same numbers the sensor model draws with), floored so that a
    # noise-free run still has a well-posed filter (it then trusts the samples almost fully).
    n = profile.noise
    meas = (max(n.vel_mps, MEAS_STD_FLOOR[0]), max(n.swing_rad, MEAS_STD_FLOOR[1]))
    return MpcConfig(ts_s=profile.nodes.companion.ts_s, horizon_s=m.horizon_s,
                     control_horizon_s=m.control_horizon_s, w_velocity=m.w_velocity,
                     w_swing_rate=m.w_swing_rate, w_swing=m.w_swing, w_input=m.w_input,
                     w_input_rate=m.w_input_rate, u_max=FcParams().acc_hor_max,
                     formulation=m.formulation, solve_time_limit_frac=m.solve_time_frac / slow,
                     estimator=m.estimator, disturbance_model=m.disturbance_model,
                     disturbance_gain=m.disturbance_gain, meas_std=meas,
                     proc_std=tuple(float(x) for x in m.proc_std), dist_std=m.dist_std,
                     adaptive_rho=m.adaptive_rho)


class MpcCompanion:
    name = "mpc"

    def __init__(self, profile: Profile, run_dir: Path) -> None:
        staged = run_dir / "model.npz"
        self.model = check_model(profile, staged if staged.exists() else model_path(profile))
        self.config = mpc_config(profile)
        self.mpc = MpcController(self.model, self.config)
        self.emulation = apply_emulation(profile.nodes.companion.emulation, f"hitl-rig-{run_dir.name}")
        self.budget_s = profile.nodes.companion.mpc.solve_time_frac * profile.nodes.companion.ts_s

    def update(self, odom: VehicleOdometry, r_mps: float, t_s: float) -> CompanionOutput:
        w0 = time.perf_counter()
        out = self.mpc.update(int(t_s * 1e9), [odom.velocity[0], odom.swing_n], r_mps)
        cpu = self.emulation.after_solve(out.solve_cpu_s, out.iterations)
        wall = time.perf_counter() - w0  # the whole controller update, emulation included
        sp = TrajectorySetpoint(acceleration=[out.u, None, None])
        obj = out.objective if math.isfinite(out.objective) else 0.0
        return CompanionOutput(setpoint=sp, u=[out.u], status=out.status, iterations=out.iterations,
                               solve_wall_s=wall, solve_cpu_s=cpu, deadline_met=wall <= self.budget_s,
                               fallbacks=self.mpc.stats.fallbacks, objective=obj)

    def close(self) -> None:
        self.emulation.release()
