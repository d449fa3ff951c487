"""`rig sweep` in parallel: on an embedded Dask LocalCluster, and on a real Dask cluster on
loopback (`dask scheduler` and `dask worker` processes).

The flights are real (MuJoCo, MCAP) lockstep PID flights of 3 s: the step at t = 5 s never
happens, so every verdict is "marginal" and each point takes well under a second; the
real-time points (test of the `realtime` resource) are 2 s flights of real processes over
Zenoh on loopback. Every process a test starts is ended by its PID (proc_reaper).
"""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from distributed import Client

from rig.bus import free_port
from tests.conftest import wait_until

REPO_ROOT = Path(__file__).resolve().parents[1]


def _sweep(tmp_path: Path, name: str, mode: str, seeds: int, duration: float) -> Path:
    """seeds x (Ts 20, 30 ms) lockstep points, or `seeds` real-time points."""
    ts = "  nodes.companion.ts_s: [0.02, 0.03]\n" if mode == "lockstep" else ""
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"name: {name}\nbase: {REPO_ROOT / 'profiles/step_pid.yaml'}\nmode: {mode}\n"
                    f"set: [duration_s={duration}]\ngrid:\n  seed: {list(range(1, seeds + 1))}\n{ts}")
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    """results.csv's rows, every column (a lockstep row has no wall-clock column)."""
    return list(csv.DictReader(open(path)))


@pytest.mark.integration
def test_two_workers_give_the_serial_results_and_resume(cli, tmp_path: Path) -> None:
    sweep = _sweep(tmp_path, "par", "lockstep", 2, 3)
    serial = cli(["sweep", sweep, "--out", tmp_path / "serial", "--workers", "1"], timeout=120)
    assert serial.returncode == 0, serial.stdout + serial.stderr
    assert "on this process" in serial.stdout
    par = cli(["sweep", sweep, "--out", tmp_path / "par", "--workers", "2"], timeout=120)
    assert par.returncode == 0, par.stdout + par.stderr
    assert "embedded Dask LocalCluster of 2 worker processes" in par.stdout
    out = tmp_path / "par" / "par"
    want = _rows(tmp_path / "serial" / "par" / "results.csv")
    assert len(want) == 4
    assert _rows(out / "results.csv") == want  # same rows, same order
    ex = list(csv.DictReader(open(out / "execution.csv")))
    assert [int(r["index"]) for r in ex] == list(range(4))
    assert len({r["worker"] for r in ex}) == 2, ex  # both workers flew points
    assert all(r["worker"].startswith("tcp://127.0.0.1:") and r["starts"] == "1" for r in ex)
    assert (out / "seed2_ts_s0.03" / "run.mcap").is_file()  # the folders came back

    # an interrupted sweep: one point's folder is missing; only that point flies again
    shutil.rmtree(out / "seed2_ts_s0.02")
    again = cli(["sweep", sweep, "--out", tmp_path / "par", "--workers", "2"], timeout=120)
    assert again.returncode == 0, again.stdout + again.stderr
    assert again.stdout.count("done before, skipped") == 3, again.stdout
    assert "1 flights this run, 3 points done before" in (out / "report.md").read_text()
    assert _rows(out / "results.csv") == want


