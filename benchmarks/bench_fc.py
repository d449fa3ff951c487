"""The fc core's per-tick cost (not in CI): `FcCore.step` alone on a recorded input sequence.

    python benchmarks/bench_fc.py                      # profiles/step_mpc.yaml, 7 repeats
    python benchmarks/bench_fc.py --profile profiles/step_mpc.yaml --repeats 11

Flies the profile once in lockstep, recording every `FcInputs` the fc core was given (the
sim states, payload samples and the setpoints that arrived). Then replays that sequence into
a fresh `FcCore` `--repeats` times and times every call with `time.perf_counter_ns`; prints
the median and p90 over all calls (per call, so the shared machine's noise matters less
than for a whole flight) and the median per-repeat total. A replay's outputs are checked
against the recorded flight's, so a faster core that changed a bit is caught here too.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rig.cores import fc as fc_core
from rig.fly import fly
from rig.profile import load_profile


def record_inputs(profile_path: Path) -> tuple[list[fc_core.FcInputs], list[list[float]]]:
    """The fc's inputs and actuator outputs over one lockstep flight of the profile."""
    inputs: list[fc_core.FcInputs] = []
    motors: list[list[float]] = []
    step = fc_core.FcCore.step

    cores: list[fc_core.FcCore] = []

    def recording_step(self: fc_core.FcCore, inp: fc_core.FcInputs) -> fc_core.FcOutputs | None:
        if not cores or cores[-1] is not self:  # a new flight (fly may train a model first)
            cores.append(self)
            inputs.clear()
            motors.clear()
        inputs.append(fc_core.FcInputs(inp.state, inp.payload, list(inp.setpoints)))
        out = step(self, inp)
        motors.append(list(out.actuators.control) if out is not None else [])
        return out

    fc_core.FcCore.step = recording_step  # type: ignore[method-assign]  # the benchmark wraps the method to time it
    try:
        with tempfile.TemporaryDirectory() as tmp:
            fly(load_profile(profile_path), Path(tmp) / "run", "lockstep", analyze=False)
    finally:
        fc_core.FcCore.step = step  # type: ignore[method-assign]  # the benchmark wraps the method to time it
    return inputs, motors


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", type=Path, default=REPO / "profiles" / "step_mpc.yaml")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    prof = load_profile(args.profile)
    inputs, motors = record_inputs(args.profile)
    per_call: list[int] = []
    totals: list[int] = []
    clock = time.perf_counter_ns
    for _ in range(args.repeats):
        core = fc_core.FcCore(prof)
        step = core.step
        t_rep = clock()
        for i, inp in enumerate(inputs):
            t0 = clock()
            out = step(inp)
            per_call.append(clock() - t0)
            if (list(out.actuators.control) if out is not None else []) != motors[i]:
                raise SystemExit(f"replay differs from the recorded flight at fc tick {i}")
        totals.append(clock() - t_rep)
    per_call.sort()
    p90 = per_call[int(0.9 * (len(per_call) - 1))]
    print(f"{args.profile.name}: {len(inputs)} fc ticks x {args.repeats} repeats, outputs identical")
    print(f"FcCore.step: median {statistics.median(per_call) / 1e3:.1f} us, p90 {p90 / 1e3:.1f} us per tick")
    print(f"per repeat (incl. timing overhead): median {statistics.median(totals) / 1e6:.1f} ms")


if __name__ == "__main__":
    main()
