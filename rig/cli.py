"""`rig`: the command line.

    rig up PROFILE [--set a.b=c ...]     run a whole rig (sim, fc, companion, monitor, recorder)
    rig analyze RUN_DIR|RUN.mcap         metrics, verdict, summary.json, plots
    rig recover RUN.mcap.part            make a killed recorder's file valid again
    rig profile validate FILE | schema   check a profile / print its JSON Schema
    rig params VEHICLE                   the vehicle's fc parameters by PX4 name

Exit codes (every command; `rig up` uses them all):
    0    done: the run finished its duration and its verdict is as the profile expects
         (`expect: any` accepts any verdict of a flight that stayed in the air)
    1    finished, but the verdict is not as expected -- a crash is always this (or 3)
    2    bad input or usage: one line `error: <file or flag>: <key>: ...`, no traceback,
         nothing started and nothing written (no run folder)
    3    a node failed: it died, did not come up, or stalled (no progress for its watchdog
         limit, rig/watchdog.py), whatever `expect` says; or the physics failed
    130  stopped by the user with SIGINT (Ctrl-C); 143 with SIGTERM: a clean stop -- every
         node stopped, the recording finished, a summary that says "stopped by the user"
         and no verdict
User mistakes print one line (`error: ...`), never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from rig import bench, fuzz
from rig.analysis.compare import compare
from rig.analysis.extract import recorded_profile
from rig.analysis.sweep import markdown_table
from rig.analysis.sweep_run import run_sweep
from rig.bus import Bus, check_endpoints, free_port, make_config, open_router
from rig.control.compute import fit_work_model
from rig.control.px4.airframe import airframe_text, vehicle_params
from rig.checks import check_endpoint_syntax, check_finite, check_ns, check_out, check_up_flags
from rig.errors import RigError
from rig.fly import fly, new_run_dir
from rig.launch import ALL_NODES, VIEWER, LaunchOptions
from rig.physics import VEHICLES, Payload
from rig.profile import Profile, load_profile, profile_schema, to_dict
from rig.record import load_recording, payload_hash, recover
from rig.replay import load_schedule, replay_bus, replay_foxglove, replay_open_loop
from rig.results import SECTIONS, write_results
from rig.summary import EXIT_VERDICT, analyze_path, format_summary
from rig.sysid.workflow import (
    estimate_length_from_recording,
    identify,
    pareto,
    parse_range,
)
from rig.viz.live import check_port

REPO_ROOT = Path(__file__).resolve().parent.parent
EXIT_USAGE = 2


class Stopped(BaseException):
    """SIGTERM outside launch() (which handles it itself): stop, exit 143."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="rig", description="hitl-rig: HITL rig for a quadrotor with a suspended payload")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    up = sub.add_parser("up", help="run a profile: start every node, record, analyze")
    up.add_argument("profile", type=Path)
    up.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a profile value, e.g. nodes.companion.ts_s=0.03")
    up.add_argument("--out", type=Path, default=REPO_ROOT / "recordings", help="recordings folder")
    grp = up.add_mutually_exclusive_group()
    grp.add_argument("--only", action="append", default=[], metavar="NODE",
                     help="start only these nodes (multi-host)")
    grp.add_argument("--except", dest="except_", action="append", default=[], metavar="NODE",
                     help="start all nodes but these (multi-host)")
    up.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                    help="router endpoint to listen on (non-loopback needs this flag)")
    up.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                    help="connect to another host's router instead of hosting one")
    up.add_argument("--ns", default="", help="run namespace (default: a fresh id)")
    up.add_argument("--host-tag", default="", help="multi-host: tag this host's monitor "
                    "(monitor_<tag>/...) so two hosts' monitors do not collide")
    up.add_argument("--quiet", action="store_true", help="no live progress")
    up.add_argument("--plots", action="store_true", help="write the PNG plots (rig analyze --plots "
                    "draws them later from the recording)")
    up.add_argument("--no-plots", action="store_true", help="the default (kept for old scripts)")
    up.add_argument("--lockstep", action="store_true",
                    help="one process on sim time: faster than real time, deterministic (no %%CPU)")
    up.add_argument("--no-compute-delay", action="store_true",
                    help="lockstep: do not apply the solve time as actuation delay")
    up.add_argument("--foxglove", action="store_true",
                    help="serve the run live to Foxglove on 127.0.0.1 (profile foxglove.enabled)")
    up.add_argument("--foxglove-port", type=int, default=None, metavar="N",
                    help="live view port (profile foxglove.port, default 8765; 0: a free port)")

    an = sub.add_parser("analyze", help="metrics and verdict of a recording")
    an.add_argument("run", type=Path)
    an.add_argument("--plots", action="store_true", help="write PNG plots next to the recording")
    an.add_argument("--json", action="store_true", help="print summary.json instead of the table")

    idf = sub.add_parser("identify", help="DMDc / HAVOKc model from recordings (or --pareto)")
    idf.add_argument("recordings", type=Path, nargs="+")
    idf.add_argument("--method", choices=["dmdc", "havokc"], default="dmdc")
    idf.add_argument("--q", default="50", help="delay-embedding depth (with --pareto: start:stop:step)")
    idf.add_argument("--p", default="", help="SVD rank (default: full); with --pareto a list or range")
    idf.add_argument("--ts", type=float, default=0.03, help="model sample time, s")
    idf.add_argument("--test-s", type=float, default=50.0, help="held-out window at the end, s")
    idf.add_argument("--axes", choices=["n", "ne"], default="n", help="n: North only; ne: two-axis")
    idf.add_argument("-o", "--output", type=Path, default=None, help="model file (.npz)")
    idf.add_argument("--pareto", action="store_true", help="grid search over q and p")
    idf.add_argument("--no-plot", action="store_true")

    el = sub.add_parser("estimate-length", help="cable length from the swing frequency (FFT)")
    el.add_argument("recording", type=Path)
    el.add_argument("--hook-below-m", type=float, default=None, metavar="H",
                    help="also correct for a hook H m below the vehicle's CoM (the attitude "
                         "loop's compliance: rig/sysid/length.py)")

    sw = sub.add_parser("sweep", help="run a grid of profiles; results.csv, figures, report")
    sw.add_argument("sweep", type=Path)
    sw.add_argument("--out", type=Path, default=None, help="sweeps folder (default recordings/sweeps)")
    sw.add_argument("--workers", type=int, default=None,
                    help="lockstep points in parallel on this many local worker processes (default: every core; "
                         "1: one after another in this process)")
    sw.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                    help="run the points on this Dask cluster's workers instead (README, \"Sweeps on a cluster\")")
    sw.add_argument("--grid", action="append", default=[], metavar="KEY=[V,...]",
                    help="replace one grid axis's values (e.g. fly a subset of a study)")
    sw.add_argument("--quiet", action="store_true", help="no progress, only the outcome")

    cp = sub.add_parser("compare", help="overlay runs and tabulate their metrics")
    cp.add_argument("runs", type=Path, nargs="+")
    cp.add_argument("-o", "--output", type=Path, default=Path("recordings/compare"))

    rp = sub.add_parser("replay", help="republish a recording over Zenoh, or feed it to a controller")
    rp.add_argument("recording", type=Path)
    rp.add_argument("--speed", type=float, default=1.0)
    rp.add_argument("--topics", default="", help="comma-separated topics (default: all)")
    rp.add_argument("--loop", action="store_true")
    rp.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                    help="publish into this router (default: host one on a free loopback port)")
    rp.add_argument("--ns", default="replay", help="namespace to publish under (rig/<ns>/...)")
    rp.add_argument("--open-loop", type=Path, default=None, metavar="PROFILE",
                    help="instead: feed the recorded odometry to this profile's companion controller")
    rp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    rp.add_argument("--foxglove", action="store_true",
                    help="instead: stream it to Foxglove (WebSocket on 127.0.0.1) at its recorded timing")
    rp.add_argument("--foxglove-port", type=int, default=8765, metavar="N",
                    help="--foxglove: port (0: a free port)")

    bn = sub.add_parser("bench", help="benchmarks: rig | lockstep | replay | mpc | sysid | viewer")
    bn.add_argument("what", choices=["rig", "lockstep", "replay", "mpc", "sysid", "viewer"])
    bn.add_argument("--duration", type=float, default=None,
                    help="rig / viewer: seconds of real time per run (default 60 / 30)")
    bn.add_argument("--quick", action="store_true", help="mpc: fewer q values and ticks")
    bn.add_argument("--out", type=Path, default=REPO_ROOT / "recordings" / "bench")

    fz = sub.add_parser("fuzz", help="publish bad messages into a running rig (robustness test)",
                        add_help=False)
    fz.add_argument("fuzz_args", nargs=argparse.REMAINDER)

    ca = sub.add_parser("calibrate", help="fit the companion's compute model from a real-time run")
    ca.add_argument("run", type=Path, help="a real-time run (folder or run.mcap) with companion/stats")

    rs = sub.add_parser("results", help="run the benchmarks and sweeps; write docs/results.md")
    rs.add_argument("--only", nargs="+", default=None, metavar="SECTION",
                    help=f"re-run only these sections ({', '.join(s.name for s in SECTIONS)})")

    hs = sub.add_parser("hash", help="sha256 over a recording's messages (lockstep: bit-identical)")
    hs.add_argument("recordings", type=Path, nargs="+")

    rn = sub.add_parser("render", help="draw a recording's 3D scene (what Foxglove shows) to a PNG")
    rn.add_argument("run", type=Path, help="run directory or run.mcap")
    rn.add_argument("--out", type=Path, default=None, help="PNG (default: <run>/plots/scene.png)")
    rn.add_argument("--t", type=float, default=None, metavar="SECONDS",
                    help="time after the first scene message (default: the peak payload swing)")
    rn.add_argument("--span", type=float, default=1.6, help="edge of the drawn cube, m")

    rc = sub.add_parser("recover", help="turn a killed recorder's run.mcap.part into a valid MCAP")
    rc.add_argument("part", type=Path)
    rc.add_argument("-o", "--output", type=Path, default=None)

    pa = sub.add_parser("params", help="a vehicle's fc parameters by PX4 name (airframe-file style)")
    pa.add_argument("vehicle")
    pa.add_argument("--profile", type=Path, default=None, help="take payload and fc settings from this profile")
    pa.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")

    pr = sub.add_parser("profile", help="validate a profile or print its JSON Schema")
    prs = pr.add_subparsers(dest="profile_cmd", required=True, parser_class=_Parser)
    pv = prs.add_parser("validate")
    pv.add_argument("file", type=Path)
    pv.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    pv.add_argument("--print", dest="print_", action="store_true", help="print the resolved profile")
    prs.add_parser("schema")
    return ap


