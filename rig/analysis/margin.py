"""`rig margin PROFILE`: how much slower a companion can be before the controller fails.

    res = run_margin(Path("profiles/step_mpc.yaml"), ts=[0.02, 0.03, 0.04], out=Path("out"))
    print(format_table(res))          # also out/margin.json and out/margin.png

For each Ts (and q) the companion's compute model (`nodes.companion.compute`, times the
profile's `emulation.slowdown`) is scaled by a factor f, and lockstep finds the critical f at
which the verdict leaves "stable":

1. f = 0 (instant compute: no delay, no time limit, no miss). Not stable there: the margin
   is 0 and the cause `control design`; nothing more is flown.
2. f = 1 (the profile's companion), then doubling (or halving) until the verdict changes:
   the bracket [lo, hi], lo the largest stable factor, hi the smallest one that is not.
3. bisection on log f until hi / lo <= 1 + tol (default 5 %): the critical factor is
   sqrt(lo x hi), its compute time per update the stable flight's median modelled update x
   f_crit / lo.

A rerun into the same `out` reuses the flights already there (`out/flights/<point>_f<f>/`,
as an interrupted sweep resumes); a fresh `out` flies them all. Searches of different (Ts, q)
run side by side on the sweep engine (rig/analysis/sweep_exec.py,
Dask); each is a sequence of lockstep flights whose next factor depends only on the verdicts
before it, so a rerun flies the same factors and prints the same numbers. With `criterion="dynamics"`
(`rig margin --dynamics`) a flight that is marginal for its deadline misses alone (the
verdict's 5 % rule; the deadline is `solve_time_frac x Ts`) counts as stable: the boundary
is then where the flight itself degrades (delay, skipped ticks, fallbacks). The verdict is
assumed to leave "stable" once (more compute never helps); a search that finds otherwise
says so (`monotone: false`). Beside each result: the linear prediction
(rig/analysis/linear_margin.py) of the same controller around the identified model.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from rig.analysis.linear_margin import linear_rows
from rig.analysis.sweep import fly_point, prepare_point
from rig.analysis.sweep_exec import Task, make_executor
from rig.fly import fly
from rig.models import ensure_model
from rig.profile import Profile, apply_overrides, load_profile, profile_from_dict, to_dict

F_MAX = 1024.0  # stop doubling: the profile's compute x 1024 is still stable
F_MIN = 1.0 / 1024  # stop halving: even 1/1024 of it is not stable (but instant compute is)


@dataclass
class Flight:
    f: float
    verdict: str
    reason: str
    update_p50_ms: float | None  # the modelled compute time per update (median)
    deadline_miss_frac: float | None
    fallbacks: int | None
    deadline_only: bool = False  # marginal for its deadline misses alone (the dynamics were fine)
    period_p50_ms: float | None = None  # the controller's period: above Ts, ticks are skipped


@dataclass
class Search:
    """One (Ts, q) search: `next_factor()` is the next f to fly (None: done), `tell` its
    verdict. Pure: the tests drive it with a made-up verdict."""

    tol: float = 0.05
    flights: list[Flight] = field(default_factory=list)
    criterion: str = "verdict"  # verdict: leaves "stable"; dynamics: the deadline-miss rule aside

    def ok(self, fl: Flight) -> bool:
        return fl.verdict == "stable" or (self.criterion == "dynamics" and fl.deadline_only)

    @property
    def lo(self) -> float | None:
        s = [fl.f for fl in self.flights if self.ok(fl) and fl.f > 0]
        return max(s) if s else None

    @property
    def hi(self) -> float | None:
        s = [fl.f for fl in self.flights if not self.ok(fl)]
        return min(s) if s else None

    @property
    def instant_stable(self) -> bool | None:
        zero = [fl for fl in self.flights if fl.f == 0]
        return None if not zero else self.ok(zero[0])

    def next_factor(self) -> float | None:
        if not self.flights:
            return 0.0
        if not self.instant_stable:
            return None
        lo, hi = self.lo, self.hi
        if lo is None and hi is None:
            return 1.0
        if hi is None:
            return None if lo >= F_MAX else 2.0 * lo  # type: ignore[operator]
        if lo is None:
            return None if hi <= F_MIN else hi / 2.0
        if hi / lo <= 1.0 + self.tol:
            return None
        return math.sqrt(lo * hi)

    def tell(self, fl: Flight) -> None:
        self.flights.append(fl)

    @property
    def monotone(self) -> bool:
        """No stable flight above a flight that is not stable."""
        hi = self.hi
        return hi is None or all(fl.f < hi for fl in self.flights if self.ok(fl))

    def critical(self) -> float | None:
        """The critical factor (0: fails with instant compute; inf: stable up to F_MAX)."""
        if self.instant_stable is False:
            return 0.0
        lo, hi = self.lo, self.hi
        if hi is None:
            return math.inf
        if lo is None:
            return hi  # not stable at F_MIN already: an upper bound
        return math.sqrt(lo * hi)


def factor_overrides(profile: Profile, f: float) -> list[str]:
    """`--set` overrides that scale the profile's compute model by f (0: instant)."""
    c = profile.nodes.companion.compute
    if f == 0:
        return ["nodes.companion.compute.model=fixed", "nodes.companion.compute.fixed_s=0"]
    if c.model == "fixed":
        return [f"nodes.companion.compute.fixed_s={f * c.fixed_s!r}"]
    q = "[" + ", ".join(repr(f * v) for v in c.residual_quantiles_s) + "]"
    return [f"nodes.companion.compute.base_s={f * c.base_s!r}",
            f"nodes.companion.compute.per_iter_s={f * c.per_iter_s!r}",
            f"nodes.companion.compute.residual_quantiles_s={q}"]


