"""The figure of `rig margin`: the stable region in (Ts, compute time per update).

    plot_margin(res, Path("margin.png"))   # res: rig.analysis.margin.run_margin's result

Left: per Ts, the lockstep critical compute time per update (the stable region below it,
shaded), the linear prediction's delay margin (pipelined) and the deadline (= Ts), this
machine's update and the emulated Jetson's (profiles/companion_slow.yaml) marked, and the
thesis's Jetson load at q = 50 (82.8 % of 30 ms, 98.6 % of 20 ms) as reference crosses.
Right: the linear loop's stationary cost against the compute delay (Jitterbug's J / J(0)).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

THESIS_JETSON = [(20.0, 0.986 * 20.0), (30.0, 0.828 * 30.0)]  # (Ts ms, update ms) at q = 50
JETSON_SLOWDOWN = 35.0  # profiles/companion_slow.yaml: emulation.slowdown on its compute model


def _jetson_ms(ts_ms: float) -> float:
    """The emulated Jetson's modelled update (companion_slow.yaml's model, 15 OSQP iterations)."""
    del ts_ms  # the same model at every Ts (its iterations differ little)
    return JETSON_SLOWDOWN * (4.495e-04 + 15 * 1.487e-05) * 1e3


def plot_margin(res: dict[str, Any], path: Path) -> Path:
    rows = sorted(res["rows"], key=lambda r: (r["q"], r["ts_s"]))
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 5.5))
    ts = [r["ts_s"] * 1e3 for r in rows]
    crit = [r["critical_update_ms"] if r["critical_update_ms"] is not None else math.nan for r in rows]
    ax.fill_between(ts, 0, crit, color="tab:green", alpha=0.15, label="stable (lockstep)")
    ax.plot(ts, crit, "o-", color="tab:green", label="lockstep critical update")
    lin = [(r.get("linear") or {}).get("delay_margin_ms") for r in rows]
    if any(v is not None for v in lin):
        ax.plot(ts, [v if v is not None and math.isfinite(v) else math.nan for v in lin], "s--",
                color="tab:purple", label="linear delay margin (pipelined)")
    ax.plot(ts, ts, ":", color="grey", label="deadline (update = Ts)")
    at1 = [r["update_ms_at_1"] for r in rows]
    name = res.get("name", "profile")
    ax.plot(ts, [v if v is not None else math.nan for v in at1], "^", color="tab:blue", ms=8,
            label=f"{name}'s companion (x1)")
    ax.plot(ts, [_jetson_ms(t) for t in ts], "v", color="tab:red", ms=8, label="emulated Jetson (companion_slow)")
    ax.plot(*zip(*THESIS_JETSON, strict=True), "x", color="black", ms=10, mew=2,
            label="thesis Jetson, q = 50 (82.8 %, 98.6 %)")
    ax.set_xlabel("Ts (ms)")
    ax.set_ylabel("compute time per update (ms)")
    ax.set_yscale("log")
    ax.set_title(f"{name}: compute margin")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    for r in rows:
        curve = (r.get("linear") or {}).get("cost_curve") or []
        if curve:
            d, j = zip(*curve, strict=True)
            ax2.plot(d, j, label=f"Ts {r['ts_s'] * 1e3:.0f} ms, q {r['q']}")
    ax2.set_xlabel("compute delay (ms)")
    ax2.set_ylabel("J / J(0) (linear, Jitterbug)")
    ax2.set_yscale("log")
    ax2.set_title("linear loop: stationary cost against delay")
    ax2.grid(True, which="both", alpha=0.3)
    if ax2.lines:
        ax2.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
