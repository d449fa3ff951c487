"""Sweeps: a base profile and a grid of overrides; the file, its points and their rows.

A sweep file::

    name: sweep_q
    base: step_mpc.yaml                     # relative to the sweep file
    mode: realtime                          # realtime (processes, %CPU) | lockstep
    set: [duration_s=20]                    # fixed overrides for every point
    grid:                                   # every combination is one run
      nodes.companion.mpc.q: [10, 20, 30, 40, 50, 60, 70]
    figures: [cpu_vs_q, ram_vs_q]           # see FIGURES
    expect:                                 # optional: point label -> verdict (CI checks it)
      q=50: stable

Every point is flown once: a verdict is never retried. Asserted verdicts belong in lockstep
sweeps, where a rerun gives the same bytes; a real-time sweep measures compute and transport.
(Dask flies a point again only when the worker flying it died: rig/analysis/sweep_exec.py.)

The grid may also vary the base profile itself: `base: [step_pid.yaml, step_mpc.yaml]`
(paths relative to the sweep file), e.g. to overlay MPC and PID.

`rig.analysis.sweep_run.run_sweep(path)` flies it (in parallel, rig/analysis/sweep_exec.py)
into `recordings/sweeps/<name>/`: one folder per point (skipped when its summary.json exists,
so an interrupted sweep resumes), `results.csv`, `execution.csv`, the figures and `report.md`.
"""

from __future__ import annotations

import copy
import csv
import functools
import itertools
import json
import math
import secrets
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta

from rig.analysis.verdict import verdict_matches
from rig.config import check_regular_file, convert, describe, parse_yaml, read_yaml
from rig.errors import PhysicsError, ProfileError, RigError
from rig.fly import fly
from rig.models import ensure_model
from rig.profile import NAME_PATTERN, VERDICTS, apply_overrides, load_profile, profile_from_dict, safe_name
from rig.summary import analyze_recording
from rig.sysinfo import cpu_model, git_commit

FIGURES = ("cpu_vs_q", "ram_vs_q", "cpu_vs_ts", "solve_vs_q", "step_overlay", "stability_map", "study_map")


@dataclass
class SweepCfg:
    name: str
    base: Path
    mode: str = "realtime"
    set: list[str] = field(default_factory=list)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    figures: list[str] = field(default_factory=list)
    expect: dict[str, str] = field(default_factory=dict)  # point label -> verdict (CI)
    path: Path = Path(".")


MAX_POINTS = 10_000
"""Most points one sweep file may name (the grid's product)."""


class SweepFile(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """The schema of a sweep file (see the module docstring); `load_sweep` checks the rest."""

    name: Annotated[str, Meta(pattern=NAME_PATTERN, description="sweep name (names its folder)")] = ""
    base: Annotated[str, Meta(min_length=1, max_length=1024, description=(
        "profile every point starts from, relative to the sweep file"))] = ""
    mode: Literal["realtime", "lockstep"] = "realtime"
    set: Annotated[list[Annotated[str, Meta(max_length=4096)]], Meta(max_length=256)] = []
    grid: Annotated[dict[str, Annotated[list[Any], Meta(min_length=1, max_length=MAX_POINTS)]],
                    Meta(max_length=32)] = {}
    figures: list[Literal[FIGURES]] = []
    expect: dict[str, VERDICTS] = {}


def load_sweep(path: Path, grid_override: list[str] | None = None) -> SweepCfg:
    """Read and check a sweep file, and every point's profile, before anything runs;
    `grid_override` (`KEY=[v, ...]`, `rig sweep --grid`) replaces one grid axis's values, e.g.
    to fly a subset of a large study."""
    data = read_yaml(path, "sweep")
    if isinstance(data, dict) and "retries" in data:
        raise ProfileError(f"{path}: retries: not supported: a verdict is never retried (judge "
                           f"verdicts in a lockstep sweep, where a rerun gives the same result)")
    raw = convert(data, SweepFile, str(path))
    for item in grid_override or []:
        key, eq, text = item.partition("=")
        if key not in raw.grid:
            raise ProfileError(f"--grid {item}: {key or '(empty)'}: not an axis of {path.name}'s grid "
                               f"(axes: {', '.join(map(str, raw.grid)) or 'none'})")
        try:
            values = parse_yaml(text, f"--grid {key}") if eq else None
        except ProfileError:
            values = None
        if not isinstance(values, list) or not values:
            raise ProfileError(f"--grid {item}: expected KEY=[value, ...] (a non-empty YAML list)")
        raw.grid[key] = values
    grid_bases = raw.grid.get("base")
    if not raw.base and not grid_bases:
        raise ProfileError(f"{path}: base: missing (the profile every point starts from)")
    for i, b in enumerate(grid_bases or []):
        if not isinstance(b, str) or not b:
            raise ProfileError(f"{path}: grid.base[{i}]: expected a profile path, got {describe(b)}")
    base = (path.parent / (raw.base or grid_bases[0])).resolve()
    for b in [base] + [(path.parent / b).resolve() for b in grid_bases or []]:
        check_regular_file(b, "profile")
    n_points = math.prod(len(v) for v in raw.grid.values())
    if n_points > MAX_POINTS:
        raise ProfileError(f"{path}: grid: {n_points} points; a sweep has at most {MAX_POINTS}")
    cfg = SweepCfg(name=raw.name or safe_name(path.stem), base=base, mode=raw.mode, set=raw.set,
                   grid=raw.grid, figures=list(raw.figures), expect=dict(raw.expect),
                   path=path)
    labels = {label(p) for p in points(cfg)}
    for k in cfg.expect:
        if k not in labels:
            raise ProfileError(f"{path}: expect.{k}: no such point (points: {', '.join(sorted(labels))})")
    for point in points(cfg):  # validate every point's profile before running any
        try:
            point_profile(cfg, point)
        except ProfileError as exc:
            raise ProfileError(f"{path}: point {label(point)}: {exc}") from None
    return cfg


def points(cfg: SweepCfg) -> list[dict[str, Any]]:
    keys = list(cfg.grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(cfg.grid[k] for k in keys))]


