"""The compiled kernels give the bits their own Python source gives (`py_func`, what
NUMBA_DISABLE_JIT=1 runs): no fused multiply-add, no reordered sums. Lockstep's hashes rest
on this (the flights themselves: `rig hash` before and after, docs/results.md)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from rig import jit, paths
from rig.physics import VEHICLES, Payload, Plant, SensorNoise
from rig.physics.kernels import STATE_LEN, extract_state, noisy_state


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.tobytes() == b.tobytes()


@pytest.mark.parametrize("flags", range(16))
def test_extract_state_compiled_equals_python(flags: int) -> None:
    rng = np.random.default_rng(flags)
    for _ in range(300):
        q = rng.standard_normal(4)
        args = (rng.standard_normal(3), q / np.linalg.norm(q), rng.standard_normal(3), rng.standard_normal(3),
                rng.standard_normal(3), rng.standard_normal(3) - (0, 0, 1), rng.standard_normal(3),
                rng.standard_normal(6), rng.standard_normal(6), rng.uniform(0, 5, 4), flags)
        a, b = np.empty(STATE_LEN), np.empty(STATE_LEN)
        extract_state(*args, a)
        extract_state.py_func(*args, b)
        assert _same_bits(a, b)


def test_noisy_state_compiled_equals_python() -> None:
    rng = np.random.default_rng(3)
    layouts = [np.arange(7) * 3, np.array([-1, -1, 0, -1, -1, -1, -1]), np.array([0, 3, -1, 6, 9, 12, 14])]
    for at in layouts:
        at = at.astype(np.int64)
        for scale in (1e-14, 1e-3, 1.0):  # 1e-14: the small-angle branch of the attitude noise
            for _ in range(300):
                x, std, z = rng.standard_normal(STATE_LEN), rng.uniform(0, scale, 21), rng.standard_normal(21)
                a, b = np.empty(STATE_LEN), np.empty(STATE_LEN)
                noisy_state(x, std, z, at, a)
                noisy_state.py_func(x, std, z, at, b)
                assert _same_bits(a, b)


@pytest.mark.parametrize("kind,hook", [("none", 0.0), ("single", 0.0), ("single", 0.1), ("double", 0.0)])
def test_plant_state_through_the_kernel(kind: str, hook: float) -> None:
    """Plant.state() on every payload kind: the compiled call and its Python agree, and the
    sensor model on it leaves time, thrust and payload positions alone and copies."""
    plant = Plant(VEHICLES["honeybee"], Payload(kind, hook_below_m=hook))
    plant.reset(**({"swing_n_rad": 0.2, "swing_e_rad": -0.1} if kind != "none" else {}))
    plant.step([plant.hover_cmd * 1.1, plant.hover_cmd, plant.hover_cmd, plant.hover_cmd * 0.9], n=50)
    s = plant.state()
    x = s.flat()
    ref = np.empty(STATE_LEN)
    extract_state.py_func(plant._frame_pos, plant._frame_quat, plant._lin_vel, plant._lin_acc, plant._ang_vel,
                          plant._mass1_pos, plant._link1_origin, plant._vel6, plant._frame_vel6, plant._thrust,
                          plant._state_flags, ref)
    assert _same_bits(x, ref)
    assert (s.payload2_pos_ned is not None) == (kind == "double")
    noisy = SensorNoise(pos_m=0.01, vel_mps=0.02, att_rad=0.002, rate_radps=0.01, swing_rad=0.005, seed=7).apply(s)
    assert noisy.t_ns == s.t_ns and _same_bits(noisy.motor_thrust_n, s.motor_thrust_n)
    assert _same_bits(noisy.payload_pos_ned, s.payload_pos_ned) and not np.shares_memory(noisy.flat(), x)
    assert abs(np.linalg.norm(noisy.quat) - 1.0) < 1e-12 and noisy.quat[0] >= 0


def test_warm_finds_every_kernel_module() -> None:
    assert jit.warm() >= 0.0  # loads (or compiles) every kernel of KERNEL_MODULES
    # every kernel Python calls has a compiled signature after warm(), so none compiles in a
    # real-time loop. A kernel called only by other kernels compiles inside its caller and
    # records no signature of its own: those are the ones no rig module calls from Python.
    python_calls = set()
    for path in (paths.REPO_ROOT / "rig").rglob("*.py"):
        if path.name != "kernels.py":
            python_calls |= set(re.findall(r"\b(?:k|kernels)\.(\w+)\(", path.read_text()))
    cold = [k.py_func.__qualname__ for k in jit._KERNELS if not k.signatures]
    assert not set(cold) & python_calls, sorted(set(cold) & python_calls)
