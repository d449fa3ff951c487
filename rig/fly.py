"""Fly a profile: the one way a run happens, for `rig up`, sweeps, benches and model building.

    res = fly(profile, run_dir, "lockstep")             # or "realtime" (processes over Zenoh)
    res.exit_code, res.reason, res.summary["verdict"]

`fly` stages what the companion needs (the MPC's model, built if absent: rig/models.py),
writes the resolved `profile.yaml`, flies (rig/lockstep.py or rig/launch.py), then analyzes
the recording into `summary.json` (and PNG plots when asked). A run that could not be
analyzed is summarized as "unstable" with the reason, so a sweep never loses a point.
"""

from __future__ import annotations

import json
import secrets
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import yaml

from rig import __version__, jit
from rig.cores.fc import fc_params, params_file
from rig.errors import RigError
from rig.external import check_companion
from rig.launch import LaunchOptions, LaunchResult, launch
from rig.lockstep import run_lockstep
from rig.models import ensure_model, stage_model
from rig.profile import Profile, to_dict
from rig.record import Recording, load_recording
from rig.summary import summarize, write_plots
from rig.sysinfo import git_commit, host_facts

Mode = Literal["realtime", "lockstep"]


@dataclass
class RunResult:
    """How a flight ended, and its summary (None when not analyzed)."""

    run_dir: Path
    mode: Mode
    exit_code: int  # 0, or launch's code (3: a node failed)
    reason: str
    wall_s: float
    sim_time_s: float = 0.0
    failed_node: str | None = None
    failed_at_s: float | None = None
    log_tail: str = ""
    restarts: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    summary: dict[str, Any] | None = None
    stopped_by_user: bool = False  # SIGINT / SIGTERM (exit 130 / 143): no verdict

    @property
    def mcap(self) -> Path:
        return self.run_dir / "run.mcap"

    @property
    def verdict(self) -> str | None:
        return None if self.summary is None else self.summary.get("verdict")


def new_run_dir(out: Path, profile: Profile) -> tuple[Path, str]:
    """`out/<UTC time>_<profile>_<id>/` (not created yet: `fly` does) and the run id. The path
    is absolute: the nodes are processes of their own, started in another folder."""
    run_id = secrets.token_hex(3)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path(out).absolute() / f"{stamp}_{profile.name}_{run_id}", run_id


def recording_metadata(profile: Profile, ns: str, mode: Mode) -> dict[str, dict[str, str]]:
    return {
        "profile": {"yaml": yaml.safe_dump(to_dict(profile), sort_keys=False), "name": profile.name},
        "rig": {"version": __version__, "git_commit": git_commit(), "ns": ns, "time": mode},
        "host": host_facts(),
    }


def fly(profile: Profile, run_dir: Path, mode: Mode = "realtime", *, ns: str = "",
        options: LaunchOptions | None = None, analyze: bool = True, plots: bool = False,
        compute_delay: bool = True, say: Callable[[str], None] = print) -> RunResult:
    """Fly `profile` into `run_dir` (created if needed) and summarize it; see the module doc.
    A verdict's cause (lockstep twins) is rig/twins.py's `fly_with_cause`, one layer up."""
    opts = options or LaunchOptions()
    fc_params(profile)  # a vehicle that cannot hover its payload: bad input, before anything
    pf = params_file(profile)  # a bad PX4 parameter file too; its unknown names are warnings
    for warning in pf.warnings() if pf is not None else ():
        say(f"warning: {warning}")
    # the model first: a missing or incompatible one is an error before anything is written
    src = ensure_model(profile, fly, say) if "companion" in opts.nodes else None
    check_companion(profile, src, mode, opts.nodes)  # a plug-in or program that cannot fly: exit 2
    (run_dir / "logs").mkdir(parents=True, exist_ok=True)
    (run_dir / "profile.yaml").write_text(yaml.safe_dump(to_dict(profile), sort_keys=False))
    model = stage_model(src, run_dir)
    compiled_s = jit.warm(say=say)  # before any node starts: no node compiles inside its real-time loop
    if compiled_s:
        say(jit.compile_note(compiled_s))
    written = None
    if mode == "lockstep":
        ls = run_lockstep(profile, run_dir, model, metadata=recording_metadata(profile, "lockstep", mode),
                          compute_delay=compute_delay, keep=analyze)
        res = RunResult(run_dir, mode, 0, "finished (lockstep)", wall_s=ls.wall_s, sim_time_s=ls.sim_s)
        written = ls.recording  # the summary's input: what lockstep wrote, not read back
    else:
        ns = ns or run_dir.name.rsplit("_", 1)[-1]
        lr: LaunchResult = launch(profile, run_dir, ns, opts)
        res = RunResult(run_dir, mode, lr.exit_code, lr.reason, wall_s=lr.wall_s,
                        sim_time_s=lr.sim_time_s, failed_node=lr.failed_node,
                        failed_at_s=lr.failed_at_s, log_tail=lr.log_tail, restarts=lr.restarts,
                        failures=lr.failures, stopped_by_user=lr.stopped_by_user)
    if analyze and (mode == "lockstep" or "recorder" in opts.nodes):
        res.summary = _summarize(res, profile, plots, written)
    return res


def write_summary(run_dir: Path, s: dict[str, Any]) -> Path:
    """`summary.json` in the run folder, or, when that cannot be written (a full disk), in the
    temporary folder as `<run folder name>.summary.json`; where it went is returned."""
    text = json.dumps(s, indent=2)
    path = run_dir / "summary.json"
    try:
        path.write_text(text)
        return path
    except OSError as exc:
        other = Path(tempfile.gettempdir()) / f"{run_dir.name}.summary.json"
        s.setdefault("verdict_reasons", []).append(
            f"summary.json could not be written in the run folder ({exc.strerror}): it is {other}")
        other.write_text(json.dumps(s, indent=2))
        return other


def _summarize(res: RunResult, profile: Profile, plots: bool, written: Recording | None = None
               ) -> dict[str, Any]:
    rec = written
    try:
        if rec is None:
            rec = load_recording(res.run_dir)  # read once, for the summary and the plots
        s = summarize(rec, profile)
    except RigError as exc:
        s = {"verdict": "unstable", "verdict_reasons": [f"no analysis: {exc}"],
             "verdict_as_expected": False, "no_analysis": str(exc)}
    s["launch"] = {"mode": res.mode, "exit_code": res.exit_code, "reason": res.reason,
                   "failed_node": res.failed_node, "failed_at_s": res.failed_at_s,
                   "wall_s": res.wall_s, "restarts": res.restarts, "failures": res.failures}
    if res.mode == "lockstep":  # no wall clock in the recording; the speed here is beside it
        s["realtime_factor"] = None
        s["launch"]["speed"] = res.sim_time_s / max(1e-9, res.wall_s)
    if res.exit_code != 0 and res.failed_node:
        s["verdict"] = "unstable"
        s.setdefault("verdict_reasons", []).append(f"run ended: {res.reason}")
        s["verdict_as_expected"] = False
    elif res.stopped_by_user:  # a clean stop: the metrics, but no verdict
        s["verdict"], s["verdict_as_expected"] = "stopped", None
        s["verdict_reasons"] = [f"{res.reason}: no verdict"]
    s["summary_path"] = str(write_summary(res.run_dir, s))
    if plots and rec is not None and "no_analysis" not in s:
        try:
            write_plots(rec, res.run_dir / "plots")
        except OSError as exc:  # a full disk: the summary is what matters; say it
            s.setdefault("verdict_reasons", []).append(f"plots not written ({exc.strerror})")
    return s
