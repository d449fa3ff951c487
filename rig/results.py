"""The results file: every measured figure the docs talk about, made by one command.

    rig results                      # run every section, write docs/results.md
    rig results --only lockstep rig  # re-run some sections, keep the others as they were

Each section is one command (a `rig bench`, a sweep, a benchmark script); its output goes in
the file as printed, under a stamp of the commit, the date and the host it ran on, so a
figure is always next to the command that made it and the machine it was made on. The
docs explain the figures and link here; they carry no per-machine numbers themselves.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from rig.paths import REPO_ROOT
from rig.sysinfo import cpu_model, git_commit

RESULTS = REPO_ROOT / "docs" / "results.md"
RIG = [sys.executable, "-m", "rig.cli"]
PY = [sys.executable]


@dataclass(frozen=True)
class Section:
    name: str
    title: str
    argv: tuple[str, ...]
    about: str
    timeout_s: float = 1800.0
    report: str = ""  # a file the command writes (a sweep's report.md), shown after its output
    fresh: str = ""  # a folder removed first (a sweep's out dir: it would resume, not fly)


SECTIONS = (
    Section("lockstep", "Lockstep speed", (*RIG, "bench", "lockstep"),
            "A 20 s step_mpc flight in lockstep (q = 50, recorded) beside the plant alone, and "
            "`rig up --lockstep` end to end. Medians of 5."),
    Section("rig", "The real-time pipeline", (*RIG, "bench", "rig", "--duration", "30"),
            "A real-time step_pid run: %CPU of sim + fc + monitor + recorder, state -> actuator "
            "latency beside the bare bus hop and the sleep floor, measured in the same run."),
    Section("mpc", "The MPC's QP: solvers and model size", (*RIG, "bench", "mpc", "--quick"),
            "Solve times of the condensed QP against q, both solvers on the same QPs."),
    Section("ci_stability", "The CI stability test (lockstep)",
            (*RIG, "sweep", "profiles/ci_stability.yaml", "--out", "recordings/results"),
            "The nine points of profiles/ci_stability.yaml in lockstep: verdicts and their causes "
            "(lockstep twins), modelled deadline misses and %CPU. Deterministic: any machine prints "
            "the same table.",
            report="recordings/results/ci_stability/report.md", fresh="recordings/results/ci_stability"),
    Section("margin", "Compute margin: the fast MPC (step_mpc)",
            (*RIG, "margin", "profiles/step_mpc.yaml",
             "--out", "recordings/results/margin_step_mpc"),
            "`rig margin` (docs/answer.md): per Ts, the factor on this machine's compute model at "
            "which the lockstep verdict leaves stable (bracketing, then bisection to 5 %), beside "
            "the linear prediction (the unconstrained MPC + Kalman around the DMDc model, the compute "
            "time as an input delay). Deterministic: reruns print the same numbers.", timeout_s=3600.0),
    Section("margin_slow", "Compute margin: the emulated Jetson (companion_slow)",
            (*RIG, "margin", "profiles/companion_slow.yaml",
             "--out", "recordings/results/margin_companion_slow"),
            "The same for profiles/companion_slow.yaml (OSQP, its compute model x 35): factor 1 is "
            "the emulated Jetson, so a factor below 1 at a Ts means it does not fit there.",
            timeout_s=3600.0),
    Section("margin_lqr", "Compute margin: your own controller (the LQR example)",
            (*RIG, "margin", "profiles/step_lqr.yaml", "--no-linear",
             "--out", "recordings/results/margin_step_lqr"),
            "The same search for a plug-in controller (examples/lqr_companion.py, its compute model "
            "calibrated from a real-time run): what a user's own controller gets beside the MPC's.",
            timeout_s=3600.0),
    Section("margin_dynamics", "Compute margin of the flight itself (step_mpc, --dynamics)",
            (*RIG, "margin", "profiles/step_mpc.yaml", "--dynamics", "--no-linear",
             "--out", "recordings/results/margin_step_mpc_dynamics"),
            "As `margin`, but a flight marginal only for its deadline misses counts as stable: the "
            "boundary is where the flight degrades (docs/answer.md: where the update passes Ts and "
            "ticks are skipped).", timeout_s=3600.0),
    Section("compare", "MPC against PID on the default plant (real time)",
            (*RIG, "sweep", "profiles/compare_mpc_pid.yaml", "--out", "recordings/results"),
            "One real-time run of each, q = 50, Ts = 30 ms (seed Figures 7.22, 7.23); the "
            "lockstep bars over 4 training x 2 flight seeds are `python benchmarks/mpc_tuning.py`.",
            report="recordings/results/compare_mpc_pid/report.md", fresh="recordings/results/compare_mpc_pid"),
    Section("agreement", "How well lockstep predicts real time",
            (*PY, "benchmarks/lockstep_agreement.py", "--runs", "3"),
            "Each CI point's lockstep verdict against its verdicts in 3 real-time runs on this "
            "machine (3, not 10: 7 points x 3 x 20 s is what a session can afford; 10 runs is "
            "`python benchmarks/lockstep_agreement.py --runs 10`).",
            timeout_s=3600.0),
    Section("sweep_speedup", "Parallel sweeps: 2 workers against serial",
            (*PY, "benchmarks/sweep_speedup.py", "--seeds", "40"),
            "The same lockstep sweep (PID, 80 points) serial and on an embedded 2-worker Dask "
            "cluster: identical results.csv, and the speed-up, whole commands timed."),
    Section("viewer", "The live view's cost to the control loop",
            (*RIG, "bench", "viewer", "--duration", "20"),
            "state -> actuator latency, real-time factor and %CPU with no viewer, a fast one "
            "and a slow one, back to back."),
    Section("sysid", "System identification on the default plant (the identification bar)",
            (*PY, "benchmarks/sysid_noise.py", "--cases", "default"),
            "DMDc q = 50 (and HAVOKc p = 60) on the training flights of seeds 7-10, each scored "
            "open loop on its held-out last 50 s: NMAE of velocity and swing, and the model's swing "
            "mode against the free-floating pendulum."),
    Section("mpc_tuning", "MPC against PID over training and flight seeds (the tuning bars, lockstep)",
            (*PY, "benchmarks/mpc_tuning.py"),
            "Each MPC tuning against the PID on the same flight seed, over 4 training seeds x 2 "
            "flight seeds, instant compute: rise, swing RMS, swing settling, peak, verdicts, and "
            "how many flights hold all four bars. The trade-off curve is docs/mpc_pid_tradeoff.png "
            "(`python benchmarks/mpc_tradeoff.py`)."),
    Section("hook", "Cable length with the cable hung below the CoM",
            (*PY, "benchmarks/hook_length.py"),
            "What `rig estimate-length` reads with a hook 0, 2 and 5 cm below the CoM, uncorrected "
            "(the thesis's free-floating formula) and corrected for the hook (`--hook-below-m`)."),
    Section("payload", "The payload's damping, both ways",
            (*PY, "benchmarks/payload_damping.py"),
            "Hovering swing growth after a kick (small-amplitude rate and the limit-cycle "
            "average) for the cable, the joint-damped payload and hooks, and the PID step's "
            "damping ratio."),
    Section("numba", "The compiled kernels' start-up: one-time compile and cached load",
            (*PY, "benchmarks/numba_startup.py"),
            "Fresh processes: `rig.jit.warm()` on an empty NUMBA_CACHE_DIR (a fresh clone's first "
            "run), on the cache it wrote (every later run), and the imports alone (the floor)."),
    Section("mcap_writers", "Recording: the lean MCAP writer against foxglove-sdk's",
            (*PY, "benchmarks/mcap_writers.py"),
            "A 20 s step_mpc lockstep recording's messages written again by each writer (zstd, "
            "1 MiB chunks, one core): time a message, and what a reader gets back."),
)


def _stamp() -> str:
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return f"commit `{git_commit()}`, {now}, host: {cpu_model()}"


def _block(sec: Section) -> str:
    if sec.fresh:
        shutil.rmtree(REPO_ROOT / sec.fresh, ignore_errors=True)
    t0 = time.monotonic()
    try:
        r = subprocess.run(sec.argv, capture_output=True, text=True, cwd=REPO_ROOT, timeout=sec.timeout_s)
        text, code = r.stdout + (f"\n{r.stderr.strip()[-2000:]}" if r.returncode else ""), r.returncode
    except subprocess.TimeoutExpired:
        text, code = f"timed out after {sec.timeout_s:.0f} s", -1
    text = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", text).strip()
    lines = text.splitlines()[-120:]
    report = REPO_ROOT / sec.report if sec.report else None
    extra = []
    if report is not None and report.is_file():  # its figures stay in recordings/ (not in git)
        extra = ["", re.sub(r"^!\[.*\]\(.*\)\n?", "", report.read_text(), flags=re.M).strip()]
    cmd = " ".join(["rig" if a == "rig.cli" else a for a in sec.argv[len(PY):] if a not in ("-m",)])
    return "\n".join([
        f"<!-- section:{sec.name} -->", f"## {sec.title}", "", sec.about, "",
        f"`{cmd}` ({_stamp()}; {time.monotonic() - t0:.0f} s, exit {code})", "",
        "```", *lines, "```", *extra, f"<!-- end:{sec.name} -->", ""])


def write_results(only: list[str] | None = None, path: Path = RESULTS,
                  say=print) -> Path:  # type: ignore[no-untyped-def]  # say is print or any one-argument callable
    names = [s.name for s in SECTIONS]
    for n in only or []:
        if n not in names:
            raise ValueError(f"no section {n!r} (sections: {', '.join(names)})")
    old = path.read_text() if path.is_file() else ""
    blocks = {}
    for sec in SECTIONS:
        m = re.search(rf"<!-- section:{sec.name} -->.*?<!-- end:{sec.name} -->\n?", old, re.S)
        if only and sec.name not in only and m:
            blocks[sec.name] = m.group(0)
            continue
        if only and sec.name not in only:
            continue
        say(f"running {sec.name}: {' '.join(sec.argv[1:])}")
        blocks[sec.name] = _block(sec)
    head = ["# Results", "", "Made by `rig results` (rig/results.py). Each section is the output of "
            "the command above it, stamped with the commit, date and host it ran on. The pages "
            "of docs/ explain what the figures mean.", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".md.part")
    tmp.write_text("\n".join(head) + "\n" + "\n".join(blocks[s.name] for s in SECTIONS if s.name in blocks))
    tmp.replace(path)
    return path