def point_base(cfg: SweepCfg, point: dict[str, Any]) -> Path:
    """The profile a point starts from (the grid may vary `base`)."""
    return (cfg.path.parent / str(point["base"])).resolve() if "base" in point else cfg.base


def point_overrides(point: dict[str, Any]) -> list[str]:
    return [f"{k}={json.dumps(v)}" for k, v in point.items() if k != "base"]


def _short(k: str, v: Any) -> str:
    return f"{k.rsplit('.', 1)[-1]}={Path(str(v)).stem if k == 'base' else v}"


def label(point: dict[str, Any]) -> str:
    return ",".join(_short(k, v) for k, v in point.items()) or "base"


def _dirname(point: dict[str, Any]) -> str:
    return label(point).replace("=", "").replace(",", "_").replace("/", "-")


@dataclass
class SweepResult:
    out_dir: Path
    rows: list[dict[str, Any]]
    csv: Path
    figures: list[Path]
    report: Path
    execution: dict[str, Any] = field(default_factory=dict)  # see rig/analysis/sweep_run.py


ROW_FIELDS = ("verdict", "companion_cpu_mean", "companion_cpu_max", "companion_ram_max", "companion_rss_mb",
              "solve_p50_ms", "solve_p99_ms", "solve_max_ms", "deadline_misses", "deadline_miss_frac",
              "fallbacks", "swing_rms_deg", "swing_peak_deg", "swing_settling_s", "rise_s", "settling_s",
              "overshoot_pct", "realtime_factor", "seq_gaps")


def summary_row(s: dict[str, Any]) -> dict[str, Any]:
    comp = s.get("resources", {}).get("companion", {})
    c = s.get("compute", {})
    sw = s.get("swing") or {}
    st = s.get("step") or {}
    return {
        "verdict": s["verdict"], "companion_cpu_mean": comp.get("cpu_mean"),
        "companion_cpu_max": comp.get("cpu_max"), "companion_ram_max": comp.get("ram_max_percent"),
        "companion_rss_mb": comp.get("rss_max_mb"), "solve_p50_ms": c.get("solve_p50_ms"),
        "solve_p99_ms": c.get("solve_p99_ms"), "solve_max_ms": c.get("solve_max_ms"),
        "deadline_misses": c.get("deadline_misses"), "deadline_miss_frac": c.get("deadline_miss_frac"),
        "fallbacks": s.get("fallbacks"), "swing_rms_deg": sw.get("rms_deg"), "swing_peak_deg": sw.get("peak_deg"),
        "swing_settling_s": sw.get("settling_time_s"), "rise_s": st.get("rise_time_s"),
        "settling_s": st.get("settling_time_s"), "overshoot_pct": st.get("overshoot_pct"),
        "realtime_factor": s.get("realtime_factor"),
        "seq_gaps": sum(t.get("gaps", 0) for t in (s.get("topics") or {}).values()),
    }


@functools.lru_cache(maxsize=32)
def _base_data(path: Path, _mtime_ns: int) -> dict[str, Any]:
    load_profile(path)  # a bad base profile: load_profile's one-line error
    return read_yaml(path, "profile")


def point_profile(cfg: SweepCfg, point: dict[str, Any]) -> Any:
    """The point's resolved profile: `load_profile(base, set + point's overrides)`, with the
    base file parsed once per sweep, not once per point (a study has thousands of points).
    Resolved on the client, where the base profile's path is a path."""
    base = point_base(cfg, point)
    data = copy.deepcopy(_base_data(base, base.stat().st_mtime_ns))
    data.setdefault("name", safe_name(base.stem))
    try:
        data = apply_overrides(data, cfg.set + point_overrides(point))
    except ProfileError as exc:
        raise ProfileError(f"{base}: {exc}") from None
    return profile_from_dict(data, source=str(base))


