"""The emulated slow companion in real time (`emulation.basis: model`, profiles/companion_slow.yaml).

Each update spins on this thread until it has used the profile's compute model,
slowdown x (base_s + iterations x per_iter_s), of CPU time; the solver's time limit cuts on
the modelled solve, as lockstep's does. So the emulated companion is as slow on any machine
that is faster than it. The real MPC, the real OSQP and the q = 50 model (built if absent).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.control.compute import ComputeModel
from rig.control.mpc_companion import MpcCompanion
from rig.fly import fly
from rig.messages import VehicleOdometry
from rig.models import ensure_model
from rig.profile import load_profile

REPO = Path(__file__).resolve().parents[1]


def _companion(ts_s: float) -> tuple[MpcCompanion, ComputeModel]:
    prof = load_profile(REPO / "profiles" / "companion_slow.yaml", [
        f"nodes.companion.ts_s={ts_s}", "nodes.companion.emulation.cpu_affinity=[]",
        "nodes.companion.emulation.isolate=false"])
    path = ensure_model(prof, fly, say=lambda _m: None)  # built once (lockstep training + DMDc)
    assert path is not None
    real_time = ComputeModel.from_profile(prof, lockstep=False)
    assert real_time.kind == "measured"  # real time measures; the model only sets the spin
    return MpcCompanion(prof, path, real_time), ComputeModel.emulated(prof)


def _odom(v: float) -> VehicleOdometry:
    return VehicleOdometry(position=[0.0, 0.0, -2.0], q=[1.0, 0.0, 0.0, 0.0], velocity=[v, 0.0, 0.0],
                           angular_velocity=[0.0, 0.0, 0.0], swing_n=0.01 * v, swing_e=0.0)


@pytest.mark.parametrize("ts_s", [0.02, 0.03])
def test_update_spins_to_the_model_and_misses_20_ms_only(ts_s: float) -> None:
    ctl, model = _companion(ts_s)
    try:
        for k in range(10):
            out = ctl.update(_odom(0.1 * k), 1.0, k * ts_s)
            want = model.slowdown * model.base_s + model.solve_time_s(out.iterations)
            # CPU time: the model's (the spin stops at it; the real solve is ~40x shorter), plus
            # the loop's last check and the setpoint's construction (< 1 ms); the wall clock
            # is the CPU time plus whatever preempted this thread
            assert want <= out.solve_cpu_s < want + 1e-3, (out.iterations, out.solve_cpu_s, want)
            assert out.solve_wall_s >= out.solve_cpu_s - 1e-4
            # 21-26 ms for OSQP's 10-20 iterations: never within 20 ms, within 30 ms unless the
            # solve needed 30 iterations or this thread was preempted for the difference
            if ts_s == 0.02:
                assert not out.deadline_met
            else:
                assert out.deadline_met == (out.solve_wall_s <= ts_s)
    finally:
        ctl.close()
