"""Low-pass filters of the fc's loops.

``lp_alpha``: the blend factor of a first-order low-pass (the velocity-derivative filter,
MPC_VELD_LP, and the rate loop's D-term filter).
"""

from __future__ import annotations

import math


def lp_alpha(dt: float, cutoff_hz: float) -> float:
    """First-order low-pass blend factor for a step dt; 1.0 (no filtering) if cutoff <= 0."""
    if cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


__all__ = ["lp_alpha"]
