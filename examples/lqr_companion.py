"""An LQR companion on the rig's identified model: a worked example of a controller plug-in.

Fly it (profiles/step_lqr.yaml names it):

    rig up profiles/step_lqr.yaml --lockstep      # virtual time, its compute from the model
    rig up profiles/step_lqr.yaml                 # real time: processes, compute measured

    nodes:
      companion: {controller: "examples.lqr_companion:LqrCompanion", ts_s: 0.03}

The protocol it implements is rig/control/protocol.py: `LqrCompanion(profile, model_file)`,
then `update(odometry, r_mps, t_s)` every Ts returning the North acceleration setpoint.
`needs_model = True` asks the rig for the identified DMDc model of this plant (the MPC's
model, `nodes.companion.mpc.{method, q}`: built from a training flight if absent).

The design, in the model's delay coordinates (x = [v, swing] history minus the means):
- a steady-state Kalman filter with an input disturbance (the rig's DelayKalman, the MPC's
  own estimator and noise settings) gives x and the acceleration bias d;
- the state is augmented with the last input, and the LQR acts on the input's change:
  z = [x; u_prev], z+ = [A x + B (u_prev + du); u_prev + du], cost
  w_v v^2 + w_sr (swing rate)^2 + w_u u^2 + w_du du^2 per tick (the MPC's four terms);
- the target for a reference r is the model's steady state with v = r and no swing; the
  disturbance estimate is cancelled at the input (offset-free, as the MPC does).
The gain is solved once at construction (a DARE on ~100 states: a few ms); a tick is one
Kalman update and one matrix-vector product, with no solver iterations (so `rig calibrate`
fits a base time only).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig.control.companion import CompanionOutput
from rig.control.mpc_companion import INPUTS, OUTPUTS, mpc_config
from rig.control.observer import DelayKalman, solve_dare
from rig.control.px4 import FcParams
from rig.messages import TrajectorySetpoint, VehicleOdometry
from rig.profile import Profile
from rig.sysid.model import LinearModel


class LqrCompanion:
    """Offset-free LQR with input-rate cost on the identified delay model (module docstring)."""

    name = "lqr"
    needs_model = True
    w_velocity = 1.0  # per tick, (m/s)^-2
    w_swing_rate = 10.0  # (rad/s)^-2
    w_input = 0.02  # (m/s^2)^-2
    w_input_rate = 10.0  # (m/s^2)^-2 per tick

    def __init__(self, profile: Profile, model_file: Path | None) -> None:
        if model_file is None:
            raise ValueError("LqrCompanion needs the identified model (needs_model = True)")
        ts = profile.nodes.companion.ts_s
        m = LinearModel.load(model_file)
        m.check_compatible(ts, OUTPUTS, INPUTS)
        A, B = np.asarray(m.A, float), np.asarray(m.B, float)
        n, ny = A.shape[0], m.ny
        self.y_mean, self.u_mean = np.asarray(m.y_mean, float), float(np.asarray(m.u_mean).ravel()[0])
        cfg = mpc_config(profile, modelled=True)  # the MPC's estimator settings
        self.kf = DelayKalman(A, B, B, ny, meas_std=np.array(cfg.meas_std),
                              proc_std=np.array(cfg.proc_std), dist_std=np.array([cfg.dist_std]))
        # augmented z = [x; u_prev], input du
        Az = np.block([[A, B], [np.zeros((1, n)), np.ones((1, 1))]])
        Bz = np.vstack([B, np.ones((1, 1))])
        c_v = np.zeros(n + 1)
        c_v[0] = 1.0
        c_sr = np.zeros(n + 1)
        c_sr[1], c_sr[3] = 1.0 / ts, -1.0 / ts  # newest swing minus the one before, per second
        c_u = np.zeros(n + 1)
        c_u[n] = 1.0
        Q = (self.w_velocity * np.outer(c_v, c_v) + self.w_swing_rate * np.outer(c_sr, c_sr)
             + self.w_input * np.outer(c_u, c_u) + 1e-9 * np.eye(n + 1))
        R = np.array([[self.w_input_rate]])
        P = solve_dare(Az, Bz, Q, R)
        self.K = np.linalg.solve(R + Bz.T @ P @ Bz, Bz.T @ P @ Az)  # (1, n+1)
        rho = float(np.max(np.abs(np.linalg.eigvals(Az - Bz @ self.K))))
        if not rho < 1.0:
            raise ValueError(f"LqrCompanion: the closed loop on the model is unstable (radius {rho:.4f})")
        # steady target for v = r, swing 0: x_s = tile([r, 0] - y_mean), u_s from the model
        self.x_unit = np.tile([1.0, 0.0], n // ny)  # per m/s of reference
        self.x_zero = np.tile(-self.y_mean, n // ny)
        I_A = np.eye(n) - A
        pinvB = np.linalg.pinv(B)
        self.u_unit = float((pinvB @ I_A @ self.x_unit)[0])
        self.u_zero = float((pinvB @ I_A @ self.x_zero)[0])
        self.u_max = FcParams().acc_hor_max
        self.alt_z = -profile.scenario.hover_alt_m
        self.u_prev = 0.0  # deviation coordinates

    def update(self, odometry: VehicleOdometry, r_mps: float, t_s: float) -> CompanionOutput:
        y = np.array([odometry.velocity[0], odometry.swing_n]) - self.y_mean
        x, d = self.kf.update(y, np.array([self.u_prev]))
        xs = self.x_zero + self.x_unit * r_mps
        us = self.u_zero + self.u_unit * r_mps - float(d[0])
        z = np.append(x - xs, self.u_prev - us)
        du = -float((self.K @ z)[0])
        u_abs = float(np.clip(self.u_prev + du + self.u_mean, -self.u_max, self.u_max))
        self.u_prev = u_abs - self.u_mean
        # PX4 wants x and y in pairs and every axis: North acceleration, East 0, altitude held
        sp = TrajectorySetpoint(position=[None, None, self.alt_z], acceleration=[u_abs, 0.0, None])
        return CompanionOutput(setpoint=sp, u=[u_abs], status="ok")
