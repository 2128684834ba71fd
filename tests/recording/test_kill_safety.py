"""A run killed with SIGKILL leaves an .rrd that rerun verifies and reads back, and readable partial tables."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from codrive_cli.io.stream import read_table
from rrd_reader import Recording
from support import tiny_scenario


def _rerun() -> str:
    return str(Path(sys.executable).with_name("rerun"))


def test_sigkill_mid_run_leaves_a_verifiable_rrd_and_readable_parts(tmp_path):
    data = tiny_scenario(fleet={"size": 6}, requests={"total": 40, "origin_distance": [15, 400]},
                         timing={"duration_s": 3000.0}, output={"record": True, "save_images": False})
    scenario = tmp_path / "long.yaml"
    scenario.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    env = {**os.environ, "RERUN_ANALYTICS": "false"}
    proc = subprocess.Popen([str(Path(sys.executable).with_name("codrive")), "run", str(scenario), "--out", str(out),
                             "-q"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        parts = None
        while time.monotonic() < deadline:   # wait until two parts of steps exist: the run is well under way
            found = list(out.glob("*/steps.parquet.parts/part-*.parquet"))
            if len(found) >= 2 and list(out.glob("*/episode.rrd")):
                parts = found
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.5)
        assert parts, "the run never wrote two parts of its step table"
        time.sleep(2.5)   # past the recorder's 2-s flush period, so the .rrd holds steps
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    run_dir = next(out.iterdir())
    assert not (run_dir / "summary.json").exists()
    steps = read_table(run_dir / "steps.parquet")
    assert len(steps) >= 2 and steps["t"].is_monotonic_increasing
    trajectories = read_table(run_dir / "trajectories.parquet")
    assert len(trajectories) and set(trajectories["vehicle"]) <= set(range(6))
    events = (run_dir / "events.jsonl").read_text().splitlines()
    assert all(json.loads(line) for line in events)   # every complete line parses
    rrd = run_dir / "episode.rrd"
    # a killed stream lacks only the footer (the index written at close): rerun loads and verifies the rest
    check = subprocess.run([_rerun(), "rrd", "verify", "--check-footers", "false", str(rrd)], capture_output=True,
                           text=True, env=env)
    assert check.returncode == 0, check.stderr
    recording = Recording(rrd)
    assert {f"/world/vehicles/{v}" for v in range(6)} <= recording.entities("/world/vehicles/")
    times = [t for b in recording.batches["/world/vehicles/0"] for t in b.column("sim_time").to_pylist()]
    assert len(times) >= 10   # poses of many steps reached the disk before the kill
