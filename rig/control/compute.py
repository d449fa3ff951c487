"""The companion's compute as a model: how long one controller update takes.

    model = ComputeModel.from_profile(profile)        # nodes.companion.compute
    t_s = model.update_time_s(iterations, measured_s)  # one controller update, s

Three kinds (`nodes.companion.compute.model`):
- `measured`: the update's measured wall time (what real time does; machine-dependent).
- `work`: `slowdown x (base_s + iterations x per_iter_s) + residual`, the residual drawn from
  a seeded empirical distribution (`residual_quantiles_s`, inverse-CDF sampling). It depends
  on the work done and the seed, not on the machine that runs it: lockstep's default, so a
  lockstep verdict is the same every time and everywhere. `rig calibrate RUN` fits it.
- `fixed`: `slowdown x fixed_s` every update.

The solver's time limit acts on the modelled time (see `limit_s`): a modelled solve longer
than the limit is cut there and the controller falls back to its shifted plan, as a real
solver that runs out of time does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig.profile import ComputeCfg, Profile


@dataclass
class ComputeModel:
    kind: str  # measured | work | fixed
    base_s: float = 0.0
    per_iter_s: float = 0.0
    fixed_s: float = 0.0
    slowdown: float = 1.0
    residual_quantiles_s: tuple[float, ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    @classmethod
    def from_profile(cls, profile: Profile, *, lockstep: bool) -> ComputeModel:
        """The profile's model in lockstep (`auto`: `work`). In real time the compute is real:
        always `measured`, with the profile's emulation (slowdown, affinity, quota) doing the
        slowing; the model there is what `rig calibrate` fits from such a run."""
        c: ComputeCfg = profile.nodes.companion.compute
        if not lockstep:
            kind = "measured"
        else:
            kind = c.model if c.model != "auto" else "work"
        return cls(kind=kind, base_s=c.base_s, per_iter_s=c.per_iter_s, fixed_s=c.fixed_s,
                   slowdown=profile.nodes.companion.emulation.slowdown,
                   residual_quantiles_s=tuple(c.residual_quantiles_s), seed=profile.seed + 7)

    @classmethod
    def emulated(cls, profile: Profile) -> ComputeModel:
        """The real-time companion's speed under `emulation.basis: model`: the profile's work
        model (base_s, per_iter_s) times the slowdown, without the residual (real time has
        its own jitter)."""
        c: ComputeCfg = profile.nodes.companion.compute
        return cls(kind="work", base_s=c.base_s, per_iter_s=c.per_iter_s,
                   slowdown=profile.nodes.companion.emulation.slowdown, seed=profile.seed + 7)

    @property
    def modelled(self) -> bool:
        return self.kind != "measured"

    def solve_time_s(self, iterations: int) -> float:
        """Modelled time of the solver's iterations alone (what its time limit cuts)."""
        return self.slowdown * iterations * self.per_iter_s if self.kind == "work" else 0.0

    def update_time_s(self, iterations: int, measured_s: float, solve_s: float | None = None) -> float:
        """Modelled time of one whole controller update (the measured one for `measured`).

        `solve_s`: the solver's part if a time limit cut it (default `solve_time_s`)."""
        if self.kind == "measured":
            return measured_s
        if self.kind == "fixed":
            return self.slowdown * self.fixed_s
        solve = self.solve_time_s(iterations) if solve_s is None else solve_s
        return max(0.0, self.slowdown * self.base_s + solve + self._residual())

    def _residual(self) -> float:
        q = self.residual_quantiles_s
        if not q:
            return 0.0
        u = float(self._rng.random())
        return self.slowdown * float(np.interp(u, np.linspace(0.0, 1.0, len(q)), q))


def fit_work_model(iterations: np.ndarray, update_s: np.ndarray, slowdown: float = 1.0,
                   n_quantiles: int = 11) -> dict[str, object]:
    """Least-squares `update = slowdown x (base + iterations x per_iter)` and the residuals'
    quantiles (of update / slowdown), as the profile fragment `nodes.companion.compute`."""
    it = np.asarray(iterations, dtype=float)
    y = np.asarray(update_s, dtype=float) / slowdown
    ok = np.isfinite(it) & np.isfinite(y)
    it, y = it[ok], y[ok]
    if len(y) < 10:
        raise ValueError(f"need at least 10 controller ticks to fit, got {len(y)}")
    if np.ptp(it) > 0:
        # a low quantile regression would be more robust; the median line is close enough
        # when most ticks are quiet: fit on the ticks below the 90th percentile of residual
        A = np.column_stack([np.ones_like(it), it])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        r = y - A @ coef
        keep = r <= np.percentile(r, 90)
        coef, *_ = np.linalg.lstsq(A[keep], y[keep], rcond=None)
        base, per_iter = float(coef[0]), float(coef[1])
    else:
        base, per_iter = float(np.median(y)), 0.0
    if per_iter < 0:
        base, per_iter = float(np.median(y)), 0.0
    base = max(0.0, base)
    r = y - (base + it * per_iter)
    qs = np.quantile(r, np.linspace(0.0, 1.0, n_quantiles))
    return {"model": "work", "base_s": _sig(base), "per_iter_s": _sig(per_iter),
            "residual_quantiles_s": [_sig(float(v)) for v in qs]}


def _sig(x: float, digits: int = 4) -> float:
    """Round to `digits` significant figures (a readable profile fragment)."""
    if x == 0 or not math.isfinite(x):
        return 0.0
    return float(f"{x:.{digits}g}")
