"""Sweeps run real (tiny) episodes on local processes, on Ray, inline; they resume after kill -9."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from support import REPO, tiny_scenario

from codrive_cli.sweep import expand, load_sweep, run_sweep

GRID = {"methods": ["distance_first", "fcfs"], "grid": {"fleet.size": [2, 3]}, "seeds": 2}   # 2 x 2 x 2


@pytest.fixture
def make_sweep(tmp_path, write_scenario):
    write_scenario(tiny_scenario(timing={"duration_s": 20.0}), "tiny.yaml")

    def make(**spec) -> Path:
        path = tmp_path / "sweep.yaml"
        path.write_text(yaml.safe_dump({"base": "tiny.yaml", "out": str(tmp_path / "out"), **spec}))
        return path

    return make


def run_folders(out: Path) -> set[str]:
    return {p.name for p in out.iterdir() if p.is_dir()}


def check_complete(path: Path) -> list:
    """Every planned run finished exactly once, with the parameters it was planned with."""
    runs = expand(load_sweep(path))
    out = load_sweep(path).out
    assert run_folders(out) == {r.run_id for r in runs}
    for r in runs:
        summary = json.loads((out / r.run_id / "summary.json").read_text())
        assert (summary["run_id"], summary["dispatcher"], summary["n_vehicles"], summary["seed"]) == \
            (r.run_id, r.method, r.params["fleet.size"], r.seed)
        assert not (out / r.run_id / "failed.json").exists()
    index = pd.read_csv(out / "runs.csv")
    assert sorted(index["run_id"]) == sorted(r.run_id for r in runs)
    assert set(index["status"]) == {"done"}
    assert json.loads((out / "sweep.json").read_text())["counts"] == {"done": len(runs), "failed": 0, "pending": 0}
    return runs


def test_local_processes_run_the_grid_and_a_rerun_skips_it(make_sweep):
    path = make_sweep(**GRID)
    result = run_sweep(load_sweep(path), executor="local", jobs=2, progress=False)
    assert (result.total, result.skipped, result.done, result.failed) == (8, 0, 8, {})
    runs = check_complete(path)
    stamps = {r.run_id: (result.out / r.run_id / "summary.json").stat().st_mtime_ns for r in runs}
    again = run_sweep(load_sweep(path), executor="local", jobs=2, progress=False)
    assert (again.skipped, again.done) == (8, 0)
    assert stamps == {r.run_id: (result.out / r.run_id / "summary.json").stat().st_mtime_ns for r in runs}


def test_a_failing_run_is_recorded_and_the_others_finish(make_sweep, tmp_path):
    broken = tmp_path / "broken.xodr"
    broken.write_text("this is not OpenDRIVE")
    path = make_sweep(grid={"map": ["builtin:default", str(broken)]}, seeds=[0, 1])
    runs = expand(load_sweep(path))
    bad = {r.run_id for r in runs if r.params["map"] == str(broken)}
    result = run_sweep(load_sweep(path), executor="local", jobs=2, progress=False)
    assert set(result.failed) == bad and result.done == 2 and not result.complete
    for rid in bad:
        failure = json.loads((result.out / rid / "failed.json").read_text())
        assert failure["run_id"] == rid and failure["error"] == result.failed[rid]
        assert "Traceback" in failure["traceback"] and "load_network" in failure["traceback"]
        assert not (result.out / rid / "summary.json").exists()
    index = pd.read_csv(result.out / "runs.csv").set_index("run_id")
    assert (index.loc[sorted(bad), "status"] == "failed").all()
    assert index.loc[sorted(bad), "error"].str.len().gt(0).all()
    retry = run_sweep(load_sweep(path), executor="inline", progress=False)   # failed runs are retried
    assert (retry.skipped, retry.done, set(retry.failed)) == (2, 0, bad)


def test_kill_9_half_way_then_rerun_completes_every_run_once(make_sweep):
    path = make_sweep(**GRID)
    out = load_sweep(path).out
    code = ("from codrive_cli.sweep import load_sweep, run_sweep; "
            f"run_sweep(load_sweep({str(path)!r}), executor='local', jobs=1, progress=False)")
    sweep = subprocess.Popen([sys.executable, "-c", code], cwd=str(REPO), start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

    def finished() -> set[str]:
        return {p.parent.name for p in out.glob("*/summary.json")} if out.exists() else set()

    deadline = time.monotonic() + 120
    while len(finished()) < 2 and sweep.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(sweep.pid, signal.SIGKILL)            # the sweep and its worker, mid-run
    sweep.wait()
    before = finished()
    assert 2 <= len(before) < 8, f"the sweep was not caught half-way: {len(before)} runs finished"
    stamps = {rid: (out / rid / "summary.json").stat().st_mtime_ns for rid in before}
    result = run_sweep(load_sweep(path), executor="local", jobs=2, progress=False)
    assert (result.skipped, result.done, result.failed) == (len(before), 8 - len(before), {})
    check_complete(path)
    assert stamps == {rid: (out / rid / "summary.json").stat().st_mtime_ns for rid in before}


@pytest.mark.slow
def test_ray_runs_the_grid(make_sweep):
    ray = pytest.importorskip("ray")
    path = make_sweep(**GRID)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    try:
        result = run_sweep(load_sweep(path), executor="ray", progress=False)
    finally:
        ray.shutdown()
    assert (result.total, result.done, result.failed) == (8, 8, {})
    check_complete(path)


class FailingPolicy:
    """A plug-in policy with a bug: the episode raises mid-run and keeps its partial results (status failed)."""

    name, default_distance = "failing", "euclidean"

    def decide(self, ctx):
        raise RuntimeError("policy bug")


def test_a_run_the_episode_marked_failed_is_reported_and_retried(make_sweep):
    from codrive_cli.sim.episode import run_episode
    from codrive_cli.sweep import plan
    from codrive_cli.sweep.index import FAILED

    path = make_sweep(methods=["fcfs"], seeds=[0, 1])
    spec = load_sweep(path)
    first, second = expand(spec)
    with pytest.raises(RuntimeError, match="policy bug"):   # what a crash inside the episode leaves behind
        run_episode(first.scenario, out_dir=spec.out.resolve(), dispatcher=FailingPolicy())
    summary = json.loads((spec.out / first.run_id / "summary.json").read_text())
    assert summary["status"] == "failed"
    _, status = plan(spec)
    assert status == {first.run_id: FAILED, second.run_id: "pending"}
    result = run_sweep(spec, executor="inline", progress=False)
    assert (result.skipped, result.done, result.failed) == (0, 2, {})   # the failed run was retried
    assert json.loads((spec.out / first.run_id / "summary.json").read_text())["status"] != "failed"
    assert not (spec.out / first.run_id / "error.txt").exists()
    again = run_sweep(spec, executor="inline", progress=False)
    assert (again.skipped, again.done) == (2, 0)
