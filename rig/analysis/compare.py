"""`rig compare`: several runs side by side (the seed's Figures 7.22 and 7.23 and a table).

    res = compare([run_a, run_b], out_dir)    # overlay PNGs + compare.md
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig.analysis.extract import trace_from_recording
from rig.analysis.plots import plot_overlay
from rig.analysis.sweep import markdown_table, summary_row
from rig.record import load_recording
from rig.summary import summarize


@dataclass
class CompareResult:
    rows: list[dict[str, Any]]
    figures: list[Path]
    report: Path
    table: str = ""
    """Every column of `rows` as a markdown table (what `rig compare` prints)."""


def compare(runs: list[Path], out_dir: Path) -> CompareResult:
    traces, rows = {}, []
    for run in runs:
        rec = load_recording(run)
        s = summarize(rec)
        label = f"{s['profile']} ({s['controller']}, Ts {s['ts_s'] * 1e3:.0f} ms)"
        while label in traces:
            label += "'"
        traces[label] = trace_from_recording(rec)
        rows.append({"run": label, **summary_row(s)})
    out_dir.mkdir(parents=True, exist_ok=True)
    figs = plot_overlay(traces, out_dir, prefix="compare_")
    cols = ["run", "verdict", "rise_s", "overshoot_pct", "settling_s", "swing_peak_deg", "swing_rms_deg",
            "swing_settling_s", "solve_p50_ms", "solve_p99_ms", "companion_cpu_mean"]
    table = markdown_table(rows, cols)
    text = ["# Comparison", "", table, ""] + [f"![{f.stem}]({f.name})" for f in figs]
    report = out_dir / "compare.md"
    report.write_text("\n".join(text) + "\n")
    return CompareResult(rows, figs, report, markdown_table(rows, list(rows[0].keys())))
