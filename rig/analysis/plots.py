"""PNG figures of one run and overlays of several (matplotlib, Agg, no display needed).

Usage::

    paths = plot_run(trace, run_dir / "plots")                   # five PNGs
    paths = plot_overlay({"MPC": tr_mpc, "PID": tr_pid}, out)    # like Figs 7.22 / 7.23

Every function writes PNG files and returns their paths. Figures are built with the
object-oriented API (`Figure` + Agg canvas), so importing this module never touches
pyplot's global state or the user's backend. A panel whose data is missing is still written,
with a "no data" note, so a run always produces the same set of files.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rig.analysis.trace import Trace

DPI = 120
FIGSIZE = (8.0, 4.5)  # inches


def plot_run(trace: Trace, out_dir: str | Path, *, prefix: str = "") -> list[Path]:
    """Velocity + reference, payload angle, acceleration setpoint, solve time vs Ts, %CPU."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        _velocity(trace, out / f"{prefix}velocity.png"),
        _swing(trace, out / f"{prefix}payload_angle.png"),
        _acc_sp(trace, out / f"{prefix}acc_setpoint.png"),
        _solve_time(trace, out / f"{prefix}solve_time.png"),
        _cpu(trace, out / f"{prefix}cpu.png"),
    ]


def plot_overlay(
    traces: Mapping[str, Trace], out_dir: str | Path, *, prefix: str = "overlay_"
) -> list[Path]:
    """Velocity and payload-angle responses of several runs on shared axes."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    fig, ax = _figure()
    ref_drawn = False
    for label, tr in traces.items():
        ax.plot(tr.t, tr.vel_n, label=label)
        if not ref_drawn and tr.t.size:
            ax.plot(tr.t, tr.vel_ref, "k--", linewidth=1.0, label="reference")
            ref_drawn = True
    _finish(ax, "Velocity step responses", "North velocity [m/s]", bool(traces))
    p_vel = _save(fig, out / f"{prefix}velocity.png")

    fig, ax = _figure()
    for label, tr in traces.items():
        ax.plot(tr.t, np.degrees(tr.swing_n), label=label)
    _finish(ax, "Payload angle responses", "payload angle [deg]", bool(traces))
    p_sw = _save(fig, out / f"{prefix}payload_angle.png")
    return [p_vel, p_sw]


# --------------------------------------------------------------------------- panels


def _velocity(tr: Trace, path: Path) -> Path:
    fig, ax = _figure()
    ax.plot(tr.t, tr.vel_n, label="velocity")
    ax.plot(tr.t, tr.vel_ref, "k--", linewidth=1.0, label="reference")
    _mark_step(ax, tr)
    _finish(ax, "North velocity", "velocity [m/s]", tr.t.size > 0)
    return _save(fig, path)


def _swing(tr: Trace, path: Path) -> Path:
    fig, ax = _figure()
    ax.plot(tr.t, np.degrees(tr.swing_n), label="swing_n")
    _mark_step(ax, tr)
    _finish(ax, "Payload angle (towards North)", "payload angle [deg]", tr.t.size > 0)
    return _save(fig, path)


def _acc_sp(tr: Trace, path: Path) -> Path:
    fig, ax = _figure()
    ax.step(tr.t_acc, tr.acc_sp_n, where="post", label="acc_sp_n")
    _mark_step(ax, tr)
    _finish(ax, "Acceleration setpoint applied", "North acceleration [m/s²]", tr.t_acc.size > 0)
    return _save(fig, path)


def _solve_time(tr: Trace, path: Path) -> Path:
    fig = Figure(figsize=(FIGSIZE[0] * 1.4, FIGSIZE[1]), dpi=DPI)
    FigureCanvasAgg(fig)
    ax_t, ax_h = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2, 1]})
    solve_ms = tr.solve_s * 1e3
    has = solve_ms.size > 0
    if has:
        if tr.t_tick.size == solve_ms.size:
            x, xlabel = tr.t_tick, "sim time [s]"
        else:
            x, xlabel = np.arange(solve_ms.size), "tick"
        ax_t.plot(x, solve_ms, ".", markersize=2, label="solve time")
        ax_h.hist(solve_ms, bins=50, label="solve time")
    else:
        xlabel = "tick"
    if tr.ts_s is not None:
        ax_t.axhline(tr.ts_s * 1e3, color="r", linestyle="--", label=f"Ts = {tr.ts_s * 1e3:g} ms")
        ax_h.axvline(tr.ts_s * 1e3, color="r", linestyle="--", label=f"Ts = {tr.ts_s * 1e3:g} ms")
    ax_t.set_xlabel(xlabel)
    ax_t.set_ylabel("solve time [ms]")
    ax_t.set_title("Solve time per tick")
    ax_h.set_xlabel("solve time [ms]")
    ax_h.set_ylabel("ticks")
    ax_h.set_title("Distribution")
    for ax in (ax_t, ax_h):
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best")
        if not has:
            _no_data(ax)
    fig.tight_layout()
    return _save(fig, path)


def _cpu(tr: Trace, path: Path) -> Path:
    fig, ax = _figure()
    timed = all(
        node in tr.resource_t and tr.resource_t[node].size == cpu.size
        for node, cpu in tr.cpu_percent.items()
    )
    for node, cpu in sorted(tr.cpu_percent.items()):
        x = tr.resource_t[node] if timed else np.arange(cpu.size)
        ax.plot(x, cpu, label=node)
    _finish(ax, "%CPU per node", "%CPU (100 = one core)", bool(tr.cpu_percent),
            xlabel="sim time [s]" if timed else "sample")
    return _save(fig, path)


# --------------------------------------------------------------------------- helpers


def _figure() -> tuple[Figure, Axes]:
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


def _mark_step(ax: Axes, tr: Trace) -> None:
    if tr.step_time_s is not None:
        ax.axvline(tr.step_time_s, color="0.6", linestyle=":", linewidth=1.0, label="step")


def _finish(ax: Axes, title: str, ylabel: str, has_data: bool, xlabel: str = "time [s]") -> None:
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best")
    if not has_data:
        _no_data(ax)


def _no_data(ax: Axes) -> None:
    ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center", color="0.5")


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, format="png")
    return path
