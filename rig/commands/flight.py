"""Commands that fly or serve: up, sweep, replay, bench, fuzz, results.

Loaded by rig/cli.py only when one of them runs, so that the parser, usage errors and the
light commands answer without importing MuJoCo, Zenoh, the solvers or matplotlib.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time


from rig import bench, fuzz
from rig.analysis.sweep_run import run_sweep
from rig.bus import Bus, check_endpoints, free_port, make_config, open_router
from rig.checks import check_endpoint_syntax, check_finite, check_ns, check_out, check_up_flags
from rig.errors import RigError
from rig.fly import fly, new_run_dir
from rig.launch import ALL_NODES, VIEWER, LaunchOptions
from rig.profile import Profile, load_profile
from rig.replay import load_schedule, replay_bus, replay_foxglove, replay_open_loop
from rig.results import write_results
from rig.summary import EXIT_VERDICT, format_summary
from rig.viz.live import check_port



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


def cmd_results(args: argparse.Namespace) -> int:
    try:
        path = write_results(args.only, say=lambda m: print(m, flush=True))
    except ValueError as exc:
        raise RigError(f"--only: {exc}") from None
    print(f"results: {path}")
    return 0