def _check_zenoh(profile: Profile, args: argparse.Namespace) -> None:
    """Endpoints and the Zenoh config file are checked before anything starts."""

    allow = bool(args.listen or args.connect)
    check_endpoint_syntax(profile.zenoh.listen, "zenoh.listen")
    check_endpoint_syntax(profile.zenoh.connect, "zenoh.connect")
    check_endpoints(profile.zenoh.listen, allow, "zenoh.listen")
    check_endpoints(profile.zenoh.connect, allow, "zenoh.connect")
    if profile.zenoh.config_file:
        make_config("client", config_file=profile.zenoh.config_file, allow_remote=True)


def cmd_up(args: argparse.Namespace) -> int:
    if args.foxglove and args.lockstep:
        raise RigError("--foxglove: a lockstep run is one process on sim time and cannot serve "
                       "live; open its run.mcap, or stream it with `rig replay RUN --foxglove`")
    viewer = ["foxglove.enabled=true"] if args.foxglove else []
    if args.foxglove_port is not None:
        viewer.append(f"foxglove.port={args.foxglove_port}")
    profile = load_profile(args.profile, args.set + viewer)
    check_up_flags(args)  # every check before anything starts
    for name in args.only + args.except_:
        if name not in ALL_NODES + (VIEWER,):
            raise RigError(f"--only/--except: unknown node {name!r} (nodes: {', '.join(ALL_NODES)}, {VIEWER})")
    nodes = tuple(n for n in ALL_NODES if (not args.only or n in args.only) and n not in args.except_)
    if (profile.foxglove.enabled and not args.only and VIEWER not in args.except_
            and not args.lockstep) or VIEWER in args.only:
        nodes += (VIEWER,)
        check_port(profile.foxglove.port)
    _check_zenoh(profile, args)
    check_out(args.out)
    run_dir, run_id = new_run_dir(args.out, profile)
    tty = sys.stdout.isatty()

    def progress(line: str) -> None:
        if args.quiet:
            return
        if tty and line.startswith("t="):
            print("\r" + line, end="", flush=True)
        else:
            print(line, flush=True)

    opts = LaunchOptions(nodes=nodes, listen=args.listen, connect=args.connect,
                         allow_remote=bool(args.listen or args.connect), progress=progress)
    if args.host_tag:
        os.environ["RIG_HOST_TAG"] = args.host_tag
    mode = "lockstep" if args.lockstep else "realtime"
    print(f"run {run_dir}", flush=True)
    try:
        res = fly(profile, run_dir, mode, ns=args.ns or run_id, options=opts,
                  plots=args.plots and not args.no_plots, compute_delay=not args.no_compute_delay,
                  say=lambda m: print(m, flush=True))
    except (RigError, OSError) as exc:
        if not any((run_dir / "logs").glob("*.log")):  # nothing started: leave nothing behind
            shutil.rmtree(run_dir, ignore_errors=True)
        if isinstance(exc, OSError):
            raise RigError(f"--out {args.out}: cannot create the run folder there ({exc.strerror})") from None
        raise
    if tty and not args.quiet and mode == "realtime":
        print()
    if res.stopped_by_user:
        print(res.reason, file=sys.stderr)
    elif res.exit_code != 0:
        print(f"FAILED: {res.reason}", file=sys.stderr)
        if res.log_tail:
            print(f"--- last lines of {run_dir / 'logs' / (res.failed_node or '')}.log:\n{res.log_tail}",
                  file=sys.stderr)
    if res.summary is None:  # multi-host: the recording (and its summary) is elsewhere
        print(f"done ({res.reason}); the recorder runs on the other host")
        return res.exit_code
    s = res.summary
    if "no_analysis" in s:
        print(f"no summary: {s['no_analysis']}")
        return res.exit_code or EXIT_VERDICT
    print(format_summary(s))
    print(f"summary: {run_dir / 'summary.json'}")
    if s["verdict_as_expected"] is None:  # stopped by the user: no verdict
        return res.exit_code
    return res.exit_code or (0 if s["verdict_as_expected"] else EXIT_VERDICT)


