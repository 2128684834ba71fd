"""Where sweep runs execute: a local process pool (default), Ray, or inline in this process (debugging).

Every executor calls `execute_run` once per pending run and reports each `Outcome` to `on_done` in the
calling process as runs finish. `execute_run` never raises for a failing episode: it writes failed.json.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from codrive_cli.sim.identity import run_id
from codrive_cli.sweep.index import DONE, FAILED, record_failure, run_status

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
PR_SET_PDEATHSIG = 1   # prctl(2): the signal a process gets when its parent dies (Linux)
WATCH_S = 0.5          # how often a worker without PR_SET_PDEATHSIG looks for its parent [s]


@dataclass(frozen=True)
class Outcome:
    run_id: str
    status: str          # DONE | FAILED
    error: str | None
    wall_s: float


def execute_run(scenario, out_dir: str, workdir: str | None = None) -> Outcome:
    """Run one episode into <out_dir>/<run_id>/, from scratch; a raised exception becomes <run>/failed.json.

    workdir: the sweep's working directory, so that relative map / csv paths resolve as they did when the
    sweep was expanded (Ray workers start elsewhere).
    """
    if workdir and Path(workdir).is_dir():
        os.chdir(workdir)
    rid = run_id(scenario)
    run_dir = Path(out_dir) / rid
    if run_status(run_dir) == DONE:   # finished meanwhile (an overlapping sweep)
        return Outcome(rid, DONE, None, 0.0)
    shutil.rmtree(run_dir, ignore_errors=True)  # what an interrupted or failed attempt left
    start = time.perf_counter()
    try:
        from codrive_cli.sim.episode import run_episode

        run_episode(scenario, out_dir=Path(out_dir))
    except Exception as exc:  # noqa: BLE001 - any failure of one run is recorded, the sweep goes on
        return Outcome(rid, FAILED, record_failure(run_dir, rid, scenario, exc), time.perf_counter() - start)
    return Outcome(rid, DONE, None, time.perf_counter() - start)


def _lost(run, out: Path, exc: BaseException) -> Outcome:
    """A run whose worker died without reporting (killed, out of memory): recorded as failed here."""
    return Outcome(run.run_id, FAILED, record_failure(out / run.run_id, run.run_id, run.scenario, exc), 0.0)


def _start_worker(parent: int) -> None:
    """Pool initializer: one core per episode, and a worker that ends with the sweep `parent` (its pid)."""
    for name in THREAD_VARIABLES:   # numeric libraries must not start a thread per core in each worker
        os.environ.setdefault(name, "1")
    _end_with_parent(parent)


def _end_with_parent(parent: int) -> None:
    """A sweep killed outright (SIGKILL, out of memory) cannot stop its workers: they would go on running
    their episodes, and a resumed sweep would redo those runs in the same folders beside them. On Linux the
    kernel kills the worker the moment its parent dies (PR_SET_PDEATHSIG), before it can write another file;
    elsewhere a thread ends it within WATCH_S of the parent's death."""
    if not (sys.platform.startswith("linux") and _kill_me_with_parent()):
        threading.Thread(target=_watch_parent, args=(parent,), name="watch-sweep", daemon=True).start()
    if os.getppid() != parent:   # the sweep died before the above took hold
        os._exit(1)


def _kill_me_with_parent() -> bool:
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_S)
    os._exit(1)


OnDone = Callable[[object, Outcome], None]


def run_inline(runs, out: Path, on_done: OnDone, **_) -> None:
    for run in runs:
        on_done(run, execute_run(run.scenario, str(out)))


def run_local(runs, out: Path, on_done: OnDone, jobs: int | None = None, **_) -> None:
    """A pool of `jobs` fresh ("spawn") processes, each running one episode at a time, none outliving this one."""
    if not runs:
        return
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(runs)))
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_start_worker, initargs=(os.getpid(),))
    try:
        futures = {pool.submit(execute_run, run.scenario, str(out), os.getcwd()): run for run in runs}
        for future in as_completed(futures):
            run = futures[future]
            try:
                outcome = future.result()
            except Exception as exc:  # noqa: BLE001 - BrokenProcessPool and the like
                outcome = _lost(run, out, exc)
            on_done(run, outcome)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def run_ray(runs, out: Path, on_done: OnDone, address: str | None = None, **_) -> None:
    """One Ray task (1 CPU) per run, on the cluster at `address` or on a local Ray started here.

    On a cluster, `out` must be a shared file system and codrive installed on every node. A Ray already
    initialised by the caller is used as it is.
    """
    try:
        import ray
    except ImportError:
        from codrive_cli.sweep.spec import SweepError

        raise SweepError("the ray executor needs Ray: pip install 'codrive[ray]'") from None
    if not runs:
        return
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=0)(execute_run)
    pending = {task.remote(run.scenario, str(out), os.getcwd()): run for run in runs}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                run = pending.pop(ref)
                try:
                    outcome = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a worker that died
                    outcome = _lost(run, out, exc)
                on_done(run, outcome)
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


EXECUTORS = {"local": run_local, "ray": run_ray, "inline": run_inline}
