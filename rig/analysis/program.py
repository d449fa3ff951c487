"""What a run's summary says when its companion is a program (`nodes.companion.command`).

    program_summary(profile, summary)     # in rig/summary.py: the notes, in place
    lines = format_program(summary)       # the printed summary's line

An external program has no compute model, so lockstep cannot fly it and the analyses that
need one (cause, margin) are not available for it; and it follows its own plan, not the
scenario's reference, which the step metrics compare the flight with. The summary says both
rather than pretend. rig/external.py runs such a program.
"""

from __future__ import annotations

import os

from rig.profile import Profile

NOT_AVAILABLE = "not available: external program (no compute model; lockstep cannot fly it)"
"""What the summary says for cause and margin of a run whose companion is a program."""


def program_summary(profile: Profile, summary: dict) -> None:  # type: ignore[type-arg]
    """The summary of a run whose companion is a program: what applies, what does not."""
    cmd = profile.nodes.companion.command
    if not cmd:
        return
    summary["controller"] = f"program {os.path.basename(cmd[0])}"
    summary["companion_program"] = {
        "command": list(cmd), "cause": NOT_AVAILABLE, "margin": NOT_AVAILABLE,
        "reference": ("the scenario's reference is the rig's, not the program's: the step metrics "
                      "and the tracking checks compare the flight with a reference it never saw"),
    }
    summary.setdefault("verdict_reasons", []).append(
        "companion is a program: cause and margin not available (no compute model); the tracking "
        "checks use the rig's scenario reference, which the program does not follow")


def format_program(summary: dict) -> list[str]:  # type: ignore[type-arg]
    """The summary's line for a program companion (empty otherwise)."""
    p = summary.get("companion_program")
    if not p:
        return []
    r = (summary.get("resources") or {}).get("companion") or {}
    cpu = r.get("cpu_mean")
    pct = "-" if cpu is None else f"{cpu:.1f}"
    line = (f"companion   program {' '.join(p['command'])[:80]}  %CPU mean {pct} (its process "
            f"tree)  cause/margin {p['cause']}")
    return [line]
