"""Build the caches a flight reads, once, before processes start side by side.

    python -m rig.warm                              # the kernels and step_mpc's model
    python -m rig.warm profiles/companion_slow.yaml --set nodes.companion.ts_s=0.02

    from rig.warm import warm
    warm([("step_mpc.yaml", []), ("step_mpc.yaml", ["nodes.companion.ts_s=0.02"])])

Two caches: the numba kernels (rig/jit.py: compiled once per machine; several processes
compiling the same entry at once can crash numba) and the MPC's models (rig/models.py: a
training flight in lockstep and an identification per Ts and plant, built under a lock, so
processes that need the same model at once wait for one build). Warm both first, and the
processes that follow only read them. A model that is already built costs a file check.

Exit 0 when everything is built, 2 on a bad profile or `--set`, 1 when a build failed; one
line each, as every rig command.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from rig import jit
from rig.errors import ProfileError, RigError
from rig.fly import fly
from rig.models import ensure_model
from rig.paths import PROFILES
from rig.profile import load_profile

ModelSpec = tuple[str | Path, Sequence[str]]
"""A profile (a path, or a name in profiles/) and its --set overrides."""

DEFAULT_MODELS: tuple[ModelSpec, ...] = (("step_mpc.yaml", ()),)


def warm_kernels() -> None:
    """Compile (or load) every numba kernel. Importing rig.fly above imported every module
    that registers one (the fc cascade, the plant and sensor model)."""
    jit.warm()


def warm_models(specs: Iterable[ModelSpec], say: Callable[[str], None] = print) -> None:
    """Build each profile's model if it is missing (ensure_model); a PID profile needs none."""
    for path, sets in specs:
        p = Path(path)
        ensure_model(load_profile(p if p.parent != Path() or p.exists() else PROFILES / p, list(sets)), fly, say=say)


def warm(specs: Iterable[ModelSpec] = DEFAULT_MODELS, say: Callable[[str], None] = print) -> float:
    """Kernels, then models; returns the seconds it took. Raises RigError on a failure."""
    t0 = time.monotonic()
    warm_kernels()
    warm_models(specs, say)
    return time.monotonic() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rig.warm", description=__doc__.split("\n\n")[0])
    ap.add_argument("profile", nargs="?", type=Path, help="build this profile's model (default: step_mpc)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, as in rig up")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    specs = [(args.profile, args.set)] if args.profile else [(DEFAULT_MODELS[0][0], args.set)]
    say = (lambda _m: None) if args.quiet else print
    try:
        took = warm(specs, say)
    except ProfileError as exc:
        print(f"rig.warm: {exc}", file=sys.stderr)
        return 2
    except RigError as exc:
        print(f"rig.warm: {exc}", file=sys.stderr)
        return 1
    say(f"warm: kernels and models ready ({took:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
