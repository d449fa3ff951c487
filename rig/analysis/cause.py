"""Why a verdict is not stable: lockstep twins of the same flight that each remove one cause.

    c = find_cause(profile, mode, summary, run_dir)   # flies the twins, writes cause.json
    summary |= cause_fields(c)                         # cause, cause_twin, cause_twin_verdict, ...

The rule (`decide`, pure; `next_twin` says which twin to fly next, so a run costs one or two
lockstep flights, a few seconds):

- a real-time run that is not stable is flown again as its **lockstep twin** (same profile,
  same seeds, the profile's compute model as virtual time). If the twin is stable, the cause is
  `host`: what only real time has (preemption, jitter, the real transport, the solver on the
  wall clock). Otherwise the twin's own cause is the run's, found as below.
- a lockstep run (or a real-time run's failing lockstep twin) is flown again with **instant
  compute**: every update takes no time (`compute.model: fixed`, `fixed_s: 0`), so no setpoint
  delay, no solver time limit, no deadline miss, no skipped tick. Stable then: `compute`.
- if that twin fails too and the link has a modelled transport delay (MAVLink's
  `link.lockstep_latency_s`), one more twin removes it as well: stable then, `transport`.
- otherwise the flight fails with instant compute and no transport: `control design` (the
  controller, its sample time, the fc's loops, the plant).

The twin's verdict and first reason are kept beside the cause, so the reader sees what the
flight does without the removed cause.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.profile import Profile, apply_overrides, profile_from_dict, to_dict

LOCKSTEP = "lockstep"
INSTANT = "instant compute"
NO_TRANSPORT = "instant compute, no transport delay"
CAUSES = ("compute", "control design", "transport", "host")
FAILED = ("marginal", "unstable")  # verdicts that get a cause (not stable, not stopped)


@dataclass(frozen=True)
class Twin:
    """One twin flight's outcome."""

    name: str  # LOCKSTEP | INSTANT | NO_TRANSPORT
    verdict: str
    reasons: tuple[str, ...] = ()
    run_dir: str = ""


@dataclass
class Cause:
    cause: str  # one of CAUSES
    twin: Twin  # the twin that decided it
    twins: list[Twin] = field(default_factory=list)  # every twin flown, in order


def has_transport(profile: Profile) -> bool:
    """A modelled transport delay in lockstep: only the MAVLink link has one."""
    return profile.link.mode == "mavlink" and profile.link.lockstep_latency_s > 0


def twin_overrides(name: str) -> list[str]:
    """The profile overrides that make twin `name` (LOCKSTEP: none)."""
    instant = ["nodes.companion.compute.model=fixed", "nodes.companion.compute.fixed_s=0"]
    return {LOCKSTEP: [], INSTANT: instant,
            NO_TRANSPORT: [*instant, "link.lockstep_latency_s=0"]}[name]


def twin_profile(profile: Profile, name: str) -> Profile:
    """`profile` with twin `name`'s cause removed (same seeds, same everything else)."""
    data = apply_overrides(to_dict(profile), twin_overrides(name))
    return profile_from_dict(data, source=f"{profile.name} ({name} twin)")


def next_twin(verdict: str, mode: str, transport: bool, flown: list[Twin]) -> str | None:
    """The next twin to fly for a run with `verdict` in `mode`, given the twins `flown`
    so far (None: the cause is decided, or there is none to find)."""
    if verdict not in FAILED:
        return None
    order = ([LOCKSTEP] if mode == "realtime" else []) + [INSTANT] + ([NO_TRANSPORT] if transport else [])
    for i, name in enumerate(order):
        if i == len(flown):
            return name
        if flown[i].name != name:
            raise ValueError(f"twins flown out of order: {[t.name for t in flown]}")
        if flown[i].verdict == "stable":
            return None  # this twin decided it
    return None


def decide(verdict: str, mode: str, transport: bool, flown: list[Twin]) -> Cause | None:
    """The cause of a run's `verdict` from its twins (None: stable, stopped, or twins
    missing). Pure: the rule of the module docstring."""
    if verdict not in FAILED or next_twin(verdict, mode, transport, flown) is not None:
        return None
    last = flown[-1] if flown else None
    if last is None:
        return None
    if last.verdict == "stable":
        cause = {LOCKSTEP: "host", INSTANT: "compute", NO_TRANSPORT: "transport"}[last.name]
    else:
        cause = "control design"
    return Cause(cause, last, list(flown))


def cause_fields(c: Cause | None) -> dict[str, Any]:
    """The summary's (and a sweep row's) cause columns; empty strings for a stable run."""
    if c is None:
        return {"cause": "", "cause_twin": "", "cause_twin_verdict": "", "cause_twin_reason": ""}
    return {"cause": c.cause, "cause_twin": c.twin.name, "cause_twin_verdict": c.twin.verdict,
            "cause_twin_reason": c.twin.reasons[0] if c.twin.reasons else ""}


def read_cause(run_dir: Path) -> dict[str, Any]:
    """A run's cause record (cause.json), or {} when none was found for it."""
    p = run_dir / "cause.json"
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return {}


def format_cause(s: dict[str, Any]) -> str | None:
    """One summary line: the cause and the twin beside it (None: no cause)."""
    if not s.get("cause"):
        return None
    return (f"cause       {s['cause']}: the {s['cause_twin']} twin is {s['cause_twin_verdict']}"
            + (f" ({s['cause_twin_reason']})" if s.get("cause_twin_reason") else ""))
