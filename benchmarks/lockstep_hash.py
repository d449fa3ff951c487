"""A sha256 over every message of a run.mcap, to prove a refactor left lockstep output unchanged.

    python -m rig.cli up profiles/step_pid.yaml --lockstep --no-compute-delay --no-plots --quiet --out /tmp/x
    python benchmarks/lockstep_hash.py /tmp/x/<run>/run.mcap     # or the run directory, or its parent

The hash runs over (topic, log_time, payload bytes) in file order, except what is measured
on the wall clock and so differs from run to run: `sim/clock` is skipped (realtime_factor),
and in `companion/stats` the measured solve times (solve_wall_s, solve_cpu_s, cycle_s) and
deadline_met (wall time against the budget) are removed before hashing. With
`--no-compute-delay` those measurements do not feed back into the flight, so everything
hashed is a function of the profile and the seed only.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

from mcap.reader import make_reader

SKIP_SUFFIXES = ("sim/clock",)
MEASURED = {"companion/stats": ("solve_wall_s", "solve_cpu_s", "cycle_s", "deadline_met")}


def _payload(topic: str, data: bytes) -> bytes:
    """The message bytes, with wall-clock measurements removed where a topic carries them."""
    for suffix, keys in MEASURED.items():
        if topic.endswith(suffix):
            d = json.loads(data)
            for k in keys:
                d.pop(k, None)
            return json.dumps(d, sort_keys=True).encode()
    return data


def find_mcap(path: Path) -> Path:
    """The run.mcap named by a file, a run directory, or a directory holding one run."""
    if path.is_file():
        return path
    found = sorted(path.rglob("run.mcap"))
    if len(found) != 1:
        raise SystemExit(f"{path}: expected exactly one run.mcap below it, found {len(found)}")
    return found[0]


def mcap_hash(path: Path) -> tuple[str, int]:
    """(hex sha256, number of messages hashed) over (topic, log_time, data); see the docstring."""
    h = hashlib.sha256()
    n = 0
    with path.open("rb") as f:
        for _schema, channel, msg in make_reader(f).iter_messages(log_time_order=False):
            if channel.topic.endswith(SKIP_SUFFIXES):
                continue
            h.update(channel.topic.encode())
            h.update(b"\0")
            h.update(msg.log_time.to_bytes(8, "little"))
            data = _payload(channel.topic, msg.data)
            h.update(len(data).to_bytes(8, "little"))
            h.update(data)
            n += 1
    return h.hexdigest(), n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", type=Path, help="run.mcap files or run directories")
    args = ap.parse_args(argv)
    for p in args.paths:
        if not p.exists():
            print(f"{p}: no such file or directory", file=sys.stderr)
            return 2
        f = find_mcap(p)
        digest, n = mcap_hash(f)
        print(f"{digest}  {n} messages  {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
