"""Soak (not in CI): fly a profile for a long time and check it does not degrade.

    python benchmarks/soak.py                       # 30 min, profiles/step_pid.yaml
    python benchmarks/soak.py --minutes 2 --profile profiles/step_mpc.yaml

Pass criteria (printed, exit 1 if any fails):
- RSS growth of every node < 5 % (median of the last 10 % of samples vs the median of the
  10 % after a 20 % warm-up);
- no drift of the companion's period: |mean period, last minute - first minute| < 1 % of Ts
  and the mean over the run within 1 % of Ts;
- zero seq gaps on every topic of the recording.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rig.record import load_recording  # noqa: E402

NODES = ("sim", "fc", "companion", "monitor", "recorder")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--profile", default="profiles/step_pid.yaml")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="soak_"))
    dur = args.minutes * 60
    cmd = [sys.executable, "-m", "rig.cli", "up", args.profile, "--set", f"duration_s={dur:g}",
           "--out", str(out), "--quiet", "--no-plots"]
    print(" ".join(cmd), flush=True)
    cp = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=dur * 2 + 120)
    run_dir = next(d for d in out.iterdir() if d.is_dir())
    if cp.returncode not in (0, 1):
        print(cp.stderr[-3000:])
        return 1
    # only what is checked: a 30 min recording holds ~12 M messages
    rec = load_recording(run_dir, topics=[*(f"monitor/{n}" for n in NODES), "companion/stats"])
    s = json.loads((run_dir / "summary.json").read_text())
    ok = True
    print(f"run {run_dir}: {s['sim_time_s']:.0f} s sim, verdict {s['verdict']}")
    print("node        RSS start MB  RSS end MB  growth %")
    for topic, msgs in sorted(rec.topics.items()):
        if not topic.startswith("monitor/") or topic == "monitor/host" or topic.endswith(("/event", "/heartbeat")):
            continue
        rss = np.array([m.rss_bytes for m in msgs], dtype=float)
        n = len(rss)
        a = np.median(rss[int(0.2 * n):int(0.3 * n)])
        b = np.median(rss[int(0.9 * n):])
        g = (b / a - 1) * 100
        ok &= g < 5.0
        print(f"  {topic.split('/', 1)[1]:10s} {a / 1e6:10.1f}  {b / 1e6:10.1f}  {g:+8.2f}{'' if g < 5 else '  FAIL'}")
    st = rec.get("companion/stats")
    ts = s["ts_s"]
    period = np.array([x.period_s for x in st][1:])
    t = np.array([x.stamp_ns for x in st][1:]) / 1e9
    first = period[t < t[0] + 60].mean()
    last = period[t > t[-1] - 60].mean()
    drift = abs(last - first) / ts * 100
    mean_err = abs(period.mean() - ts) / ts * 100
    ok &= drift < 1.0 and mean_err < 1.0
    print(f"companion period: mean {period.mean() * 1e3:.4f} ms (Ts {ts * 1e3:.0f} ms, {mean_err:.3f} %), "
          f"first minute {first * 1e3:.4f} ms, last minute {last * 1e3:.4f} ms, drift {drift:.3f} % of Ts, "
          f"p99 {np.percentile(period, 99) * 1e3:.2f} ms, overruns {st[-1].overruns}")
    gaps = {k: v["gaps"] for k, v in s["topics"].items() if v["gaps"]}
    ok &= not gaps
    print(f"seq gaps: {gaps or 'none'} over {sum(v['count'] for v in s['topics'].values())} messages")
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