def scaled_profile(profile: Profile, f: float) -> Profile:
    data = apply_overrides(to_dict(profile), factor_overrides(profile, f))
    return profile_from_dict(data, source=f"{profile.name} (compute x {f:g})")


@dataclass
class Point:
    ts_s: float
    q: int
    profile: Profile
    search: Search

    @property
    def key(self) -> str:
        return f"ts{self.ts_s * 1e3:.0f}_q{self.q}"


def _flight(f: float, s: dict[str, Any]) -> Flight:
    c = s.get("compute") or {}
    reasons = s.get("verdict_reasons") or [""]
    return Flight(f=f, verdict=s["verdict"], reason=reasons[0],
                  update_p50_ms=c.get("solve_p50_ms"), deadline_miss_frac=c.get("deadline_miss_frac"),
                  fallbacks=s.get("fallbacks"), period_p50_ms=c.get("period_p50_ms"),
                  deadline_only=s["verdict"] == "marginal" and all(r.startswith("deadline missed") for r in reasons))


def search_points(points: list[Point], fly: Callable[[Profile, float, str], dict[str, Any]]) -> None:
    """Drive every point's search to its end, one flight per point at a time, the points'
    flights side by side. `fly(profile, f, name)` returns the flight's summary (tests: any
    function; run_margin: the sweep engine)."""
    pending = {i: p.search.next_factor() for i, p in enumerate(points)}
    while any(f is not None for f in pending.values()):
        for i, f in list(pending.items()):
            if f is not None:
                p = points[i]
                p.search.tell(_flight(f, fly(scaled_profile(p.profile, f), f, p.key)))
                pending[i] = p.search.next_factor()


def _search_on_engine(points: list[Point], out: Path, workers: int) -> None:
    """search_points on the sweep engine: each point's next flight is submitted as soon as
    its last one is back, so the points' searches run in parallel."""

    ex = make_executor(functools.partial(fly_point, cause=False), prepare_point, workers=workers,
                       scheduler=None, realtime=False)
    flying: dict[int, float] = {}  # point -> the factor of its flight in the air (one at a time)
    try:
        def submit(i: int) -> None:
            p = points[i]
            while (f := p.search.next_factor()) is not None:
                name = f"{p.key}_f{f:.6g}"
                done = out / "flights" / name / "summary.json"
                if not done.is_file():
                    flying[i] = f
                    ex.submit(Task(i, name, scaled_profile(p.profile, f), "lockstep"))
                    return
                p.search.tell(_flight(f, json.loads(done.read_text())))  # flown before: resume

        for i in range(len(points)):
            submit(i)
        for oc in ex.outcomes():
            if oc.error:
                raise RuntimeError(f"margin flight {oc.task.dirname}: {oc.error}\n{oc.detail}")
            s = oc.result["summary"]  # type: ignore[index]
            d = out / "flights" / oc.task.dirname
            d.mkdir(parents=True, exist_ok=True)
            (d / "summary.json").write_text(json.dumps(s, indent=2))
            points[oc.task.index].search.tell(_flight(flying.pop(oc.task.index), s))
            submit(oc.task.index)
    finally:
        ex.close()


def result_row(p: Point) -> dict[str, Any]:
    """The margin of one (Ts, q) point, as margin.json and the table say it."""
    s = p.search
    fc = s.critical()
    one = next((fl for fl in s.flights if fl.f == 1.0), None)
    lo_fl = next((fl for fl in s.flights if fl.f == s.lo), None) if s.lo else None
    hi_fl = next((fl for fl in s.flights if fl.f == s.hi), None) if s.hi else None
    crit_ms = None
    if fc is not None and math.isfinite(fc) and fc > 0 and lo_fl is not None and lo_fl.update_p50_ms:
        crit_ms = lo_fl.update_p50_ms * fc / lo_fl.f
    elif fc == 0:
        crit_ms = 0.0
    if fc == 0:
        cause, how = "control design", (s.flights[0].reason if s.flights else "")
    elif hi_fl is None:
        cause, how = "", f"stable up to compute x {F_MAX:g}"
    else:
        miss = hi_fl.deadline_miss_frac or 0.0
        if (hi_fl.period_p50_ms or 0.0) > p.ts_s * 1e3 + 0.5:
            how = f"update over Ts: ticks skipped (period {hi_fl.period_p50_ms:.0f} ms)"
        elif miss > 0:
            how = f"deadline misses {100 * miss:.0f} %, {hi_fl.fallbacks} fallbacks"
        else:
            how = "setpoint delay, no deadline miss"
        cause = "compute"
    return {"ts_s": p.ts_s, "q": p.q, "criterion": s.criterion, "critical_factor": fc,
            "slowdown": p.profile.nodes.companion.emulation.slowdown, "lo": s.lo, "hi": s.hi, "tol": s.tol,
            "critical_update_ms": crit_ms,
            "critical_load_pct": None if crit_ms is None else 100 * crit_ms / (p.ts_s * 1e3),
            "update_ms_at_1": None if one is None else one.update_p50_ms,
            "verdict_at_1": None if one is None else one.verdict,
            "cause": cause, "boundary": how, "boundary_reason": hi_fl.reason if hi_fl else "",
            "monotone": s.monotone, "flights": [asdict(fl) for fl in s.flights]}