def cmd_analyze(args: argparse.Namespace) -> int:
    return analyze_path(args.run, plots=args.plots, as_json=args.json)


def cmd_identify(args: argparse.Namespace) -> int:
    check_finite(args.ts, "--ts", 0.0, 1.0)
    check_finite(args.test_s, "--test-s", 0.0, 86400.0)
    if args.pareto:
        qs = parse_range(args.q, "--q")
        ps = parse_range(args.p, "--p") if args.p else None
        out_dir = args.output or Path("models")

        def progress(i: int, n: int, point: object) -> None:
            print(f"\r[{i}/{n}] {point}", end="", flush=True)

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
    res = identify(args.recordings, method=args.method, q=q[0], p=p, ts_s=args.ts, out=out,
                   test_s=args.test_s, axes=args.axes, plot=not args.no_plot)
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
                  "and the plant may be self-excited (README: \"The payload's damping\")")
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


def cmd_sweep(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise RigError(f"--workers: expected 1 or more, got {args.workers}")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise RigError(f"--scheduler {args.scheduler}: expected tcp://HOST:PORT or tls://HOST:PORT")
    res = run_sweep(args.sweep, out_root=args.out, say=lambda m: print(m, flush=True), workers=args.workers,
                    scheduler=args.scheduler, grid=args.grid, live=sys.stdout.isatty(), quiet=args.quiet)
    bad = [r["point"] for r in res.rows if r["verdict"] == "unstable"]
    print(f"{len(res.rows)} points; unstable: {', '.join(bad) if bad else 'none'}")
    if res.execution.get("reflown"):
        print("flown again on another worker (a worker was lost mid-point): "
              + "; ".join(f"{p} (started on {', '.join(w)})" for p, w in res.execution["reflown"].items()))
    failed = res.execution.get("failed") or {}
    if failed:
        print("failed: " + "; ".join(f"{p} ({e})" for p, e in failed.items()))
    missed = [f"{r['point']} ({r['verdict']}, expected {r['expected']}"
              + (f"; {r['attempts']} attempts: {r['verdicts']}" if r["attempts"] > 1 else "") + ")"
              for r in res.rows if r.get("as_expected") is False]
    again = [f"{r['point']} ({r['verdicts']})" for r in res.rows
             if r["attempts"] > 1 and r.get("as_expected") is True]
    if again:
        print("as expected only on a later attempt: " + "; ".join(again))
    if missed:
        print("not as expected: " + "; ".join(missed))
    return 1 if missed or failed else 0


def cmd_compare(args: argparse.Namespace) -> int:
    res = compare(args.runs, args.output)
    print(markdown_table(res.rows, list(res.rows[0].keys())))
    print(f"report: {res.report}")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    if args.open_loop:
        prof = load_profile(args.open_loop, args.set)
        b = replay_open_loop(args.recording, prof)
        print(f"{prof.nodes.companion.controller} on {b.ticks} recorded inputs: solve p50 {b.solve_p50_ms:.3f} ms, "
              f"p99 {b.solve_p99_ms:.3f} ms, max {b.solve_max_ms:.3f} ms; %CPU {b.cpu_percent:.1f}; "
              f"fallbacks {b.fallbacks}; statuses {b.statuses}")
        return 0
    check_finite(args.speed, "--speed", 0.0, 1000.0)
    check_ns(args.ns)
    check_endpoint_syntax(args.connect, "--connect")
    topics = [t for t in args.topics.split(",") if t] or None
    if args.foxglove:
        st = replay_foxglove(args.recording, port=args.foxglove_port, speed=args.speed, topics=topics,
                             loop=args.loop, say=lambda m: print(m, flush=True))
        print(f"streamed {st.messages} messages over {st.duration_s:.1f} s ({st.loops} pass(es)); "
              f"send error p50 {st.send_error_p50_ms:.3f} ms p99 {st.send_error_p99_ms:.3f} ms")
        return 0
    schedule = load_schedule(args.recording, topics)  # the input, checked before any router
    if args.connect:
        bus = Bus(args.ns, "replay", connect=args.connect, allow_remote=True)
    else:
        ep = f"tcp/127.0.0.1:{free_port()}"
        bus = open_router(args.ns, [ep])
        print(f"replaying on {ep} under rig/{args.ns}/ (connect a client there)", flush=True)
    with bus:
        time.sleep(0.5)
        st = replay_bus(args.recording, bus, speed=args.speed, topics=topics, loop=args.loop,
                        schedule=schedule)
    print(f"replayed {st.messages} messages over {st.duration_s:.1f} s ({st.loops} pass(es)); "
          f"send error p50 {st.send_error_p50_ms:.3f} ms p99 {st.send_error_p99_ms:.3f} ms; "
          f"interval error p50 {st.interval_error_p50_ms:.3f} ms p99 {st.interval_error_p99_ms:.3f} ms")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "rig":
        bench.bench_rig(args.duration or 60.0, args.out)
    elif args.what == "lockstep":
        bench.bench_lockstep(args.out)
    elif args.what == "replay":
        bench.bench_replay(args.out)
    elif args.what == "viewer":
        bench.bench_viewer(args.duration or 30.0, out=args.out)
    elif args.what == "mpc":
        return bench.run_script("bench_mpc.py", ["--quick"] if args.quick else [])
    else:
        return bench.run_script("bench_sysid.py", [])
    return 0


def cmd_fuzz(args: argparse.Namespace) -> int:
    fuzz.main(args.fuzz_args)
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


def cmd_results(args: argparse.Namespace) -> int:
    try:
        path = write_results(args.only, say=lambda m: print(m, flush=True))
    except ValueError as exc:
        raise RigError(f"--only: {exc}") from None
    print(f"results: {path}")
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


def cmd_render(args: argparse.Namespace) -> int:
    from rig.viz.render import render_run  # noqa: PLC0415 - matplotlib only when asked

    if args.span <= 0:
        raise RigError(f"--span: expected a number > 0, got {args.span:g}")
    run_dir = args.run if args.run.is_dir() else args.run.parent
    out = render_run(args.run, args.out or run_dir / "plots" / "scene.png", t_s=args.t, span_m=args.span)
    print(f"written: {out}")
    return 0


def cmd_profile(args: argparse.Namespace) -> int:
    if args.profile_cmd == "schema":
        print(json.dumps(profile_schema(), indent=2))
        return 0
    prof = load_profile(args.file, args.set)
    if args.print_:
        print(yaml.safe_dump(to_dict(prof), sort_keys=False), end="")
    else:
        print(f"{args.file}: ok ({prof.name}, {prof.duration_s:g} s, {prof.nodes.companion.controller})")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    if args.vehicle not in VEHICLES:
        raise RigError(f"params: unknown vehicle {args.vehicle!r} (vehicles: {', '.join(VEHICLES)})")
    if args.set and not args.profile:
        raise RigError("params: --set needs --profile")
    prof = load_profile(args.profile, args.set) if args.profile else Profile()
    fc = prof.nodes.fc
    params = vehicle_params(VEHICLES[args.vehicle], Payload(**to_dict(prof.payload)),
                            velocity_dt_s=1.0 / fc.velocity_hz, of_loss_t_s=fc.offboard_timeout_s,
                            rate_loop_hz=prof.nodes.sim.publish_hz)
    print(airframe_text(args.vehicle, params, VEHICLES[args.vehicle]))
    return 0


COMMANDS = {"up": cmd_up, "params": cmd_params, "analyze": cmd_analyze, "identify": cmd_identify,
            "estimate-length": cmd_estimate_length, "sweep": cmd_sweep,
            "compare": cmd_compare, "calibrate": cmd_calibrate, "hash": cmd_hash, "results": cmd_results,
            "replay": cmd_replay, "bench": cmd_bench, "fuzz": cmd_fuzz, "recover": cmd_recover,
            "render": cmd_render, "profile": cmd_profile}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["fuzz"]:  # its own argument parser (rig/fuzz.py)

        fuzz.main(argv[1:])
        sys.exit(0)
    args = _parser().parse_args(argv)

    def on_sigterm(_signum: int, _frame: object) -> None:
        raise Stopped

    signal.signal(signal.SIGTERM, on_sigterm)  # launch() takes it over while nodes run
    try:
        code = COMMANDS[args.cmd](args)
    except RigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = exc.exit_code
    except KeyboardInterrupt:
        print("stopped by the user (SIGINT)", file=sys.stderr)
        code = 128 + signal.SIGINT
    except Stopped:
        print("stopped by the user (SIGTERM)", file=sys.stderr)
        code = 128 + signal.SIGTERM
    sys.exit(code)


if __name__ == "__main__":
    main()
