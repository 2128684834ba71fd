"""Crash-safe episodes: an exception or a SIGKILL mid-run leaves readable, partial results."""

from __future__ import annotations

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

from codrive_cli.config import validate
from codrive_cli.dispatch.base import Decision
from codrive_cli.io.stream import read_table
from codrive_cli.sim.episode import run_episode
from support import tiny_scenario


class BrokenPolicy:
    """A user policy that fails at its third decision (a bug in a plug-in must not lose the run)."""

    name, default_distance = "broken", "euclidean"

    def __init__(self):
        self.calls = 0

    def decide(self, ctx):
        self.calls += 1
        if self.calls == 3:
            raise RuntimeError("policy bug at the third decision")
        return Decision(pairs=((int(ctx.free_ids[0]), int(ctx.request_ids[0])),), policy=self.name)


def test_an_exception_mid_run_writes_failed_status_error_and_partial_tables(tmp_path):
    sc = validate(tiny_scenario(requests={"total": 8, "initial": 1, "per_period": [1, 1]},
                                timing={"duration_s": 60.0, "request_period_s": 2.0}))
    with pytest.raises(RuntimeError, match="third decision"):
        run_episode(sc, out_dir=tmp_path, dispatcher=BrokenPolicy())
    run_dir = next(tmp_path.iterdir())
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "failed" and "third decision" in summary["error"]
    assert "RuntimeError: policy bug" in (run_dir / "error.txt").read_text()
    steps = pd.read_parquet(run_dir / "steps.parquet")
    # decisions run every 2 s from t = 0: the third is at t = 4 s, after 40 steps
    assert len(steps) == 40 and steps["t"].iloc[-1] == pytest.approx(4.0)
    assert summary["sim_time_s"] == pytest.approx(4.0)
    trajectories = pd.read_parquet(run_dir / "trajectories.parquet")
    assert len(trajectories) == 40 * sc.fleet.size
    decisions = [json.loads(line) for line in (run_dir / "decisions.jsonl").read_text().splitlines()]
    assert len(decisions) == 2 and all(len(d["pairs"]) == 1 for d in decisions)
    requests = pd.read_parquet(run_dir / "requests.parquet")
    assert (requests["state"] != "waiting").sum() >= 2
