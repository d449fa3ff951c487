"""Soak (not in CI): fly a profile for a long time and check it does not degrade.

    python benchmarks/soak.py                       # 30 min, the MPC (profiles/step_mpc.yaml)
    python benchmarks/soak.py --minutes 2 --profile profiles/step_pid.yaml

Pass criteria (printed, exit 1 if any fails):
- RSS growth of every node < 5 % (median of the last 10 % of samples vs the median of the
  10 % after a 20 % warm-up); for the recorder net of the MCAP chunk index, which the format
  makes the writer hold until it writes the summary at close (one record per 1 s chunk,
  ~2.8 KB each: ~10 MB an hour), printed beside it with the raw growth;
- no drift of the companion's period: |mean period, last minute - first minute| < 1 % of Ts.
  Printed beside it: the mean period (skipped ticks after overruns raise it) and the overruns
  of a bare Ticker at Ts run in its own process for the whole soak (the machine's floor);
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

from mcap.reader import make_reader

from rig.profile import load_profile
from rig.record import load_recording

NODES = ("sim", "fc", "companion", "monitor", "recorder")

FLOOR = """
import json, sys
from rig.clock import Ticker
ts, dur = float(sys.argv[1]), float(sys.argv[2])
t = Ticker(ts)
n = int(dur / ts)
for _ in range(n):
    t.wait()
print(json.dumps({"ticks": n, "overruns": t.overruns, "skipped": t.skipped}))
"""


def _deep_size(obj: object) -> int:
    """Bytes a small record holds in memory (the object, its dicts, lists and numbers)."""
    if isinstance(obj, dict):
        return sys.getsizeof(obj) + sum(_deep_size(k) + _deep_size(v) for k, v in obj.items())
    if isinstance(obj, (list, tuple)):
        return sys.getsizeof(obj) + sum(_deep_size(v) for v in obj)
    if hasattr(obj, "__dict__"):
        return sys.getsizeof(obj) + _deep_size(vars(obj))
    return sys.getsizeof(obj)


def chunk_index_bytes(path: Path) -> tuple[int, int]:
    """(chunks, bytes): the MCAP writer holds one ChunkIndex per chunk in memory until it
    writes the summary at close; this is that list's size for this recording."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    cis = summary.chunk_indexes if summary else []
    return len(cis), sum(_deep_size(ci) for ci in cis)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--profile", default="profiles/step_mpc.yaml")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="soak_"))
    dur = args.minutes * 60
    cmd = [sys.executable, "-m", "rig.cli", "up", args.profile, "--set", f"duration_s={dur:g}",
           "--out", str(out), "--quiet", "--no-plots"]
    print(" ".join(cmd), flush=True)
    ts = load_profile(REPO / args.profile).nodes.companion.ts_s
    # The machine's floor, side by side: a bare Ticker at the companion's Ts in its own process
    floor = subprocess.Popen([sys.executable, "-c", FLOOR, str(ts), str(dur)], cwd=REPO,
                             stdout=subprocess.PIPE, text=True)
    cp = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=dur * 2 + 120)
    floor_out = json.loads(floor.communicate(timeout=dur + 60)[0])
    run_dir = next(d for d in out.iterdir() if d.is_dir())
    if cp.returncode not in (0, 1):
        print(cp.stderr[-3000:])
        return 1
    # only what is checked: a 30 min recording holds ~12 M messages
    rec = load_recording(run_dir, topics=[*(f"monitor/{n}" for n in NODES), "companion/stats"])
    s = json.loads((run_dir / "summary.json").read_text())
    ok = True
    print(f"run {run_dir}: {s['sim_time_s']:.0f} s sim, verdict {s['verdict']}")
    n_chunks, index_bytes = chunk_index_bytes(run_dir / "run.mcap")
    print("node        RSS start MB  RSS end MB  growth %   RSS at 0, 10, .. 90 % of the run (MB)")
    for topic, msgs in sorted(rec.topics.items()):
        if not topic.startswith("monitor/") or topic == "monitor/host" or topic.endswith(("/event", "/heartbeat")):
            continue
        name = topic.split("/", 1)[1]
        rss = np.array([m.rss_bytes for m in msgs], dtype=float)
        n = len(rss)
        a = np.median(rss[int(0.2 * n):int(0.3 * n)])
        b = np.median(rss[int(0.9 * n):])
        g = (b / a - 1) * 100
        series = " ".join(f"{np.median(rss[int(f * n):int((f + 0.1) * n)]) / 1e6:.1f}" for f in np.arange(0, 1, 0.1))
        held = ""
        if name == "recorder":
            # the MCAP chunk index grows with the run by the format's design: one record per
            # chunk (one chunk a second), held until the summary is written at close
            index_growth = index_bytes * 0.7  # the part written after the 20-30 % baseline
            g = ((b - index_growth) / a - 1) * 100
            held = (f"  (net of the MCAP chunk index: {n_chunks} chunks, {index_bytes / 1e6:.1f} MB "
                    f"held for the summary; raw growth {(b / a - 1) * 100:+.2f} %)")
        ok &= g < 5.0
        print(f"  {name:10s} {a / 1e6:10.1f}  {b / 1e6:10.1f}  {g:+8.2f}{'' if g < 5 else '  FAIL'}   "
              f"{series}{held}")
    st = rec.get("companion/stats")
    ts = s["ts_s"]
    period = np.array([x.period_s for x in st][1:])
    t = np.array([x.stamp_ns for x in st][1:]) / 1e9
    first = period[t < t[0] + 60].mean()
    last = period[t > t[-1] - 60].mean()
    drift = abs(last - first) / ts * 100
    mean_err = abs(period.mean() - ts) / ts * 100
    ok &= drift < 1.0
    print(f"companion period: first minute {first * 1e3:.4f} ms, last minute {last * 1e3:.4f} ms, "
          f"drift {drift:.3f} % of Ts (limit 1 %); mean {period.mean() * 1e3:.4f} ms "
          f"({mean_err:.3f} % over Ts: skipped ticks), p99 {np.percentile(period, 99) * 1e3:.2f} ms")
    print(f"overruns (a tick woken > Ts late; the ticker skips the missed deadline): companion "
          f"{st[-1].overruns} of {len(st)} ticks ({100 * st[-1].overruns / len(st):.2f} %); "
          f"machine floor, a bare Ticker at Ts in its own process: {floor_out['overruns']} of "
          f"{floor_out['ticks']} ({100 * floor_out['overruns'] / floor_out['ticks']:.2f} %)")
    gaps = {k: v["gaps"] for k, v in s["topics"].items() if v["gaps"]}
    ok &= not gaps
    print(f"seq gaps: {gaps or 'none'} over {sum(v['count'] for v in s['topics'].values())} messages")
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
