"""A run's cause, found by flying its lockstep twins: the layer above `fly`.

    res = fly_with_cause(profile, run_dir, "realtime")   # fly(), then the twins if not stable
    res.summary["cause"]                                   # "compute", "control design", ...

The rule (which twin, and what its verdict means) is rig/analysis/cause.py's, a pure core;
this module flies the twins it asks for, into `run_dir/twins/`, and writes `cause.json` and
the summary.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from rig.analysis.cause import Cause, Twin, cause_fields, decide, has_transport, next_twin, twin_profile
from rig.errors import PhysicsError
from rig.fly import RunResult, fly, write_summary
from rig.profile import Profile

FlyFn = Callable[[Profile, Path], dict[str, Any]]


def _fly_lockstep(profile: Profile, run_dir: Path) -> dict[str, Any]:
    try:
        res = fly(profile, run_dir, "lockstep", say=lambda _m: None)
    except PhysicsError as exc:  # the twin's flight diverged: unstable
        return {"verdict": "unstable", "verdict_reasons": [f"run ended: {exc}"]}
    assert res.summary is not None
    return res.summary


def find_cause(profile: Profile, mode: str, summary: dict[str, Any], run_dir: Path,
               fly: FlyFn = _fly_lockstep) -> Cause | None:
    """Fly the twins `next_twin` asks for into `run_dir/twins/`, decide, and write
    `run_dir/cause.json` (also for a stable run: then no twin is flown)."""
    verdict = summary.get("verdict", "")
    transport = has_transport(profile)
    flown: list[Twin] = []
    while (name := next_twin(verdict, mode, transport, flown)) is not None:
        d = run_dir / "twins" / name.replace(",", "").replace(" ", "_")
        s = fly(twin_profile(profile, name), d)
        flown.append(Twin(name, s["verdict"], tuple(s.get("verdict_reasons") or ()), str(d.relative_to(run_dir))))
    c = decide(verdict, mode, transport, flown)
    record = {**cause_fields(c), "twins": [asdict(t) for t in flown]}
    (run_dir / "cause.json").write_text(json.dumps(record, indent=2))
    return c




def add_cause(summary: dict[str, Any], profile: Profile, mode: str, run_dir: Path) -> None:
    """Find the cause of `summary`'s verdict and put it in the summary and its summary.json."""
    summary.update(cause_fields(find_cause(profile, mode, summary, run_dir)))
    write_summary(run_dir, summary)


def fly_with_cause(profile: Profile, run_dir: Path, mode: str = "realtime", *, cause: bool = True,
                   **kw: Any) -> RunResult:
    """`fly(...)`; then, with `cause`, a verdict that is not stable gets its cause from one or
    two lockstep twins. A node that failed (or was restarted) is the run's cause already, and
    a flight without its compute delay (`compute_delay=False`) is a twin itself, and a program
    companion has no compute model for lockstep to fly (its summary says so): no twin."""
    res = fly(profile, run_dir, mode, **kw)  # type: ignore[arg-type]  # mode is checked by fly's callers
    external = bool(profile.nodes.companion.command)
    if (cause and not external and res.summary is not None and kw.get("compute_delay", True)
            and not res.failed_node and not res.stopped_by_user and not res.failures
            and not any(res.restarts.values())):
        add_cause(res.summary, profile, mode, run_dir)
    return res
