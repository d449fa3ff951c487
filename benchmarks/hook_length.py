"""What `rig estimate-length` reads with the cable hung from a hook below the CoM (lockstep).

    python benchmarks/hook_length.py                       # hooks 0, 2 and 5 cm, ~30 s
    python benchmarks/hook_length.py --hooks 0 0.01 0.03 --length 0.8

For each hook offset h, profiles/length_probe.yaml (a kick, then hover; 45 s of sim time) is
flown in lockstep with `payload.hook_below_m=h`, and the recording's cable-angle sensor is read
as `rig estimate-length RUN --hook-below-m h` reads it. Prints, per hook: the spectral peak,
the fixed-pivot reading g / omega^2, the free-floating formula's length (the thesis's
estimator, which assumes the cable hangs from the CoM), and the length corrected for the hook
through the fc's attitude loop (rig/sysid/length.py `length_from_frequency_hooked`), each
against the true length.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rig.fly import fly
from rig.profile import load_profile
from rig.sysid.workflow import estimate_length_from_recording


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hooks", type=float, nargs="+", default=[0.0, 0.02, 0.05], help="m below the CoM")
    ap.add_argument("--length", type=float, default=0.5, help="cable length, m")
    args = ap.parse_args()
    print(f"length_probe.yaml, cable {args.length} m, 45 s lockstep flights; estimates against the true length\n")
    print("| hook below the CoM | swing peak | fixed pivot g/w^2 | free-floating formula (thesis) "
          "| corrected for the hook |")
    print("|---|---|---|---|---|")

    def rel(x: float | None) -> str:
        return "-" if x is None else f"{x:.3f} m ({100 * (x / args.length - 1):+.1f} %)"

    with tempfile.TemporaryDirectory(prefix="rig-hook-") as tmp:
        for h in args.hooks:
            prof = load_profile(REPO / "profiles" / "length_probe.yaml",
                                [f"payload.hook_below_m={h}", f"payload.length_m={args.length}", "duration_s=45"])
            run = Path(tmp) / f"h{h}"
            fly(prof, run, "lockstep", analyze=False, compute_delay=False)
            rep = estimate_length_from_recording(run / "run.mcap", hook_below_m=h)
            e = rep.estimate
            print(f"| {100 * h:.0f} cm | {e.freq_hz:.4f} Hz | {rel(e.naive_length_m)} | {rel(e.length_m)} "
                  f"| {rel(rep.hooked_length_m)} |", flush=True)


if __name__ == "__main__":
    main()
