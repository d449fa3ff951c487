"""Commands that fly or serve: sweep, replay, bench, fuzz, results (`up`: rig/commands/up.py).

Loaded by rig/cli.py only when one of them runs, so that the parser, usage errors and the
light commands answer without importing MuJoCo, Zenoh, the solvers or matplotlib.
"""

from __future__ import annotations

import argparse
import sys
import time

from rig import bench, fuzz
from rig.analysis.sweep_run import run_sweep
from rig.bus import Bus, free_port, open_router
from rig.checks import check_endpoint_syntax, check_finite, check_ns, check_writable
from rig.commands.up import _check_zenoh, cmd_up  # noqa: F401 - re-exported: `rig up` lives there
from rig.errors import RigError
from rig.profile import load_profile
from rig.replay import load_schedule, replay_bus, replay_foxglove, replay_open_loop
from rig.results import write_results


def cmd_sweep(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise RigError(f"--workers: expected 1 or more, got {args.workers}")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise RigError(f"--scheduler {args.scheduler}: expected tcp://HOST:PORT or tls://HOST:PORT")
    if args.out is not None:
        check_writable(args.out, "--out")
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
    missed = [f"{r['point']} ({r['verdict']}, expected {r['expected']})"
              for r in res.rows if r.get("as_expected") is False]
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
    elif args.what == "mavlink":
        from rig.mavlink.bench import bench_mavlink  # noqa: PLC0415 - pymavlink only here

        bench_mavlink(args.duration or 20.0, out=args.out)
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
