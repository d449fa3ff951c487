"""Where a sweep's points fly: in this process, on an embedded Dask `LocalCluster`, or on a
Dask cluster (`--scheduler tcp://HOST:8786`).

The executor knows nothing about how a point is flown: each task calls `fly_task`, which
calls one function (the sweep's `fly_point`) on a resolved profile in a temporary
folder of the machine that runs it, and sends the folder back as tar bytes; the client
unpacks it under the sweep's out dir (`unpack`). No shared file system is assumed.

- Real-time points ask for the worker resource `realtime=1`. A machine that takes real-time
  points runs one worker offering it (`dask worker ... --nthreads 1 --resources realtime=1`),
  so a real-time point never shares its machine with another point. Without a scheduler a
  real-time sweep flies in this process, one point at a time.
- A worker that dies mid-point costs that point only: the scheduler runs it again on
  another worker (up to `distributed.scheduler.allowed-failures` times, default 3). Every
  start is logged as a Dask event (topic `rig-sweep-<id>`), so the client knows which
  points were flown more than once and on which workers.
"""

from __future__ import annotations

import fcntl
import hashlib
import io
import json
import logging
import os
import shutil
import socket
import tarfile
import tempfile
import time
import traceback
import uuid
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig.errors import RigError
from rig.paths import REPO_ROOT
from rig.sysinfo import git_commit

LOCAL = "local"
"""The worker name recorded for points flown in this process (`--workers 1`)."""


QUIET_WORKERS = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "5s"}
"""The embedded cluster's housekeeping, thinned: Dask's statistical profiler samples every
thread's stack every 10 ms and its event loop ticks every 20 ms, which cost a lockstep flight
(pure Python, one thread) 20-30 % more CPU in a worker than in this process (measured)."""


@dataclass
class Task:
    index: int
    dirname: str  # the point's folder name under the sweep's out dir
    profile: Any  # rig.profile.Profile, resolved on the client
    mode: str  # lockstep | realtime


@dataclass
class Outcome:
    task: Task
    result: dict[str, Any] | None = None  # fly_task's return value
    error: str = ""  # why the point could not be flown (the task raised, or its worker kept dying)
    detail: str = ""  # the traceback, if any


def _worker_address() -> str:
    try:
        from distributed import get_worker  # noqa: PLC0415 - only inside a Dask worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return LOCAL


def _prepare_lock() -> Path:
    key = hashlib.sha256(str(REPO_ROOT).encode()).hexdigest()[:12]
    return Path(tempfile.gettempdir()) / f"hitl-rig-prepare-{key}.lock"


