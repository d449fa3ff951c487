"""`run_sweep`: fly a sweep's points on an executor (rig/analysis/sweep_exec.py), keeping every
finished one, then its figures and report.

Each point's folder is written as soon as its flight comes back, and results.csv is
rewritten then, in the points' order (never the order they finished in), so an interrupted
sweep keeps every finished point and resumes from its folders. A parallel sweep's
results.csv is the serial one's. Where each flight ran goes to the point's execution.json
and the sweep's execution.csv: the worker, and every worker it was started on (more than
one when a worker died mid-point and Dask flew it again elsewhere).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rig.analysis.study_figures import make_figures
from rig.analysis.sweep import (
    SweepCfg,
    SweepResult,
    done_row,
    failed_row,
    fly_point,
    label,
    load_sweep,
    point_dir,
    point_profile,
    points,
    prepare_point,
    write_csv,
    write_sweep_report,
)
from rig.analysis.sweep_exec import LOCAL, Task, make_executor, unpack
from rig.analysis.sweep_progress import SweepProgress
from rig.paths import RECORDINGS


def run_sweep(path: Path, *, out_root: Path | None = None, say: Callable[[str], None] = print,
              workers: int | None = None, scheduler: str | None = None, grid: list[str] | None = None,
              live: bool = False, quiet: bool = False) -> SweepResult:
    """Fly every point not done before (`fly_points`), then the figures and the report."""
    cfg = load_sweep(path, grid)
    out = (out_root or RECORDINGS / "sweeps") / cfg.name
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    rows, execution = fly_points(cfg, out, workers=workers, scheduler=scheduler, live=live, quiet=quiet, say=say)
    figs = make_figures(cfg, rows, out)
    report = write_sweep_report(cfg, rows, figs, out, time.monotonic() - t0, execution)
    if not quiet:
        say(f"results: {out / 'results.csv'}\nreport: {report}")
    return SweepResult(out, rows, out / "results.csv", figs, report, execution)


def default_workers() -> int:
    """Every core this process may use."""
    return len(os.sched_getaffinity(0))


def fly_points(cfg: SweepCfg, out: Path, *, workers: int | None, scheduler: str | None, live: bool,
               quiet: bool, say: Callable[[str], None]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    pts = points(cfg)
    n = len(pts)
    rows: dict[int, dict[str, Any]] = {}
    flown: list[int] = []
    failed: dict[str, str] = {}
    skipped = 0
    progress = SweepProgress(n, live=live, quiet=quiet, say=say)
    executor = make_executor(fly_point, prepare_point, workers=workers or default_workers(), scheduler=scheduler,
                             realtime=cfg.mode == "realtime")

    def on_start(msg: dict[str, Any], starts: list[str]) -> None:
        i = msg["index"]
        where = "" if msg["worker"] == LOCAL else f" on {msg['worker']}"
        progress.started(i, f"{i + 1}/{n} {label(pts[i])}: running{where}")
        if len(starts) > 1:
            progress.reflight(f"{label(pts[i])}: its worker {starts[-2]} was lost mid-point; "
                              f"flying it again on {starts[-1]}")

    def submit(i: int) -> None:
        executor.submit(Task(i, point_dir(out, pts[i]).name, point_profile(cfg, pts[i]), cfg.mode))

    def publish() -> None:
        write_csv(out / "results.csv", [rows[i] for i in sorted(rows)])

    executor.on_start = on_start
    progress.log(f"{n} points ({cfg.mode}) on {executor.description}")
    for note in executor.notes:
        progress.say(note)
    try:
        with progress:
            for i, point in enumerate(pts):
                row = done_row(cfg, out, point)
                if row is not None:
                    rows[i] = row
                    skipped += 1
                    progress.finished(i, f"{i + 1}/{n} {label(point)}: done before, skipped", skipped=True)
                else:
                    submit(i)
            publish()
            for oc in executor.outcomes():
                i = oc.task.index
                point = pts[i]
                run_dir = point_dir(out, point)
                failure = out / (run_dir.name + ".failed.txt")
                if oc.error:
                    failure.write_text(oc.detail or oc.error)
                    failed[label(point)] = oc.error
                    rows[i] = failed_row(cfg, point, oc.error)
                    progress.finished(i, f"{label(point)}: FAILED: {oc.error} (traceback: {failure.name})", failed=True)
                    publish()
                    continue
                res = oc.result or {}
                failure.unlink(missing_ok=True)  # flown now: the failure of an earlier run is gone
                unpack(res, run_dir, {k: res[k] for k in ("index", "worker", "host", "pid", "wall_s")}
                       | {"starts": [res["worker"]]})
                flown.append(i)
                for line in res.get("log", []):
                    progress.log(f"    {label(point)}: {line}")
                s = res["summary"]
                row = done_row(cfg, out, point)
                where = "" if res["worker"] == LOCAL else f" ({res['worker']}, {res['wall_s']:.1f} s)"
                assert row is not None  # flown: its summary is there now
                rows[i] = row
                progress.finished(i, f"    {label(point)} -> {s['verdict']}{where}")
                publish()
            _record_starts(executor.starts(), out, pts, flown)
    finally:
        executor.close()
    execution = _execution(out, pts, rows, failed, executor.description, len(flown), skipped)
    return [rows[i] for i in sorted(rows)], execution


def _record_starts(starts: dict[int, list[str]], out: Path, pts: list[dict[str, Any]], flown: list[int]) -> None:
    """Every worker each flight started on, from the scheduler's event log, into execution.json."""
    for i in flown:
        if not starts.get(i):
            continue
        path = point_dir(out, pts[i]) / "execution.json"
        rec = json.loads(path.read_text())
        if rec["starts"] != starts[i]:
            rec["starts"] = starts[i]
            path.write_text(json.dumps(rec, indent=2))


def _execution(out: Path, pts: list[dict[str, Any]], rows: dict[int, dict[str, Any]], failed: dict[str, str],
               engine: str, flown: int, skipped: int) -> dict[str, Any]:
    """execution.csv (one row per point, its flight) and what the report says about it."""
    table, reflown = [], {}
    for i in sorted(rows):
        path = point_dir(out, pts[i]) / "execution.json"
        rec = json.loads(path.read_text()) if path.is_file() else {}
        if len(rec.get("starts", [])) > 1:
            reflown[label(pts[i])] = rec["starts"]
        table.append({"index": i, "point": label(pts[i]), "worker": rec.get("worker", ""),
                      "host": rec.get("host", ""), "pid": rec.get("pid", ""),
                      "wall_s": round(rec["wall_s"], 3) if "wall_s" in rec else "",
                      "starts": len(rec.get("starts", [])), "workers": " ".join(rec.get("starts", []))})
    write_csv(out / "execution.csv", table)
    return {"engine": engine, "flown": flown, "done_before": skipped,
            "failed": failed, "reflown": reflown}