def _cluster(proc_reaper, tmp_path: Path, workers: dict[str, list[str]]) -> tuple[str, dict[str, object]]:
    """`dask scheduler` on loopback and one `dask worker` (no nanny: its PID is the worker) per entry."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    log = open(tmp_path / "cluster.log", "w")
    proc_reaper.popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", port,
                       "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO_ROOT)
    procs = {}
    for name, extra in workers.items():
        procs[name] = proc_reaper.popen([sys.executable, "-m", "dask", "worker", address, "--name", name,
                                         "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
                                         "--no-dashboard", *extra],
                                        stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO_ROOT).root
    return address, procs


def _addresses(client: Client, n: int) -> dict[str, str]:
    client.wait_for_workers(n, timeout=60)
    return {w["name"]: a for a, w in client.scheduler_info()["workers"].items()}


@pytest.mark.integration
def test_cluster_on_loopback_reflies_the_point_of_a_killed_worker(proc_reaper, tmp_path: Path) -> None:
    address, procs = _cluster(proc_reaper, tmp_path, {"w1": [], "w2": []})
    sweep = _sweep(tmp_path, "kill", "lockstep", 4, 3)
    with Client(address, timeout=30) as client:
        names = _addresses(client, 2)
        out_log = open(tmp_path / "sweep.log", "w")
        run = proc_reaper.popen([sys.executable, "-m", "rig.cli", "sweep", sweep, "--out", tmp_path / "out",
                                 "--scheduler", address], stdout=out_log, stderr=subprocess.STDOUT,
                                cwd=REPO_ROOT).root

        def w1_flying() -> bool:  # a start event from w1: it is in the middle of a point
            return any(msg["worker"] == names["w1"] for topic, evs in client.get_events().items()
                       if topic.startswith("rig-sweep-") for _t, msg in evs)

        assert wait_until(w1_flying, 60, interval=0.02), (tmp_path / "sweep.log").read_text()
        os.kill(procs["w1"].pid, signal.SIGKILL)  # type: ignore[attr-defined]  # the worker's process handle
        t0 = time.monotonic()
        try:
            run.wait(timeout=120)
        except subprocess.TimeoutExpired:
            pytest.fail("sweep did not finish after its worker was killed")
    text = (tmp_path / "sweep.log").read_text()
    assert run.returncode == 0, text
    out = tmp_path / "out" / "kill"
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 8 and all(r["verdict"] == "marginal" for r in rows), rows
    ex = list(csv.DictReader(open(out / "execution.csv")))
    again = [r for r in ex if r["starts"] == "2"]
    assert again, ex
    for r in again:  # started on the killed worker, finished on the other one
        assert r["workers"] == f"{names['w1']} {names['w2']}" and r["worker"] == names["w2"], r
    assert "flown again on another worker" in text and again[0]["point"] in text, text
    report = (out / "report.md").read_text()
    assert f"- {again[0]['point']}: started on {names['w1']}, then {names['w2']}" in report, report
    assert time.monotonic() - t0 < 60


@pytest.mark.integration
def test_realtime_points_run_only_on_the_worker_offering_realtime(cli, proc_reaper, tmp_path: Path) -> None:
    """Where real-time points run, not how they fly: a test of the parallel stage (not marked
    `realtime`), since nothing here is a wall-clock fact. The flights are real (run.mcap and a
    verdict came back); which verdict is not asserted, as for any real-time flight."""
    address, _procs = _cluster(proc_reaper, tmp_path, {"rt": ["--resources", "realtime=1"], "plain": []})
    with Client(address, timeout=30) as client:
        names = _addresses(client, 2)
    res = cli(["sweep", _sweep(tmp_path, "rt", "realtime", 2, 2), "--out", tmp_path / "out",
               "--scheduler", address], timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    ex = list(csv.DictReader(open(tmp_path / "out" / "rt" / "execution.csv")))
    assert len(ex) == 2 and {r["worker"] for r in ex} == {names["rt"]}, ex
    rows = list(csv.DictReader(open(tmp_path / "out" / "rt" / "results.csv")))
    assert all(r["verdict"] in ("stable", "marginal", "unstable") for r in rows), rows  # flown, analysed
    assert all((tmp_path / "out" / "rt" / r["run_dir"] / "run.mcap").is_file() for r in rows)


def test_realtime_sweep_needs_a_worker_offering_realtime(cli, proc_reaper, tmp_path: Path) -> None:
    address, _procs = _cluster(proc_reaper, tmp_path, {"plain": []})
    with Client(address, timeout=30) as client:
        _addresses(client, 1)
    res = cli(["sweep", _sweep(tmp_path, "rt", "realtime", 1, 2), "--out", tmp_path / "out",
               "--scheduler", address], timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "needs a worker offering the realtime resource" in res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize(("args", "message"), [
    (["--workers", "0"], "--workers: expected 1 or more, got 0"),
    (["--scheduler", "127.0.0.1:8786"], "--scheduler 127.0.0.1:8786: expected tcp://HOST:PORT"),
    (["--grid", "q=[1]"], "--grid q=[1]: q: not an axis of"),
    (["--grid", "seed=3"], "--grid seed=3: expected KEY=[value, ...]"),
])
def test_bad_sweep_options_named_in_one_line(cli, tmp_path: Path, args: list[str], message: str) -> None:
    res = cli(["sweep", _sweep(tmp_path, "bad", "lockstep", 1, 3), "--out", tmp_path / "out", *args])
    assert res.returncode == 2 and message in res.stderr and len(res.stderr.strip().splitlines()) == 1, res
    assert not (tmp_path / "out").exists()


@pytest.mark.integration
def test_a_point_that_cannot_fly_fails_alone_and_is_named(cli, tmp_path: Path) -> None:
    """The MPC point's model file does not exist (ModelFileError on the worker); the PID point flies."""
    sweep = tmp_path / "fail.yaml"
    sweep.write_text(f"name: fail\nbase: {REPO_ROOT / 'profiles/step_pid.yaml'}\nmode: lockstep\n"
                     f"set: [duration_s=3, nodes.companion.mpc.model=models/no_such_model.npz]\n"
                     f"grid:\n  nodes.companion.controller: [mpc, pid]\n")
    res = cli(["sweep", sweep, "--out", tmp_path / "out", "--workers", "2"], timeout=120)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "failed: controller=mpc (ModelFileError: model " in res.stdout, res.stdout
    rows = list(csv.DictReader(open(tmp_path / "out" / "fail" / "results.csv")))
    assert [(r["point"], r["verdict"]) for r in rows] == [("controller=mpc", "failed"), ("controller=pid", "marginal")]
    assert "- controller=mpc: ModelFileError" in (tmp_path / "out" / "fail" / "report.md").read_text()
    assert not (tmp_path / "out" / "fail" / "controllermpc").exists()  # a resumed sweep flies it again


def test_study_map_figure(tmp_path: Path) -> None:
    from rig.analysis.study_figures import make_figures
    from rig.analysis.sweep import load_sweep, points

    cfg = load_sweep(REPO_ROOT / "profiles/study_stability_map.yaml",
                     ["nodes.companion.mpc.q=[20,50]", "nodes.companion.ts_s=[0.02,0.03,0.04]",
                      "nodes.companion.emulation.slowdown=[1,40]", "seed=[1,2]"])
    rows = [{**p, "verdict": ["stable", "marginal", "unstable", "failed"][i % 4],
             "deadline_miss_frac": (i % 5) / 4 if i % 4 != 3 else None} for i, p in enumerate(points(cfg))]
    (fig,) = make_figures(cfg, rows, tmp_path)
    assert fig.name == "study_map.png" and fig.stat().st_size > 10_000
