"""The MPC as the companion runs it: model file, MPC core, compute model or emulation, setpoints.

    ctl = MpcCompanion(profile, model_file, compute)   # in the companion core
    out = ctl.update(odometry, r_mps, t_s)             # -> CompanionOutput (acceleration setpoint)

The model is checked against the profile (Ts, outputs, input). Building a missing model
(training flight + identification) is rig/models.py's job, above this layer.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from rig.control.companion import CompanionOutput
from rig.control.compute import ComputeModel
from rig.control.emulation import Emulation, apply_emulation, spin_cpu
from rig.control.mpc import MpcController
from rig.control.mpc_config import MpcConfig
from rig.control.px4 import FcParams
from rig.messages import TrajectorySetpoint, VehicleOdometry
from rig.profile import Profile
from rig.sysid.model import LinearModel

OUTPUTS = ("v_n", "swing_n")
INPUTS = ("acc_sp_n",)
MEAS_STD_FLOOR = (1e-4, 2e-5)  # m/s, rad: Kalman measurement std when the profile has no noise
PLAN_POINTS = 40  # companion/stats carries the plan decimated to at most this many entries


def check_model(profile: Profile, path: Path) -> LinearModel:
    """Load a model file and check it fits the profile (Ts, outputs, input)."""
    model = LinearModel.load(path)
    model.check_compatible(profile.nodes.companion.ts_s, OUTPUTS, INPUTS)
    return model


def mpc_config(profile: Profile, *, modelled: bool = False) -> MpcConfig:
    """The MPC's settings; `modelled`: the compute model applies the slowdown (lockstep), so
    the time limit is not divided by it here."""
    m = profile.nodes.companion.mpc
    slow = 1.0 if modelled else profile.nodes.companion.emulation.slowdown
    # The Kalman filter's measurement noise is the sensor noise the fc's estimate carries
    # (profile `noise`: the same numbers the sensor model draws with), floored so that a
    # noise-free run still has a well-posed filter (it then trusts the samples almost fully).
    n = profile.noise
    meas = (max(n.vel_mps, MEAS_STD_FLOOR[0]), max(n.swing_rad, MEAS_STD_FLOOR[1]))
    return MpcConfig(ts_s=profile.nodes.companion.ts_s, horizon_s=m.horizon_s,
                     control_horizon_s=m.control_horizon_s, w_velocity=m.w_velocity,
                     w_swing_rate=m.w_swing_rate, w_swing=m.w_swing, w_input=m.w_input,
                     w_input_rate=m.w_input_rate, rate_ref_ts_s=m.input_rate_ref_ts_s, u_max=FcParams().acc_hor_max,
                     formulation=m.formulation, solver=m.solver, solve_time_limit_frac=m.solve_time_frac / slow,
                     estimator=m.estimator, disturbance_model=m.disturbance_model,
                     disturbance_gain=m.disturbance_gain, meas_std=meas,
                     proc_std=tuple(float(x) for x in m.proc_std), dist_std=m.dist_std,
                     adaptive_rho=m.adaptive_rho)


class MpcCompanion:
    """The MPC behind the companion's interface. With a modelled `compute` (lockstep) nothing
    is emulated on this machine: the model gives every time, the time limit acts on it."""

    name = "mpc"

    def __init__(self, profile: Profile, model_file: Path, compute: ComputeModel,
                 emulation_name: str = "hitl-rig") -> None:
        self.model = check_model(profile, model_file)
        self.compute = compute
        emu = profile.nodes.companion.emulation
        # basis "model" (real time): the emulated companion spins to the profile's compute model,
        # and its time limit cuts on that modelled time, as lockstep's does
        self.emulated = (ComputeModel.emulated(profile)
                         if not compute.modelled and emu.basis == "model" and emu.slowdown > 1.0 else None)
        timed = compute if compute.modelled else self.emulated
        self.config = mpc_config(profile, modelled=timed is not None)
        self.mpc = MpcController(self.model, self.config,
                                 solve_time=timed.solve_time_s if timed is not None else None)
        self.emulation = (Emulation() if compute.modelled
                          else apply_emulation(emu, emulation_name, solver=self.config.solver))
        self.budget_s = profile.nodes.companion.mpc.solve_time_frac * profile.nodes.companion.ts_s
        self.alt_z = -profile.scenario.hover_alt_m

    def update(self, odom: VehicleOdometry, r_mps: float, t_s: float) -> CompanionOutput:
        w0, c0 = time.perf_counter(), time.thread_time()
        out = self.mpc.update(int(t_s * 1e9), [odom.velocity[0], odom.swing_n], r_mps)
        if self.emulated is not None:  # the modelled solve (cut at the limit) plus the fixed part
            solve = out.solve_cpu_s if math.isfinite(out.solve_cpu_s) else 0.0
            spin_cpu(solve + self.emulated.slowdown * self.emulated.base_s - (time.thread_time() - c0))
            cpu = time.thread_time() - c0
        else:
            cpu = self.emulation.after_solve(out.solve_cpu_s, out.iterations)
        wall = time.perf_counter() - w0  # the whole controller update, emulation included
        if self.compute.modelled:
            wall = cpu = self.compute.update_time_s(out.iterations, wall, solve_s=out.solve_wall_s)
        # a solve cut by its time limit delivered no fresh plan in time: a miss in both modes
        # (lockstep cuts on the modelled time, real time on the solver's own wall clock)
        deadline_met = wall <= self.budget_s and out.deadline_met
        # PX4 needs x and y in pairs and every axis: North acceleration, East acceleration 0,
        # altitude by position (as the thesis's MAVROS node would send)
        sp = TrajectorySetpoint(position=[None, None, self.alt_z], acceleration=[out.u, 0.0, None])
        obj = out.objective if math.isfinite(out.objective) else 0.0
        plan = self.mpc.plan  # (Nc, nu), absolute: for the 3D scene's planned trajectory
        stride = 1 if plan is None else -(-len(plan) // PLAN_POINTS)
        return CompanionOutput(setpoint=sp, u=[out.u], status=out.status, iterations=out.iterations,
                               solve_wall_s=wall, solve_cpu_s=cpu, deadline_met=deadline_met,
                               fallbacks=self.mpc.stats.fallbacks, objective=obj,
                               plan=[] if plan is None else plan[::stride, 0].tolist(),
                               plan_dt_s=0.0 if plan is None else stride * self.config.ts_s)

    def close(self) -> None:
        self.emulation.release()
