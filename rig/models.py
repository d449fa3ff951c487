"""Model provisioning: the MPC's model file for a profile, trained and identified if absent.

    path = ensure_model(profile, fly)         # build it if it is missing (fly: rig.fly.fly)
    stage_model(path, run_dir)                # copy it into the run (rig/fly.py does both)

A model named by the profile (`nodes.companion.mpc.model`) must exist. The default name is
derived from what the model depends on (the plant: vehicle, payload, wind, noise; and the
training profile), so a stale model is never picked up after either changes. A missing
default model is built the way the thesis did it: a PID training flight
(profiles/train_pid.yaml with this profile's plant) flown in lockstep, then identification.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rig.control.mpc_companion import check_model
from rig.control.px4 import FC_BEHAVIOUR
from rig.errors import ModelFileError
from rig.paths import MODELS, PROFILES, RECORDINGS, REPO_ROOT
from rig.profile import Profile, load_profile, to_dict
from rig.sysid.workflow import identify

TRAINING_PROFILE = PROFILES / "train_pid.yaml"
PLANT_KEYS = ("vehicle", "payload", "wind", "noise")


def plant_key(profile: Profile) -> str:
    """A short hash of what the model depends on: vehicle, payload, wind, noise."""
    d = to_dict(profile)
    key = json.dumps({k: d[k] for k in PLANT_KEYS}, sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:8]


def training_key() -> str:
    """A short hash of the training profile and the fc's behaviour (FC_BEHAVIOUR): a changed
    profile or fc means a new training flight."""
    return hashlib.sha256(TRAINING_PROFILE.read_bytes() + FC_BEHAVIOUR.encode()).hexdigest()[:6]


def model_path(profile: Profile) -> Path:
    mpc = profile.nodes.companion.mpc
    if mpc.model:
        p = Path(mpc.model)
        return p if p.is_absolute() else REPO_ROOT / p
    ms = round(profile.nodes.companion.ts_s * 1e3)
    return MODELS / f"{mpc.method}_q{mpc.q}_ts{ms}_{plant_key(profile)}{training_key()}.npz"


def needs_model(profile: Profile) -> bool:
    return profile.nodes.companion.controller == "mpc"


Fly = Callable[..., Any]
"""`rig.fly.fly`, handed in by the caller: a training flight is a flight like any other, and
this module sits below the one that flies (rig/fly.py stages models before every flight)."""


@contextmanager
def _build_lock() -> Iterator[None]:
    """One builder at a time on this machine: flights in parallel (the test suite's workers)
    that all find the training flight or the model missing wait for the first one's, instead
    of flying the same training flight into the same folder at once."""
    lock = RECORDINGS / ".model-build.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)  # released when the file closes
        yield


def training_recording(profile: Profile, fly: Fly, say: Callable[[str], None] = print) -> Path:
    """The PID training flight for this profile's plant (flown in lockstep once, then cached)."""
    with _build_lock():
        return _training_recording(profile, fly, say)


def _training_recording(profile: Profile, fly: Fly, say: Callable[[str], None]) -> Path:
    rec_dir = RECORDINGS / "training" / f"{plant_key(profile)}_{training_key()}"
    rec = rec_dir / "run.mcap"
    if not rec.exists():
        say(f"flying the training profile {TRAINING_PROFILE.name} in lockstep "
            f"(120 s of sim time, a few seconds) ...")
        d = to_dict(profile)
        train = load_profile(TRAINING_PROFILE, [f"{k}={json.dumps(d[k])}" for k in PLANT_KEYS])
        # The training flight is the PID pass-through: nothing to measure in real time, so it
        # runs in lockstep (same cores, deterministic). `rig up profiles/train_pid.yaml` flies
        # the same thing with processes.
        fly(train, rec_dir, "lockstep", analyze=False)
    return rec


def ensure_model(profile: Profile, fly: Fly, say: Callable[[str], None] = print) -> Path | None:
    """The profile's model file (None for the PID), built if it is absent."""
    if not needs_model(profile):
        return None
    path = model_path(profile)
    if profile.nodes.companion.mpc.model:
        if not path.exists():
            raise ModelFileError(f"model {path}: no such file (nodes.companion.mpc.model); "
                                 f"build it with `rig identify`")
        check_model(profile, path)
        return path
    if path.exists():  # the common case: built before, no lock needed to read it
        check_model(profile, path)
        return path
    with _build_lock():
        if path.exists():  # another process built it while this one waited
            check_model(profile, path)
            return path
        return _build_model(profile, path, fly, say)


def _build_model(profile: Profile, path: Path, fly: Fly, say: Callable[[str], None]) -> Path:
    say(f"model {path.name} not found: building it")
    rec = _training_recording(profile, fly, say)
    mpc = profile.nodes.companion.mpc
    say(f"identifying {mpc.method} q={mpc.q} at Ts={profile.nodes.companion.ts_s * 1e3:.0f} ms from {rec}")
    res = identify([rec], method=mpc.method, q=mpc.q, p=None, ts_s=profile.nodes.companion.ts_s,
                   out=path, plot=True)
    nm = res.model.fit["test"]["nmae"]
    say("model " + path.name + ": held-out NMAE " + ", ".join(f"{k} {v * 100:.1f} %" for k, v in nm.items()))
    return path


def stage_model(src: Path | None, run_dir: Path) -> Path | None:
    """Copy the model (`ensure_model`'s) into the run: `run_dir/model.npz` (None: no model)."""
    if src is None:
        return None
    dst = run_dir / "model.npz"
    dst.write_bytes(src.read_bytes())
    return dst
