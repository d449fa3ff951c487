"""The study's figures from a sweep's rows (seed Figures 7.19-7.23), as PNG files.

Each figure plots what the rig measured; the thesis's Jetson Nano figures are printed in
the caption for comparison, never drawn as if they were this rig's data.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from rig.analysis.extract import trace_from_recording
from rig.record import load_recording

VERDICT_COLOR = {"stable": "tab:green", "marginal": "tab:orange", "unstable": "tab:red"}
THESIS = {
    "cpu_vs_q": "thesis (Jetson Nano, Ts 30 ms): q=50 82.8 %, q=70 98.7 % (unstable)",
    "cpu_vs_ts": "thesis (Jetson Nano, q=50): Ts 20 ms 98.6 % (unstable), 30 ms stable, 40 ms unstable",
    "ram_vs_q": "thesis: < 1 % of the companion's RAM even at q=70",
}


def _key(rows: list[dict[str, Any]], suffix: str) -> str | None:
    for k in rows[0]:
        if k.endswith(suffix) and k not in ("point",):
            return k
    return None


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    if not fig.texts:
        fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def _xy_plot(rows, xkey, ycols, ylabel, title, path, *, xscale=1.0, xlabel=None, caption="", hline=None):
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    x = np.array([float(r[xkey]) * xscale for r in rows])
    order = np.argsort(x)
    for col, style in ycols:
        y = np.array([np.nan if r.get(col) in (None, "") else float(r[col]) for r in rows])
        ax.plot(x[order], y[order], style, label=col.replace("companion_", "").replace("_", " "))
    for r, xi in zip(rows, x):
        ys = [r.get(c) for c, _ in ycols if r.get(c) not in (None, "")]
        if ys:
            ax.scatter([xi], [float(ys[0])], s=60, color=VERDICT_COLOR.get(r["verdict"], "gray"), zorder=3)
    if hline is not None:
        ax.axhline(hline[0], color="k", linestyle=":", linewidth=1, label=hline[1])
    ax.set_xlabel(xlabel or xkey)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if caption:
        text = caption + " (markers: verdict, green stable / orange marginal / red unstable)"
        fig.text(0.01, 0.005, textwrap.fill(text, 110), fontsize=7, va="bottom")
        fig.tight_layout(rect=(0, 0.06, 1, 1))
    return _save(fig, path)


def make_figures(cfg: Any, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    figs: list[Path] = []
    qk, tk = _key(rows, ".q"), _key(rows, "companion.ts_s")
    for name in cfg.figures:
        if name == "cpu_vs_q" and qk:
            figs.append(_xy_plot(rows, qk, [("companion_cpu_mean", "o-"), ("companion_cpu_max", "s--")],
                                 "%CPU of the companion (100 % = one core)", "Companion %CPU against model size q",
                                 out / "cpu_vs_q.png", xlabel="q", caption=THESIS["cpu_vs_q"]))
        elif name == "ram_vs_q" and qk:
            figs.append(_xy_plot(rows, qk, [("companion_ram_max", "o-")], "%RAM max of the companion",
                                 "Companion %RAM against model size q", out / "ram_vs_q.png", xlabel="q",
                                 caption=THESIS["ram_vs_q"]))
        elif name == "cpu_vs_ts" and tk:
            figs.append(_xy_plot(rows, tk, [("companion_cpu_mean", "o-"), ("companion_cpu_max", "s--")],
                                 "%CPU of the companion (100 % = one core)", "Companion %CPU against sample time",
                                 out / "cpu_vs_ts.png", xscale=1e3, xlabel="Ts [ms]", caption=THESIS["cpu_vs_ts"]))
        elif name == "solve_vs_q" and qk:
            figs.append(_xy_plot(rows, qk, [("solve_p50_ms", "o-"), ("solve_p99_ms", "s--"), ("solve_max_ms", "^:")],
                                 "solve time [ms]", "QP solve time against q", out / "solve_vs_q.png", xlabel="q"))
        elif name == "step_overlay":
            figs += _overlay(rows, out)
        elif name == "stability_map":
            figs.append(_stability_map(cfg, rows, out / "stability_map.png"))
        elif name == "study_map":
            figs.append(study_map(cfg, rows, out / "study_map.png"))
    return figs


def _overlay(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    from rig.analysis.plots import plot_overlay  # noqa: PLC0415 - matplotlib only when a figure is drawn

    traces = {}
    for r in rows:
        try:
            traces[r["point"]] = trace_from_recording(load_recording(out / r["run_dir"]))
        except Exception:  # noqa: BLE001 - a failed point is simply not overlaid
            continue
    return plot_overlay(traces, out, prefix="overlay_") if traces else []


def _stability_map(cfg: Any, rows: list[dict[str, Any]], path: Path) -> Path:
    keys = list(cfg.grid)
    fig = Figure(figsize=(6.5, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    kx = keys[0]
    ky = keys[1] if len(keys) > 1 else None
    for r in rows:
        x = float(r[kx]) if not isinstance(r[kx], str) else r[kx]
        y = float(r[ky]) if ky and not isinstance(r[ky], str) else (r[ky] if ky else 0.0)
        ax.scatter([x], [y], s=250, color=VERDICT_COLOR.get(r["verdict"], "gray"), marker="s")
        ax.annotate(r["verdict"][0].upper(), (x, y), ha="center", va="center", color="white", fontsize=9)
    ax.set_xlabel(kx)
    ax.set_ylabel(ky or "")
    ax.set_title("Stability map (S stable, M marginal, U unstable)")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


SEVERITY = {"stable": 0, "marginal": 1, "unstable": 2}  # a cell shows its worst verdict; else "failed" (3)


def _study_axes(cfg: Any) -> tuple[str, str | None, str | None]:
    """x (Ts if swept), y (slowdown if swept) and the panel axis (q, say) of a study's grid;
    the other axes (seed) are folded into each cell."""
    keys = [k for k in cfg.grid if k not in ("seed", "base")] or list(cfg.grid)
    x = next((k for k in keys if k.endswith("ts_s")), keys[0])
    rest = [k for k in keys if k != x]
    y = next((k for k in rest if k.endswith("slowdown")), rest[0] if rest else None)
    rest = [k for k in rest if k != y]
    return x, y, (rest[0] if rest else None)


def study_map(cfg: Any, rows: list[dict[str, Any]], path: Path) -> Path:
    """Per panel value (q): the verdict (worst over the seeds; "k/n" stable) and the mean
    deadline-miss fraction over x (Ts) and y (slowdown)."""
    kx, ky, kp = _study_axes(cfg)
    xs = list(cfg.grid[kx])
    ys = list(cfg.grid[ky]) if ky else [None]
    ps = list(cfg.grid[kp]) if kp else [None]
    fig = Figure(figsize=(max(7.0, 2.6 * len(ps) + 1.5), 2 * (0.4 * len(ys) + 1.4)), layout="constrained")
    cmap = ListedColormap([VERDICT_COLOR["stable"], VERDICT_COLOR["marginal"], VERDICT_COLOR["unstable"], "gray"])
    miss_im, miss_axes = None, []
    for j, pv in enumerate(ps):
        cells: dict[tuple[int, int], list[dict[str, Any]]] = {}
        for r in rows:
            if kp and r.get(kp) != pv:
                continue
            cells.setdefault((ys.index(r[ky]) if ky else 0, xs.index(r[kx])), []).append(r)
        sev = np.full((len(ys), len(xs)), np.nan)
        miss = np.full((len(ys), len(xs)), np.nan)
        for (iy, ix), rs in cells.items():
            sev[iy, ix] = max(SEVERITY.get(r["verdict"], 3) for r in rs)
            fr = [float(r["deadline_miss_frac"]) for r in rs if r.get("deadline_miss_frac") not in (None, "")]
            miss[iy, ix] = np.mean(fr) if fr else np.nan
        for row, (data, kind) in enumerate(((sev, "verdict"), (miss, "miss"))):
            ax = fig.add_subplot(2, len(ps), row * len(ps) + j + 1)
            if kind == "verdict":
                ax.imshow(np.ma.masked_invalid(data), cmap=cmap, vmin=-0.5, vmax=3.5, origin="lower", aspect="auto")
            else:
                miss_axes.append(ax)
                miss_im = ax.imshow(np.ma.masked_invalid(data), cmap="viridis", vmin=0.0, vmax=1.0, origin="lower",
                                    aspect="auto")
            for (iy, ix), rs in cells.items():
                text = (f"{sum(r['verdict'] == 'stable' for r in rs)}/{len(rs)}" if kind == "verdict"
                        else ("-" if np.isnan(miss[iy, ix]) else f"{miss[iy, ix]:.2f}"))
                ax.text(ix, iy, text, ha="center", va="center", fontsize=7,
                        color="white" if kind == "verdict" or miss[iy, ix] < 0.6 else "black")
            ax.set_xticks(range(len(xs)), [f"{float(v) * 1e3:g}" if kx.endswith("ts_s") else str(v) for v in xs],
                          fontsize=7)
            ax.set_yticks(range(len(ys)), [str(v) for v in ys], fontsize=7)
            if row == 1:
                ax.set_xlabel("Ts [ms]" if kx.endswith("ts_s") else kx.rsplit(".", 1)[-1], fontsize=8)
            if j == 0:
                ax.set_ylabel(f"{ky.rsplit('.', 1)[-1] if ky else ''}\n"
                              + ("verdict" if kind == "verdict" else "deadline-miss fraction"), fontsize=8)
            ax.set_title((f"{kp.rsplit('.', 1)[-1]}={pv}" if kp else "") + (" (verdict)" if kind == "verdict" else ""),
                         fontsize=8)
    n_seeds = len(cfg.grid.get("seed", [None]))
    fig.suptitle(textwrap.fill(f"{cfg.name}: verdict (worst of {n_seeds} seed(s); text: seeds stable; green "
                               f"stable, orange marginal, red unstable, gray failed) and mean deadline-miss "
                               f"fraction", 100), fontsize=9)
    if miss_im is not None:
        fig.colorbar(miss_im, ax=miss_axes, shrink=0.9, label="deadline-miss fraction")
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path
