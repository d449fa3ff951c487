"""Commands that read recordings: analyze, identify, estimate-length, compare, calibrate, hash, recover, render.

Loaded by rig/cli.py only when one of them runs, so that the parser, usage errors and the
light commands answer without importing MuJoCo, Zenoh, the solvers or matplotlib.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import yaml

from rig.analysis.extract import recorded_profile
from rig.checks import check_finite, check_writable
from rig.control.compute import fit_work_model
from rig.errors import RigError
from rig.record import load_recording, payload_hash, recover
from rig.summary import analyze_path
from rig.sysid.ulog import recording_to_ulog
from rig.sysid.workflow import (
    estimate_length_from_recording,
    identify,
    pareto,
    parse_range,
)


def cmd_analyze(args: argparse.Namespace) -> int:
    return analyze_path(args.run, plots=args.plots, as_json=args.json)


def cmd_identify(args: argparse.Namespace) -> int:
    check_finite(args.ts, "--ts", 0.0, 1.0)
    check_finite(args.test_s, "--test-s", 0.0, 86400.0)
    if args.pareto:
        qs = parse_range(args.q, "--q")
        ps = parse_range(args.p, "--p") if args.p else None
        out_dir = args.output or Path("models")
        check_writable(out_dir, "--output")

        done = [0]

        def progress(pt: object) -> None:  # pareto_search calls it with each fitted point
            done[0] += 1
            print(f"\r[{done[0]}] q={pt.q} p={pt.p} NMAE mean {pt.nmae_mean * 100:.2f} %",  # type: ignore[attr-defined]
                  end="", flush=True)

        res = pareto(args.recordings, method=args.method, qs=qs, ps=ps, ts_s=args.ts,
                     out_dir=out_dir, test_s=args.test_s, progress=progress)
        print()
        print(f"{len(res.points)} models, {len(res.front)} on the Pareto front")
        for pt in res.front:
            print(f"  q={pt.q:3d} p={pt.p:3d} states={pt.n_states:4d}  NMAE mean {pt.nmae_mean * 100:.2f} %")
        print(f"knee: q={res.knee.q} p={res.knee.p}  NMAE mean {res.knee.nmae_mean * 100:.2f} %")
        print(f"csv: {res.csv}\nplot: {res.png}")
        return 0
    q = parse_range(args.q, "--q")
    if len(q) != 1:
        raise RigError(f"--q: expected one whole number without --pareto, got {args.q!r}")
    p = int(args.p) if args.p else None
    out = args.output or Path("models") / f"{args.method}_q{q[0]}_ts{round(args.ts * 1e3)}.npz"
    check_writable(out.parent, "--output")  # the model and its plot
    res = identify(args.recordings, method=args.method, q=q[0], p=p, ts_s=args.ts, out=out,
                   test_s=args.test_s, axes=args.axes, plot=not args.no_plot,
                   ulog={"payload": args.payload, "input_topic": args.ulog_input})
    for note in res.notes:
        print(f"ULog {note}")
    m = res.model
    nm = m.fit["test"]["nmae"]
    print(f"{args.method} q={m.q} p={m.p} Ts={m.ts_s * 1e3:.0f} ms: trained on {m.fit['train_s']:.0f} s, "
          f"tested on {m.fit['test_s']:.0f} s held out (open loop, input only)")
    print("  NMAE " + "  ".join(f"{k} {v * 100:.2f} %" for k, v in nm.items()))
    if res.swing_freq_hz and res.swing_growth_per_s is not None:
        g = res.swing_growth_per_s
        print(f"  swing mode {res.swing_freq_hz:.4f} Hz, {'growing' if g > 0 else 'decaying'} at "
              f"{g:+.3f} 1/s; fit took {res.fit_time_s * 1e3:.0f} ms")
        if g > 0:
            print(f"  note: the identified swing grows (x{math.exp(g * m.fit['test_s']):.1f} over the "
                  f"{m.fit['test_s']:.0f} s test window): an open-loop prediction of it diverges, "
                  "and the plant may be self-excited (docs/thesis.md, \"The payload\")")
    print(f"model: {res.out}" + (f"\nplot: {res.plot}" if res.plot else ""))
    return 0


def cmd_estimate_length(args: argparse.Namespace) -> int:
    if args.hook_below_m is not None and not 0 <= args.hook_below_m <= 1:
        raise RigError(f"--hook-below-m: expected 0..1 m, got {args.hook_below_m:g}")
    rep = estimate_length_from_recording(args.recording, args.hook_below_m)
    e = rep.estimate
    g = 9.81
    print(f"swing frequency {e.freq_hz:.4f} Hz (omega {2 * np.pi * e.freq_hz:.3f} rad/s)")
    line = f"cable length {e.length_m:.3f} m (free-floating formula); naive g/omega^2 {e.naive_length_m:.3f} m"
    if rep.true_length_m:
        err = (e.length_m / rep.true_length_m - 1) * 100
        nerr = (e.naive_length_m / rep.true_length_m - 1) * 100
        line += f"\ntrue {rep.true_length_m:.3f} m: error {err:+.1f} % (naive {nerr:+.1f} %)"
    print(line)
    if rep.hooked_length_m is not None:
        line = f"corrected for a hook {args.hook_below_m:.3f} m below the CoM: {rep.hooked_length_m:.3f} m"
        if rep.true_length_m:
            line += f" (error {(rep.hooked_length_m / rep.true_length_m - 1) * 100:+.1f} %)"
        print(line)
    if rep.true_hook_m and args.hook_below_m is None:
        print(f"(the recording's hook is {rep.true_hook_m:.3f} m below the CoM: --hook-below-m corrects for it)")
    if rep.mode_note:
        print(rep.mode_note)
    print("convergence over window length:")
    for c in rep.convergence:
        print(f"  {c.window_s:5.0f} s  {c.length_m:.3f} m")
    del g
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    # here, not at the top: compare draws plots (matplotlib) and reads sweeps (rig.fly), ~0.45 s
    # of start-up that analyze, identify, recover and hash never need
    from rig.analysis.compare import compare  # noqa: PLC0415 - start-up cost, see above

    check_writable(args.output, "-o")
    res = compare(args.runs, args.output)
    print(res.table)
    print(f"report: {res.report}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    rec = load_recording(args.run, topics=["companion/stats"])
    prof = recorded_profile(rec)
    if rec.metadata.get("rig", {}).get("time") == "lockstep":
        raise RigError(f"{args.run}: a lockstep run: its compute times come from a model already; "
                       "calibrate from a real-time run")
    stats = [m for m in rec.get("companion/stats") if m.status != "pass-through"]
    if len(stats) < 10:
        raise RigError(f"{args.run}: {len(stats)} MPC ticks in companion/stats; need at least 10")
    slow = prof.nodes.companion.emulation.slowdown
    fit = fit_work_model(np.array([m.iterations for m in stats]), np.array([m.solve_wall_s for m in stats]),
                         slowdown=slow)
    it = np.array([m.iterations for m in stats])
    print(f"# rig calibrate {args.run}: {len(stats)} ticks, {prof.nodes.companion.mpc.formulation} "
          f"q={prof.nodes.companion.mpc.q}, solver iterations {it.min()}..{it.max()} (median "
          f"{int(np.median(it))}), measured at slowdown {slow:g} (the fit is per unit slowdown)")
    print(yaml.safe_dump({"nodes": {"companion": {"compute": fit}}}, sort_keys=False,
                         default_flow_style=None), end="")
    return 0


def cmd_hash(args: argparse.Namespace) -> int:
    for path in args.recordings:
        digest, n = payload_hash(path / "run.mcap" if path.is_dir() else path)
        print(f"{digest}  {n} messages  {path}")
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    res = recover(args.part, args.output)
    tail = " (input was truncated: the unflushed tail is lost)" if res.truncated else ""
    print(f"recovered {res.messages} messages on {res.channels} channels into {res.out_path}{tail}")
    if res.damaged:
        print(f"warning: {res.damaged}", file=sys.stderr)
    return 0


def cmd_export_ulog(args: argparse.Namespace) -> int:
    mcap = args.run / "run.mcap" if args.run.is_dir() else args.run
    out = args.output or mcap.with_suffix(".ulg")
    if not out.parent.is_dir():
        raise RigError(f"-o {out}: the folder {out.parent} does not exist")
    try:
        n = recording_to_ulog(mcap, out)
    except OSError as exc:
        raise RigError(f"-o {out}: cannot write it ({exc.strerror})") from None
    print(f"written: {out} ({n} messages: vehicle_local_position, vehicle_local_position_setpoint, "
          "debug_vect = payload swing, vehicle_status)")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from rig.viz.render import render_run  # noqa: PLC0415 - matplotlib only when asked

    if args.span <= 0:
        raise RigError(f"--span: expected a number > 0, got {args.span:g}")
    run_dir = args.run if args.run.is_dir() else args.run.parent
    target = args.out or run_dir / "plots" / "scene.png"
    check_writable(target.parent, "--out")
    out = render_run(args.run, target, t_s=args.t, span_m=args.span)
    print(f"written: {out}")
    return 0
