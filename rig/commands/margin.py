"""`rig margin PROFILE`: the critical compute slowdown per Ts (rig/analysis/margin.py)."""

from __future__ import annotations

import argparse
import math
import os

from rig.analysis.margin import format_table, run_margin
from rig.errors import RigError
from rig.paths import REPO_ROOT
from rig.profile import load_profile


def _floats(text: str, flag: str, lo: float, hi: float) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise RigError(f"{flag} {text}: expected comma-separated numbers") from None
    if not vals or not all(math.isfinite(v) and lo <= v <= hi for v in vals):
        raise RigError(f"{flag} {text}: expected numbers in [{lo:g}, {hi:g}]")
    return vals


def cmd_margin(args: argparse.Namespace) -> int:
    ts = _floats(args.ts, "--ts", 0.005, 1.0)
    qf = _floats(args.q, "--q", 2, 200) if args.q else None
    if qf and any(q != int(q) for q in qf):
        raise RigError(f"--q {args.q}: expected whole numbers")
    qs = [int(q) for q in qf] if qf else None
    if not (0.001 <= args.tol <= 1.0):
        raise RigError(f"--tol {args.tol}: expected a number in [0.001, 1]")
    if args.workers is not None and args.workers < 1:
        raise RigError(f"--workers: expected 1 or more, got {args.workers}")
    prof = load_profile(args.profile, args.set)  # a bad profile: one line, nothing flown
    for t in ts:
        load_profile(args.profile, [*args.set, f"nodes.companion.ts_s={t!r}"])
    if prof.nodes.companion.command:
        raise RigError(f"{args.profile}: nodes.companion.command: rig margin flies lockstep, and an "
                       "external program has no compute model to scale")
    mpc = prof.nodes.companion.controller == "mpc"
    if not mpc and not args.no_linear:  # the linear prediction is the unconstrained MPC's
        print(f"linear prediction: not for controller {prof.nodes.companion.controller!r} "
              "(it is the unconstrained MPC's); the lockstep margin only", flush=True)
    out = args.out or REPO_ROOT / "recordings" / "margin" / prof.name
    res = run_margin(args.profile, ts=ts, qs=qs, sets=args.set, tol=args.tol, out=out,
                     workers=args.workers or len(os.sched_getaffinity(0)), linear=mpc and not args.no_linear,
                     criterion="dynamics" if args.dynamics else "verdict",
                     say=lambda m: print(m, flush=True))
    print(format_table(res))
    print(f"margin: {out / 'margin.json'}\nfigure: {res['figure']}")
    return 0
