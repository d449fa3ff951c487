"""What the run summary says about the MAVLink link: `link_summary(rec) -> dict`.

    from rig.mavlink.summary import link_summary
    summary["link"] = link_summary(rec)

From the `mavlink/*` LinkStats (one a second per end: fc, gcs, companion, and each
direction of an emulated UART) and `mavlink/setpoint`. A link is *saturated* when, in at
least 2 one-second windows (or a quarter of them), the offered load was above 95 % of the
capacity (baud / 10 bytes/s) or bytes were dropped; `reasons` then says by how much, in
measured bytes/s against capacity, so a slow link never degrades silently. Without MAVLink
topics the result is `{"mode": "zenoh"}`.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from rig.messages import LinkStats, MavlinkSetpoint

SATURATED_MIN_WINDOWS = 2


def _end_name(st: LinkStats) -> str:
    return f"uart {st.url}" if st.side == "uart" else st.side


def _end(msgs: list[LinkStats]) -> dict[str, Any]:
    last = msgs[-1]
    win = [m for m in msgs if m.window_s > 0]
    offered = np.array([m.rx_bytes_per_s if m.side == "uart" else max(m.tx_bytes_per_s, m.rx_bytes_per_s)
                        for m in win]) if win else np.zeros(0)
    util = np.array([m.utilization for m in win]) if win else np.zeros(0)
    sat = sum(1 for m in win if m.saturated)
    lat = [m.latency_ms for m in win if m.latency_n > 0]
    cap = last.capacity_bytes_per_s
    out: dict[str, Any] = {
        "url": last.url,
        "windows": len(win),
        "tx_bytes": last.tx_bytes, "rx_bytes": last.rx_bytes,
        "tx_msgs": last.tx_msgs, "rx_msgs": last.rx_msgs,
        "tx_bytes_per_s_mean": float(np.mean([m.tx_bytes_per_s for m in win])) if win else None,
        "rx_bytes_per_s_mean": float(np.mean([m.rx_bytes_per_s for m in win])) if win else None,
        "tx_msgs_per_s_mean": float(np.mean([m.tx_msgs_per_s for m in win])) if win else None,
        "rx_msgs_per_s_mean": float(np.mean([m.rx_msgs_per_s for m in win])) if win else None,
        "offered_bytes_per_s_mean": float(offered.mean()) if offered.size else None,
        "offered_bytes_per_s_max": float(offered.max()) if offered.size else None,
        "capacity_bytes_per_s": cap or None,
        "baud": int(round(cap * 10)) if cap else None,
        "utilization_mean": float(util.mean()) if util.size and cap else None,
        "utilization_max": float(util.max()) if util.size and cap else None,
        "saturated_windows": sat,
        "saturated": sat >= SATURATED_MIN_WINDOWS or (len(win) > 0 and sat >= 0.25 * len(win) and sat > 0),
        "dropped_bytes": last.dropped_bytes,
        "bad_frames": last.bad_frames,
        "unknown_msgs": last.unknown_msgs,
        "ignored_msgs": last.ignored_msgs,
        "seq_gaps": last.seq_gaps,
        "refused": dict(last.refused),
        "latency_ms_p50": float(np.median(lat)) if lat else None,
        "latency_ms_max": float(np.max(lat)) if lat else None,
        "detail": last.detail,
    }
    return out


def link_summary(rec: Any) -> dict[str, Any]:
    """The link section of a run summary (JSON-ready). `rec`: rig.record.Recording."""
    groups: dict[str, list[LinkStats]] = {}
    for topic, msgs in rec.topics.items():
        if not topic.startswith("mavlink/") or topic == "mavlink/setpoint":
            continue
        for m in msgs:
            if isinstance(m, LinkStats):
                groups.setdefault(_end_name(m), []).append(m)
    if not groups:
        return {"mode": "zenoh"}
    ends = {name: _end(msgs) for name, msgs in sorted(groups.items())}
    reasons: list[str] = []
    for name, e in ends.items():
        if e["saturated"]:
            cap = e["capacity_bytes_per_s"] or 0.0
            reasons.append(
                f"link {name} saturated in {e['saturated_windows']} of {e['windows']} s: offered "
                f"{(e['offered_bytes_per_s_mean'] or 0) / 1e3:.2f} kB/s (max "
                f"{(e['offered_bytes_per_s_max'] or 0) / 1e3:.2f}) against a capacity of {cap / 1e3:.2f} kB/s "
                f"({e['baud']} baud, 10 bits a byte) = {(e['utilization_mean'] or 0) * 100:.0f} %"
                + (f"; {e['dropped_bytes']} B in {e['seq_gaps']} frames dropped" if name.startswith("uart")
                   else "")
                + (f"; latency (TIMESYNC round trip / 2) p50 {e['latency_ms_p50']:.0f} ms"
                   if e["latency_ms_p50"] is not None else ""))
    for name, e in ends.items():
        if name.startswith("uart"):
            continue
        lost = e["seq_gaps"] + e["bad_frames"]
        if lost:
            reasons.append(f"{name} end: {e['seq_gaps']} MAVLink frames lost (sequence gaps), "
                           f"{e['bad_frames']} malformed, {e['unknown_msgs']} unknown; counted and skipped")
    for name, e in ends.items():
        if e["refused"]:
            total = sum(e["refused"].values())
            top = ", ".join(f"{k} {v}" for k, v in sorted(e["refused"].items(), key=lambda kv: -kv[1])[:6])
            reasons.append(f"{name} end: {total} MAVLink frames refused and dropped (reason:sysid): {top}")
    sps = rec.topics.get("mavlink/setpoint", [])
    refused = Counter(m.reason for m in sps if isinstance(m, MavlinkSetpoint) and not m.accepted)
    masks = Counter(m.type_mask for m in sps if isinstance(m, MavlinkSetpoint))
    return {
        "mode": "mavlink",
        "transport": "uart" if any(n.startswith("uart") for n in ends) or any(
            e["capacity_bytes_per_s"] for e in ends.values()) else "udp",
        "saturated": any(e["saturated"] for e in ends.values()),
        "reasons": reasons,
        "ends": ends,
        "setpoints": {"received": len(sps), "accepted": len(sps) - sum(refused.values()),
                      "refused": dict(refused), "type_masks": {str(k): v for k, v in masks.items()}},
    }


__all__ = ["link_summary"]