def fly_task(task: Task, topic: str, fly: Callable[..., dict[str, Any]],
             prepare: Callable[[Any, Callable[[str], None]], None]) -> dict[str, Any]:
    """Fly one point here (a Dask worker, or this process) and return its folder as tar bytes.
    `prepare(profile, say)` runs first, one task of this machine at a time (it builds models)."""
    address = _worker_address()
    start = {"index": task.index, "worker": address,
             "host": socket.gethostname(), "pid": os.getpid()}
    if address != LOCAL:
        from distributed import get_worker  # noqa: PLC0415 - only inside a Dask worker

        get_worker().log_event(topic, start)
    log: list[str] = []
    affinity = os.sched_getaffinity(0)  # an emulated companion pins the thread that runs it
    t0 = time.monotonic()
    try:
        with tempfile.TemporaryDirectory(prefix="rig-sweep-") as tmp:
            run_dir = Path(tmp) / task.dirname
            # several workers of one machine share its models/: build a missing model once
            with open(_prepare_lock(), "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                prepare(task.profile, log.append)
            summary = fly(task.profile, task.mode, run_dir, log.append)
            buf = io.BytesIO()
            with tarfile.open(fileobj=buf, mode="w") as tar:
                tar.add(run_dir, arcname=".")
    finally:
        os.sched_setaffinity(0, affinity)
    return {**start, "summary": summary, "tar": buf.getvalue(), "wall_s": time.monotonic() - t0, "log": log}


def unpack(result: dict[str, Any], run_dir: Path, execution: dict[str, Any]) -> None:
    """Write a finished point's folder at run_dir, whole or not at all (resume reads it)."""
    part = run_dir.with_name("." + run_dir.name + ".part")
    shutil.rmtree(part, ignore_errors=True)
    part.mkdir(parents=True)
    with tarfile.open(fileobj=io.BytesIO(result["tar"]), mode="r") as tar:
        tar.extractall(part, filter="data")
    summary = result["summary"]
    if "recording" in summary:  # it was flown in a temporary folder, maybe on another machine
        summary["recording"] = str(run_dir / Path(summary["recording"]).name)
    (part / "summary.json").write_text(json.dumps(summary, indent=2))
    (part / "execution.json").write_text(json.dumps(execution, indent=2))
    shutil.rmtree(run_dir, ignore_errors=True)
    os.replace(part, run_dir)


class SerialExecutor:
    """`--workers 1`: the points one after another in this process."""

    description = "this process"

    def __init__(self, fly: Callable[..., dict[str, Any]], prepare: Callable[..., None]) -> None:
        self.fly, self.prepare = fly, prepare
        self.queue: list[Task] = []
        self.notes: list[str] = []
        self.on_start: Callable[[dict[str, Any], list[str]], None] = lambda _e, _s: None

    def submit(self, task: Task) -> None:
        self.queue.append(task)

    def outcomes(self) -> Iterator[Outcome]:
        while self.queue:
            task = self.queue.pop(0)
            self.on_start({"index": task.index, "worker": LOCAL}, [LOCAL])
            try:
                yield Outcome(task, fly_task(task, "", self.fly, self.prepare))
            except Exception as exc:  # noqa: BLE001 - a point that cannot fly fails alone, as on Dask
                yield Outcome(task, error=f"{type(exc).__name__}: {exc}", detail=traceback.format_exc())

    def starts(self) -> dict[int, list[str]]:
        return {}

    def close(self) -> None:
        pass


class DaskExecutor:
    """The points as Dask tasks, on an embedded LocalCluster or on `scheduler`'s workers."""

    def __init__(self, fly: Callable[..., dict[str, Any]], prepare: Callable[..., None], *, workers: int,
                 scheduler: str | None, realtime: bool) -> None:
        import dask  # noqa: PLC0415 - heavy, only for Dask runs
        from distributed import Client, LocalCluster, as_completed  # noqa: PLC0415 - heavy, only for Dask runs

        self.fly, self.prepare = fly, prepare
        self.realtime = realtime
        self.topic = f"rig-sweep-{uuid.uuid4().hex[:8]}"
        self.cluster = None
        self.notes: list[str] = []
        self.on_start: Callable[[dict[str, Any], list[str]], None] = lambda _e, _s: None
        self._starts: dict[int, list[str]] = defaultdict(list)  # point index -> its workers
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=15)
            except (OSError, TimeoutError) as exc:
                raise RigError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
            self.description = f"the cluster at {scheduler}"
        else:
            # Lockstep points only (a real-time sweep without a scheduler flies in this
            # process, one point at a time). Everything listens on loopback only; no dashboard.
            n = workers
            with dask.config.set(QUIET_WORKERS):  # the worker processes take the config along
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                            dashboard_address=None, silence_logs=logging.CRITICAL,
                                            # its HTTP server (health, metrics; no dashboard) on any free port
                                            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
            self.client = Client(self.cluster)
            self.description = f"an embedded Dask LocalCluster of {n} worker process{'es' if n > 1 else ''}"
        self._check_workers(scheduler)
        self.client.subscribe_topic(self.topic, self._event)
        self.futures: dict[Any, Task] = {}
        self.ac = as_completed()

    def _check_workers(self, scheduler: str | None) -> None:
        if not scheduler:
            return
        try:
            self.client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            self.close()
            raise RigError(f"--scheduler {scheduler}: no worker joined in 60 s (start one with "
                           f"`dask worker {scheduler} --nthreads 1`)") from None
        workers = self.client.scheduler_info()["workers"].values()
        mine = git_commit()
        other = sorted({c for c in self.client.run(git_commit).values() if c != mine})
        if other:  # a task is this checkout's code run by the worker's checkout: say so
            self.notes.append(f"warning: workers run rig commit(s) {', '.join(other)}, this client {mine}")
        if self.realtime and not any(w.get("resources", {}).get("realtime", 0) >= 1 for w in workers):
            self.close()
            raise RigError(f"--scheduler {scheduler}: a real-time sweep needs a worker offering the realtime "
                           f"resource (`dask worker {scheduler} --nthreads 1 --resources realtime=1`)")

    def _event(self, event: Any) -> None:
        msg = event[1] if isinstance(event, tuple) else event
        starts = self._starts[msg["index"]]
        starts.append(msg["worker"])
        self.on_start(msg, list(starts))

    def submit(self, task: Task) -> None:
        fut = self.client.submit(fly_task, task, self.topic, self.fly, self.prepare, pure=False,
                                 key=f"rig-point-{task.index}-{uuid.uuid4().hex[:6]}",
                                 resources={"realtime": 1} if self.realtime else None)
        self.futures[fut] = task
        self.ac.add(fut)

    def outcomes(self) -> Iterator[Outcome]:
        for fut in self.ac:
            task = self.futures.pop(fut)
            if fut.status == "finished":
                yield Outcome(task, fut.result())
            else:  # the task raised, its workers kept dying (KilledWorker), or it was cancelled
                try:
                    exc, tb = fut.exception(), fut.traceback()
                except Exception as why:  # noqa: BLE001 - CancelledError and the like
                    exc, tb = why, None
                yield Outcome(task, error=f"{type(exc).__name__}: {exc}",
                              detail="".join(traceback.format_exception(type(exc), exc, tb)))
            fut.release()

    def starts(self) -> dict[int, list[str]]:
        """Every start seen so far, per point, from the scheduler's event log (the source of truth)."""
        out: dict[int, list[str]] = defaultdict(list)
        for _t, msg in self.client.get_events(self.topic):
            out[msg["index"]].append(msg["worker"])
        return out

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(fly: Callable[..., dict[str, Any]], prepare: Callable[..., None], *, workers: int,
                  scheduler: str | None, realtime: bool) -> SerialExecutor | DaskExecutor:
    if scheduler is None and (workers == 1 or realtime):
        return SerialExecutor(fly, prepare)  # nothing to share out: no cluster, no worker processes
    return DaskExecutor(fly, prepare, workers=workers, scheduler=scheduler, realtime=realtime)

