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
import importlib
import signal
import sys
from pathlib import Path

from rig.errors import RigError
from rig.paths import RECORDINGS

EXIT_USAGE = 2
COMMANDS = {
    "up": "up", "sweep": "flight", "replay": "flight", "bench": "flight", "fuzz": "flight",
    "results": "flight",
    "analyze": "analysis", "identify": "analysis", "estimate-length": "analysis",
    "compare": "analysis", "calibrate": "analysis", "hash": "analysis", "recover": "analysis",
    "render": "analysis", "export-ulog": "analysis",
    "profile": "config", "params": "config",
}
"""Command -> the module of rig/commands that implements it (`cmd_<name>`), imported on demand."""


class Stopped(BaseException):
    """SIGTERM outside launch() (which handles it itself): stop, exit 143."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:
        """One line, exit 2: what was wrong, and where the usage is (argparse's own error
        prints the whole usage block first)."""
        print(f"error: {self.prog}: {message} (see `{self.prog} --help`)", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="rig", description="hitl-rig: HITL rig for a quadrotor with a suspended payload")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    up = sub.add_parser("up", help="run a profile: start every node, record, analyze")
    up.add_argument("profile", type=Path)
    up.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a profile value, e.g. nodes.companion.ts_s=0.03")
    up.add_argument("--out", type=Path, default=RECORDINGS, help="recordings folder")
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
    idf.add_argument("--payload", default=None, metavar="TOPIC.FIELD",
                     help="a ULog's payload swing angle, rad (e.g. debug_vect.x); default: none, "
                          "the model has velocity outputs only")
    idf.add_argument("--ulog-input", default="vehicle_local_position_setpoint",
                     choices=["vehicle_local_position_setpoint", "trajectory_setpoint"],
                     help="a ULog's acceleration setpoint: what PX4's velocity loop applied "
                          "(default), or what the companion sent")

    ex = sub.add_parser("export-ulog", help="a recording's identification signals as a PX4 ULog")
    ex.add_argument("run", type=Path)
    ex.add_argument("-o", "--output", type=Path, default=None, help="ULog file (default: run.ulg beside it)")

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
                    help="run the points on this Dask cluster's workers instead (docs/sweeps.md)")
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

    bn = sub.add_parser("bench", help="benchmarks: rig | lockstep | replay | mpc | sysid | viewer | mavlink")
    bn.add_argument("what", choices=["rig", "lockstep", "replay", "mpc", "sysid", "viewer", "mavlink"])
    bn.add_argument("--duration", type=float, default=None,
                    help="rig / viewer: seconds of real time per run (default 60 / 30)")
    bn.add_argument("--quick", action="store_true", help="mpc: fewer q values and ticks")
    bn.add_argument("--out", type=Path, default=RECORDINGS / "bench")

    fz = sub.add_parser("fuzz", help="publish bad messages into a running rig (robustness test)",
                        add_help=False)
    fz.add_argument("fuzz_args", nargs=argparse.REMAINDER)

    ca = sub.add_parser("calibrate", help="fit the companion's compute model from a real-time run")
    ca.add_argument("run", type=Path, help="a real-time run (folder or run.mcap) with companion/stats")

    rs = sub.add_parser("results", help="run the benchmarks and sweeps; write docs/results.md")
    rs.add_argument("--only", nargs="+", default=None, metavar="SECTION",
                    help="re-run only these sections (their names are the headings' tags in "
                         "docs/results.md; a wrong one is named with the list)")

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


def _command(name: str):  # type: ignore[no-untyped-def]  # the command's signature is its module's, found by name
    module = importlib.import_module(f"rig.commands.{COMMANDS[name]}")
    return getattr(module, "cmd_" + name.replace("-", "_"))


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["fuzz"]:  # its own argument parser (rig/fuzz.py)
        importlib.import_module("rig.fuzz").main(argv[1:])
        sys.exit(0)
    args = _parser().parse_args(argv)

    def on_sigterm(_signum: int, _frame: object) -> None:
        raise Stopped

    signal.signal(signal.SIGTERM, on_sigterm)  # launch() takes it over while nodes run
    try:
        code = _command(args.cmd)(args)
    except RigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = exc.exit_code
    except OSError as exc:  # a read-only, full or failing output place: one line, not a traceback
        where = f" {exc.filename}:" if exc.filename else ""
        print(f"error: rig {args.cmd}:{where} {exc.strerror or exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        print("stopped by the user (SIGINT)", file=sys.stderr)
        code = 128 + signal.SIGINT
    except Stopped:
        print("stopped by the user (SIGTERM)", file=sys.stderr)
        code = 128 + signal.SIGTERM
    sys.exit(code)


if __name__ == "__main__":
    main()
