"""The time series of one run, as plain numpy arrays (no MCAP, no Zenoh).

The lead extracts these arrays from a recording; `rig.analysis.metrics` and
`rig.analysis.verdict` only ever see a `Trace`::

    tr = Trace(t=t, vel_n=v, vel_ref=r, alt=-pos_d, tilt_deg=tilt, swing_n=theta,
               t_acc=t_acc, acc_sp_n=acc, step_time_s=5.0, step_from=0.0, step_to=1.0,
               expected_end_s=20.0)

Two clocks live here, kept apart on purpose:

* **sim time** (seconds since the sim started): `t`, `t_acc`, `t_tick`, `resource_t`.
* **wall-time quantities** (durations measured on the companion's/host's clock):
  `solve_s`, `period_s`, `latency_s`, `topic_duration_s`.

Group shapes: N samples of the vehicle state (`t`, `vel_n`, `vel_ref`, `alt`, `tilt_deg`,
`swing_n`), M samples of the acceleration setpoint (`t_acc`, `acc_sp_n`), K controller ticks
(`solve_s`, `deadline_met`, optional `t_tick`). Everything compute-side may be empty.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rig.errors import RigError


def _empty_f() -> np.ndarray:
    return np.zeros(0, dtype=float)


def _empty_b() -> np.ndarray:
    return np.zeros(0, dtype=bool)


@dataclass
class Trace:
    """One run. Arrays are 1-D float (bool for `deadline_met`); see the module docstring."""

    # --- vehicle state, N samples, sim time ---
    t: np.ndarray
    """(N,) s, sim time, increasing."""
    vel_n: np.ndarray
    """(N,) m/s, North velocity (NED)."""
    vel_ref: np.ndarray
    """(N,) m/s, reference North velocity."""
    alt: np.ndarray
    """(N,) m, altitude above ground, positive up (= -pos_d relative to the ground)."""
    tilt_deg: np.ndarray
    """(N,) deg, angle between body z and world z."""
    swing_n: np.ndarray
    """(N,) rad, payload swing angle towards North (conventions.md)."""
    pos_n: np.ndarray = field(default_factory=_empty_f)
    """(N,) m, North position (NED), or empty (no fly-away check)."""
    pos_e: np.ndarray = field(default_factory=_empty_f)
    """(N,) m, East position (NED), or empty."""
    # --- acceleration setpoint, M samples, sim time ---
    t_acc: np.ndarray = field(default_factory=_empty_f)
    """(M,) s, sim time of each applied acceleration setpoint."""
    acc_sp_n: np.ndarray = field(default_factory=_empty_f)
    """(M,) m/s^2, North acceleration setpoint applied."""
    # --- the step of the experiment ---
    step_time_s: float | None = None
    """s, sim time of the reference step (None: no step / unknown)."""
    step_from: float | None = None
    """m/s, reference before the step."""
    step_to: float | None = None
    """m/s, reference after the step."""
    expected_end_s: float | None = None
    """s, sim time at which the run was meant to end (None: unknown; no end check)."""
    # --- compute side, K controller ticks, wall time ---
    solve_s: np.ndarray = field(default_factory=_empty_f)
    """(K,) s, wall time of each solve."""
    deadline_met: np.ndarray = field(default_factory=_empty_b)
    """(K,) bool, whether each tick finished within its deadline."""
    period_s: np.ndarray = field(default_factory=_empty_f)
    """(K,) or (K-1,) s, wall time between successive ticks."""
    t_tick: np.ndarray = field(default_factory=_empty_f)
    """(K,) s, sim time of each tick (optional, for plotting solve time against time)."""
    fallbacks: int = 0
    """Number of ticks on which the controller fell back (solver failure/timeout)."""
    ts_s: float | None = None
    """s, the controller's nominal sample time Ts."""
    # --- resources, per node ---
    cpu_percent: dict[str, np.ndarray] = field(default_factory=dict)
    """node -> (R,) %CPU samples (100 = one core)."""
    ram_percent: dict[str, np.ndarray] = field(default_factory=dict)
    """node -> (R,) %RAM samples of the host's total memory."""
    rss_bytes: dict[str, np.ndarray] = field(default_factory=dict)
    """node -> (R,) bytes, resident set size samples."""
    resource_t: dict[str, np.ndarray] = field(default_factory=dict)
    """node -> (R,) s, sim time of the resource samples (optional, for plots)."""
    # --- per topic ---
    seq: dict[str, np.ndarray] = field(default_factory=dict)
    """topic -> (P,) int, sequence numbers in receive order."""
    latency_s: dict[str, np.ndarray] = field(default_factory=dict)
    """topic -> (P,) s, receive wall time minus `sent_ns` wall time."""
    topic_duration_s: dict[str, float] = field(default_factory=dict)
    """topic -> s, duration over which the topic was recorded (for its rate)."""

    def __post_init__(self) -> None:
        n_group = ("t", "vel_n", "vel_ref", "alt", "tilt_deg", "swing_n")
        for name in n_group + ("pos_n", "pos_e", "t_acc", "acc_sp_n", "solve_s", "period_s", "t_tick"):
            setattr(self, name, _as_1d(name, getattr(self, name), float))
        self.deadline_met = _as_1d("deadline_met", self.deadline_met, bool)
        n = self.t.shape[0]
        for name in n_group[1:]:
            _check_len(name, getattr(self, name), n, "t")
        for name in ("pos_n", "pos_e"):
            if getattr(self, name).size:
                _check_len(name, getattr(self, name), n, "t")
        _check_len("acc_sp_n", self.acc_sp_n, self.t_acc.shape[0], "t_acc")
        if self.deadline_met.size and self.solve_s.size:
            _check_len("deadline_met", self.deadline_met, self.solve_s.shape[0], "solve_s")
        if self.t_tick.size:
            _check_len("t_tick", self.t_tick, self.solve_s.shape[0], "solve_s")
        for dname in ("cpu_percent", "ram_percent", "rss_bytes", "resource_t", "latency_s"):
            d = getattr(self, dname)
            setattr(self, dname, {k: _as_1d(f"{dname}[{k!r}]", v, float) for k, v in d.items()})
        self.seq = {k: _as_1d(f"seq[{k!r}]", v, np.int64) for k, v in self.seq.items()}

    @property
    def duration_s(self) -> float:
        """s, sim time covered by the state samples (0 for an empty trace)."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0


def _as_1d(name: str, value: object, dtype: type) -> np.ndarray:
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim != 1:
        raise RigError(f"Trace.{name}: expected a 1-D array, got shape {arr.shape}")
    return arr


def _check_len(name: str, arr: np.ndarray, n: int, ref: str) -> None:
    if arr.shape[0] != n:
        raise RigError(
            f"Trace.{name}: expected {n} samples (same as {ref}), got {arr.shape[0]}"
        )