def run_point(cfg: SweepCfg, point: dict[str, Any], run_dir: Path, say: Callable[[str], None]) -> dict[str, Any]:
    """One point: prepare the companion, run (realtime or lockstep), summarize."""
    return fly_point(point_profile(cfg, point), cfg.mode, run_dir, say)


def fly_point(prof: Any, mode: str, run_dir: Path, say: Callable[[str], None]) -> dict[str, Any]:
    """Fly one resolved profile into run_dir (rig.fly) and return its summary."""
    try:
        res = fly(prof, run_dir, mode, ns=f"sw{secrets.token_hex(4)}", say=say)  # type: ignore[arg-type]  # mode is validated by the sweep file's schema
    except PhysicsError as exc:  # a lockstep flight diverged: unstable, as a crashed sim in real time
        try:
            s = analyze_recording(run_dir, prof)
        except RigError:
            s = {}
        s.update(verdict="unstable", verdict_as_expected=False, launch={"mode": mode, "reason": str(exc)})
        s["verdict_reasons"] = [*s.get("verdict_reasons", []), f"run ended: {exc}"]
        (run_dir / "summary.json").write_text(json.dumps(s, indent=2))
        return s
    assert res.summary is not None
    return res.summary


def prepare_point(prof: Any, say: Callable[[str], None]) -> None:
    """What a point needs before it flies (the MPC's model, built if absent), done by the
    executor once per machine at a time: several workers of one machine share its models/."""
    ensure_model(prof, fly, say)


def point_dir(out: Path, point: dict[str, Any]) -> Path:
    """The point's folder under the sweep's out dir."""
    return out / _dirname(point)


def done_row(cfg: SweepCfg, out: Path, point: dict[str, Any]) -> dict[str, Any] | None:
    """A point's row if its flight is done (read from its folder), else None (to fly)."""
    want = cfg.expect.get(label(point))
    run_dir = point_dir(out, point)
    if not (run_dir / "summary.json").is_file():
        return None
    s = json.loads((run_dir / "summary.json").read_text())
    row = {"point": label(point), **point, **summary_row(s), "run_dir": run_dir.name, "attempts": 1,
           "verdict_reasons": "; ".join(s.get("verdict_reasons") or [])}
    if want:
        row["expected"] = want
        row["as_expected"] = verdict_matches(s["verdict"], want, s.get("lost", s.get("crashed", False)))
    return row


def failed_row(cfg: SweepCfg, point: dict[str, Any], error: str) -> dict[str, Any]:
    row = {"point": label(point), **point, "verdict": "failed", "attempts": 0, "verdict_reasons": error}
    if cfg.expect.get(label(point)):
        row["expected"] = cfg.expect[label(point)]
        row["as_expected"] = False
    return row


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Rows in the order given (the points' order), written whole (tmp file, then rename)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        names: list[str] = []
        for r in rows:
            names += [k for k in r if k not in names]
        w = csv.DictWriter(f, fieldnames=names, restval="")
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def markdown_table(rows: list[dict[str, Any]], cols: list[str]) -> str:
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
    return "\n".join(lines)


def write_sweep_report(cfg: SweepCfg, rows: list[dict[str, Any]], figs: list[Path], out: Path,
                       wall_s: float, execution: dict[str, Any] | None = None) -> Path:
    cols = ["point", "verdict", "companion_cpu_mean", "companion_cpu_max", "companion_ram_max",
            "solve_p50_ms", "solve_p99_ms", "deadline_misses", "fallbacks", "swing_rms_deg", "rise_s"]
    if any("expected" in r for r in rows):
        cols[2:2] = ["expected", "as_expected"]
    text = [f"# Sweep {cfg.name}", "",
            f"Base profile `{cfg.base.name}`, mode {cfg.mode}, overrides {cfg.set or 'none'}; "
            f"grid {json.dumps(cfg.grid)}"
            + ".", "",
            f"Host: {cpu_model()}; rig commit {git_commit()}; {len(rows)} points, "
            f"{sum(r['attempts'] for r in rows)} runs in {wall_s / 60:.1f} min.", "",
            markdown_table(rows, cols), ""]
    if execution:
        ex = execution
        text += ["## Execution", "",
                 f"Flown on {ex['engine']}: {ex['flown']} flights this run, {ex['done_before']} points done "
                 f"before (kept). Where each flight ran: `execution.csv`.", ""]
        if ex["reflown"]:
            text += ["Flown again on another worker (its worker was lost mid-point):", ""]
            text += [f"- {p}: started on {', then '.join(w)}" for p, w in ex["reflown"].items()] + [""]
        if ex["failed"]:
            text += ["Failed (no result; a resumed sweep flies them again; tracebacks in `<point>.failed.txt`):", ""]
            text += [f"- {p}: {e}" for p, e in ex["failed"].items()] + [""]
    for f in figs:
        text += [f"![{f.stem}]({f.name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(text))
    return path
