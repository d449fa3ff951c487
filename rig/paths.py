"""Where the rig reads and writes: the one place for paths.

    from rig.paths import PROFILES, MODELS, RECORDINGS

The checkout (`REPO_ROOT`) holds what ships: profiles/, docs/, benchmarks/. What the rig
makes, the MPC's models and the recordings (training flights included), goes under
`RIG_HOME`: the checkout itself unless the environment variable `RIG_HOME` names another
folder (a read-only install, or several checkouts sharing one model cache).
"""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
PROFILES = REPO_ROOT / "profiles"
HOME = Path(os.environ.get("RIG_HOME") or REPO_ROOT).expanduser()
MODELS = HOME / "models"
RECORDINGS = HOME / "recordings"
