"""`rig up`: fly a profile (real time or lockstep), print its summary.

Its own module, so that `rig up` imports what a flight needs and no more (not the sweep,
bench, replay or figure code, nor matplotlib unless --plots).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys

from rig.bus import check_endpoints, make_config
from rig.checks import check_endpoint_syntax, check_open_files, check_out, check_reachable, check_up_flags
from rig.errors import RigError
from rig.fly import fly, new_run_dir
from rig.launch import ALL_NODES, VIEWER, LaunchOptions
from rig.linkcheck import check_link_host
from rig.profile import Profile, load_profile
from rig.summary import EXIT_VERDICT, format_summary
from rig.supervise import EXIT_NODE_FAILED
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
    check_open_files()
    for name in args.only + args.except_:
        if name not in ALL_NODES + (VIEWER,):
            raise RigError(f"--only/--except: unknown node {name!r} (nodes: {', '.join(ALL_NODES)}, {VIEWER})")
    nodes = tuple(n for n in ALL_NODES if (not args.only or n in args.only) and n not in args.except_)
    if not nodes:
        raise RigError(f"--except: {', '.join(args.except_)} leaves no node to start on this host")
    if (profile.foxglove.enabled and not args.only and VIEWER not in args.except_
            and not args.lockstep) or VIEWER in args.only:
        nodes += (VIEWER,)
        check_port(profile.foxglove.port)
    _check_zenoh(profile, args)
    if not args.lockstep:
        check_link_host(profile, nodes)
        check_reachable(args.connect or profile.zenoh.connect, "--connect")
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
        started = any((run_dir / "logs").glob("*.log"))
        if not started:  # nothing started: leave nothing behind
            shutil.rmtree(run_dir, ignore_errors=True)
        if isinstance(exc, OSError) and not started:
            raise RigError(f"--out {args.out}: cannot create the run folder there ({exc.strerror})") from None
        if isinstance(exc, OSError):  # while flying: an I/O error of the launcher's own, named
            err = RigError(f"I/O error while flying: {exc.filename or run_dir}: {exc.strerror}")
            err.exit_code = EXIT_NODE_FAILED
            raise err from None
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
        print(f"no summary: {s['no_analysis']} (what is known: {s.get('summary_path')})")
        return res.exit_code or EXIT_VERDICT
    print(format_summary(s))
    print(f"summary: {s.get('summary_path', run_dir / 'summary.json')}")
    if s["verdict_as_expected"] is None:  # stopped by the user: no verdict
        return res.exit_code
    return res.exit_code or (0 if s["verdict_as_expected"] else EXIT_VERDICT)
