"""Pure metrics of what a run cost and how its messages arrived, on numpy arrays: controller
timing, per-node resources, per-topic delivery. Every function returns a dataclass.

Usage::

    cm = compute_metrics(tr.solve_s, tr.deadline_met, tr.period_s, tr.ts_s)
    rm = resource_metrics(tr.cpu_percent, tr.ram_percent, tr.rss_bytes)
    tm = topic_metrics(tr.seq, tr.latency_s, tr.topic_duration_s)

The control quality of a run (step response, payload swing) is in rig/analysis/metrics.py.
Percentiles use numpy's default (linear interpolation between order statistics).
Quantities that cannot be computed (empty input) are `None`, never NaN.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------- compute


@dataclass
class ComputeMetrics:
    """Controller timing (wall time), in ms. None where the input was empty."""

    solve_p50_ms: float | None
    solve_p99_ms: float | None
    solve_max_ms: float | None
    deadline_misses: int
    """Ticks whose deadline was not met."""
    deadline_miss_frac: float | None
    """deadline_misses / number of ticks."""
    period_p50_ms: float | None
    period_p99_ms: float | None
    jitter_p99_ms: float | None
    """p99 of |period - Ts|; None without periods or Ts."""
    n_ticks: int


def compute_metrics(
    solve_s: np.ndarray,
    deadline_met: np.ndarray,
    period_s: np.ndarray,
    ts_s: float | None,
) -> ComputeMetrics:
    """Percentiles of solve time and tick period, deadline misses and period jitter."""
    solve = np.asarray(solve_s, dtype=float)
    met = np.asarray(deadline_met, dtype=bool)
    period = np.asarray(period_s, dtype=float)
    misses = int(np.count_nonzero(~met))
    jitter = None
    if period.size and ts_s is not None:
        jitter = _pct_ms(np.abs(period - ts_s), 99)
    return ComputeMetrics(
        solve_p50_ms=_pct_ms(solve, 50),
        solve_p99_ms=_pct_ms(solve, 99),
        solve_max_ms=float(np.max(solve)) * 1e3 if solve.size else None,
        deadline_misses=misses,
        deadline_miss_frac=misses / met.size if met.size else None,
        period_p50_ms=_pct_ms(period, 50),
        period_p99_ms=_pct_ms(period, 99),
        jitter_p99_ms=jitter,
        n_ticks=int(max(solve.size, met.size)),
    )


def _pct_ms(x: np.ndarray, q: float) -> float | None:
    return float(np.percentile(x, q)) * 1e3 if x.size else None


# --------------------------------------------------------------------------- resources


@dataclass
class ResourceMetrics:
    """Resource use of one node. None where that quantity was not sampled."""

    cpu_mean: float | None
    """%CPU mean (100 = one core)."""
    cpu_max: float | None
    """%CPU max."""
    ram_max_percent: float | None
    """%RAM max, of the host's total memory."""
    rss_max_mb: float | None
    """MB (1e6 bytes), max resident set size."""


def resource_metrics(
    cpu_percent: Mapping[str, np.ndarray],
    ram_percent: Mapping[str, np.ndarray],
    rss: Mapping[str, np.ndarray],
) -> dict[str, ResourceMetrics]:
    """Per-node %CPU mean/max, %RAM max and RSS max, over the union of nodes given."""
    nodes = sorted(set(cpu_percent) | set(ram_percent) | set(rss))
    out: dict[str, ResourceMetrics] = {}
    for node in nodes:
        cpu = _arr(cpu_percent.get(node))
        ram = _arr(ram_percent.get(node))
        mem = _arr(rss.get(node))
        out[node] = ResourceMetrics(
            cpu_mean=float(np.mean(cpu)) if cpu.size else None,
            cpu_max=float(np.max(cpu)) if cpu.size else None,
            ram_max_percent=float(np.max(ram)) if ram.size else None,
            rss_max_mb=float(np.max(mem)) / 1e6 if mem.size else None,
        )
    return out


# --------------------------------------------------------------------------- topics


@dataclass
class TopicMetrics:
    """Delivery of one topic."""

    count: int
    """Messages received."""
    rate_hz: float | None
    """count / duration; None without a duration > 0."""
    gaps: int
    """Missing sequence numbers: sum of (diff - 1) over successive diffs > 1."""
    resets: int
    """Times the sequence went backwards (diff < 0), e.g. a publisher restart."""
    duplicates: int
    """Repeated sequence numbers (diff == 0)."""
    loss_frac: float | None
    """gaps / (count + gaps); None with no messages."""
    latency_p50_ms: float | None
    latency_p99_ms: float | None


def topic_metrics(
    seq: Mapping[str, np.ndarray],
    latency_s: Mapping[str, np.ndarray],
    duration_s: Mapping[str, float],
) -> dict[str, TopicMetrics]:
    """Per-topic count, rate, sequence gaps/resets/duplicates, loss and latency percentiles."""
    topics = sorted(set(seq) | set(latency_s))
    out: dict[str, TopicMetrics] = {}
    for topic in topics:
        s = np.asarray(seq.get(topic, np.zeros(0)), dtype=np.int64)
        lat = _arr(latency_s.get(topic))
        count = int(s.size) if topic in seq else int(lat.size)
        d = np.diff(s)
        gaps = int(np.sum(d[d > 1] - 1))
        dur = duration_s.get(topic)
        out[topic] = TopicMetrics(
            count=count,
            rate_hz=count / dur if dur else None,
            gaps=gaps,
            resets=int(np.count_nonzero(d < 0)),
            duplicates=int(np.count_nonzero(d == 0)),
            loss_frac=gaps / (count + gaps) if count + gaps else None,
            latency_p50_ms=_pct_ms(lat, 50),
            latency_p99_ms=_pct_ms(lat, 99),
        )
    return out


# --------------------------------------------------------------------------- helpers


def _arr(x: np.ndarray | None) -> np.ndarray:
    return np.zeros(0) if x is None else np.asarray(x, dtype=float)
