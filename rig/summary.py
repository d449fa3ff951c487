"""The end-of-run summary (placeholder until analysis lands)."""
from __future__ import annotations
from pathlib import Path
def summarize_run(run_dir: Path, profile, result, plots: bool = True) -> int:
    from rig.record import load_recording
    rec = load_recording(run_dir)
    for t, msgs in sorted(rec.topics.items()):
        print(f"{t:24s} {len(msgs)}")
    return 0
def analyze_path(path: Path, plots: bool = False, as_json: bool = False) -> int:
    return 0