def _points(path: Path, sets: list[str], ts: list[float], qs: list[int] | None, tol: float,
            criterion: str = "verdict") -> list[Point]:
    base = load_profile(path, sets)
    out = []
    for q in qs or [base.nodes.companion.mpc.q]:
        for t in ts:
            prof = load_profile(path, [*sets, f"nodes.companion.ts_s={t!r}", f"nodes.companion.mpc.q={q}"])
            out.append(Point(t, q, prof, Search(tol=tol, criterion=criterion)))
    return out


def run_margin(path: Path, *, ts: list[float], qs: list[int] | None = None, sets: list[str] | None = None,
               tol: float = 0.05, out: Path, workers: int = 2, linear: bool = True,
               criterion: str = "verdict", say: Callable[[str], None] = print) -> dict[str, Any]:
    """The whole `rig margin`: the searches, the linear prediction, margin.json, the figure."""

    pts = _points(path, sets or [], ts, qs, tol, criterion)
    for p in pts:  # the models first (built if absent), once each, before any flight
        ensure_model(p.profile, fly, say)
    out.mkdir(parents=True, exist_ok=True)
    _search_on_engine(pts, out, workers)
    rows = [result_row(p) for p in pts]
    if linear:

        for row, p in zip(rows, pts, strict=True):
            row["linear"] = linear_rows(p.profile)
    res = {"profile": str(path), "name": pts[0].profile.name, "set": sets or [], "tol": tol,
           "criterion": criterion, "rows": rows}
    (out / "margin.json").write_text(json.dumps(res, indent=2, default=_json))
    from rig.analysis.margin_plot import plot_margin  # noqa: PLC0415 - matplotlib only here

    res["figure"] = str(plot_margin(res, out / "margin.png"))
    return res


def _json(x: Any) -> Any:
    return None if isinstance(x, float) and not math.isfinite(x) else str(x)


def _g(x: float | None, fmt: str) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return f">{F_MAX:g}"
    return format(x, fmt)


def _lin_ms(x: float | None) -> str:
    if x is None:
        return "-"
    return "none up to 300" if math.isinf(x) else f"{x:.1f}"


def format_table(res: dict[str, Any]) -> str:
    """The plain-text table `rig margin` prints (and docs/results.md carries)."""
    head = ("| Ts ms | q | verdict at x1 | update at x1 ms | critical factor | critical update ms "
            "| % of Ts | cause at the boundary | linear delay margin ms | linear cost at x1 |")
    lines = [head, "|" + "---|" * 10]
    for r in res["rows"]:
        lin = r.get("linear") or {}
        lines.append(
            f"| {r['ts_s'] * 1e3:.0f} | {r['q']} | {r['verdict_at_1'] or '-'} | {_g(r['update_ms_at_1'], '.2f')} "
            f"| {_g(r['critical_factor'], '.3g')} | {_g(r['critical_update_ms'], '.2f')} "
            f"| {_g(r['critical_load_pct'], '.0f')} | {r['cause'] or '-'} ({r['boundary']}) "
            f"| {_lin_ms(lin.get('delay_margin_ms'))} | {_g(lin.get('cost_ratio_at_1'), '.3f')} |")
    lines.append("")
    for r in res["rows"]:
        fc = r["critical_factor"]
        if fc is None:
            continue
        ms = f"{_g(r['critical_update_ms'], '.1f')} ms per update"
        here = (f"; {_g(fc * r['slowdown'], '.3g')} times this machine's model"
                if r.get("slowdown", 1.0) != 1.0 and math.isfinite(fc) else "")
        if fc == 0:
            says = "fails even with instant compute (control design)"
        elif fc >= 1:
            says = f"tolerates a companion up to {_g(fc, '.3g')} times slower than the profile's ({ms}{here})"
        else:
            says = (f"does not fit the profile's companion: it needs one {1 / fc:.3g} times faster "
                    f"({ms}{here})")
        lines.append(f"At Ts {r['ts_s'] * 1e3:.0f} ms (q {r['q']}) this controller {says}"
                     + (" [criterion: dynamics]." if r.get("criterion") == "dynamics" else ".")
                     + ("" if r["monotone"] else " (not monotone: a stable flight above the boundary)"))
    return "\n".join(lines)
