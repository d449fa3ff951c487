"""System identification, pure numpy: delay embedding, DMDc, HAVOKc, metrics, Pareto search,
and the white-box cable-length estimator.

    from rig.sysid import fit_dmdc, evaluate, LinearModel
    model = fit_dmdc(y_train, u_train, q=50, ts_s=0.03)     # y (N, 2) = [v_n, swing_n], u (N, 1)
    model.fit["test"] = evaluate(model, y_test, u_test)     # open-loop NMAE per output
    model.save("models/dmdc_q50.npz")

Inputs are already resampled to ts_s (the lead's recording extraction does that).
"""

from rig.sysid.dmdc import DmdcProblem, delay_form, fit_dmdc, numerical_rank
from rig.sysid.embedding import Snapshots, delay_embed, hankel, snapshots, stack_state
from rig.sysid.havokc import HavokcProblem, fit_havokc, stabilise_delay_form
from rig.sysid.length import (
    ConvergencePoint,
    LengthEstimate,
    convergence,
    double_pendulum_modes,
    estimate_length,
    free_floating_omega,
    length_from_frequency,
)
from rig.sysid.metrics import OpenLoopPrediction, evaluate, nmae, open_loop
from rig.sysid.model import FORMAT_VERSION, LinearModel, output_selector
from rig.sysid.pareto import (
    ParetoPoint,
    knee,
    pareto_front,
    pareto_search,
    plot_pareto,
    plot_prediction,
)

__all__ = [
    "FORMAT_VERSION", "ConvergencePoint", "DmdcProblem", "HavokcProblem", "LengthEstimate",
    "LinearModel", "OpenLoopPrediction", "ParetoPoint", "Snapshots", "convergence",
    "delay_embed", "delay_form", "double_pendulum_modes", "estimate_length", "evaluate",
    "fit_dmdc", "fit_havokc", "free_floating_omega", "hankel", "knee", "length_from_frequency",
    "nmae", "numerical_rank", "open_loop", "output_selector", "pareto_front", "pareto_search",
    "plot_pareto", "plot_prediction", "snapshots", "stabilise_delay_form", "stack_state",
]  # fmt: skip
