"""A lost vehicle is never exit 0: under `expect: any`, a crash, lost control, a fly-away
(farther than `expect.flyaway_m` from the reference position) or non-finite state is not as
expected. The verdict's rules on synthetic traces, and one lockstep flight through `rig up`'s
exit code.
"""

from __future__ import annotations

import numpy as np
from conftest import REPO_ROOT, run_cli_in_process

from rig.analysis.trace import Trace
from rig.analysis.verdict import FLYAWAY_M, verdict, verdict_matches


def _trace(vel_n: np.ndarray | None = None, pos_e_rate: float = 0.0) -> Trace:
    """20 s at 100 Hz, a 0 -> 1 m/s step at 2 s tracked at once, hover at 2 m."""
    t = np.arange(0.0, 20.0, 0.01)
    ref = np.where(t >= 2.0, 1.0, 0.0)
    v = ref.copy() if vel_n is None else vel_n
    pos_n = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    n = t.size
    return Trace(t=t, vel_n=v, vel_ref=ref, alt=np.full(n, 2.0), tilt_deg=np.full(n, 3.0),
                 swing_n=np.zeros(n), pos_n=pos_n, pos_e=pos_e_rate * t, step_time_s=2.0,
                 step_from=0.0, step_to=1.0, expected_end_s=20.0)


def test_tracking_is_not_lost() -> None:
    v = verdict(_trace())
    assert not v.lost and verdict_matches(v.label, "any", crashed=v.lost), v.reasons


def test_flyaway_is_lost() -> None:
    v = verdict(_trace(pos_e_rate=5.0))  # 5 m/s East, velocity North on the reference
    assert v.lost and not verdict_matches(v.label, "any", crashed=v.lost)
    (r,) = [r for r in v.reasons if r.startswith("fly-away")]
    assert "first beyond 50 m at t=10.0" in r, r
    assert verdict(_trace(pos_e_rate=5.0), flyaway_m=200.0).lost is False
    assert FLYAWAY_M == 50.0


def test_lost_control_and_non_finite_are_lost() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    slow = np.where(t >= 2.0, -0.5, 0.0)  # the wrong way: 1.5 m/s error at the end
    v = verdict(_trace(vel_n=slow), flyaway_m=1e4)
    assert any(r.startswith("lost control") for r in v.reasons) and v.lost and not v.crashed
    tr = _trace()
    tr.alt[500] = np.nan
    v = verdict(tr)
    assert v.lost and any("non-finite alt" in r for r in v.reasons)


def test_flyaway_flight_exits_1_under_expect_any(tmp_path) -> None:
    """A real lockstep flight (step_pid, `expect: any`) with a bound its tracking lag passes:
    exit 1, the reason named. The bound is the only thing changed: the same flight is exit 0
    at the default (tests/test_rig_up.py flies it)."""
    res = run_cli_in_process(["up", REPO_ROOT / "profiles" / "step_pid.yaml", "--lockstep", "--quiet",
                              "--set", "duration_s=8", "--set", "expect.flyaway_m=0.2",
                              "--out", tmp_path])
    assert res.returncode == 1, (res.stdout, res.stderr)
    assert "fly-away:" in res.stdout and "(expect.flyaway_m)" in res.stdout, res.stdout
