"""A whole episode recorded: VLM dispatch and VLM grouping against the local stub model (the network edge)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rrd_reader import Recording
from support import tiny_scenario

from codrive_cli.config import validate
from codrive_cli.sim.episode import run_episode
from codrive_cli.vlm.stub_server import StubVLMServer, reverse_order_reply

KEY_ENV = "CODRIVE_TEST_RECORDING_KEY"


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    with pytest.MonkeyPatch.context() as env, StubVLMServer(reverse_order_reply) as server:
        env.setenv(KEY_ENV, "sk-test")
        scenario = validate(tiny_scenario(
            timing={"duration_s": 20.0}, dispatcher={"name": "vlm"}, planner={"name": "admm", "grouping": "vlm"},
            vlm={"model": "openai/stub", "api_base": server.api_base, "api_key_env": KEY_ENV, "retries": 0,
                 "backoff_s": 0.0, "timeout_s": 10.0, "image_px": [320, 240]},
            output={"record": True, "save_images": True, "dir": str(out)}))
        result = run_episode(scenario)
    dialogues = [json.loads(line) for line in (result.run_dir / "dialogues.jsonl").read_text().splitlines()]
    return scenario, result, dialogues, Recording(result.run_dir / "episode.rrd")


def test_the_recording_holds_every_vehicle_step_and_scalar(episode):
    scenario, result, _, recording = episode
    steps = scenario.timing.steps(scenario.timing.duration_s)
    assert result.summary["recording"] == "episode.rrd"
    assert recording.entities("/world/vehicles/") == {f"/world/vehicles/{i}" for i in range(scenario.fleet.size)}
    for i in range(scenario.fleet.size):
        assert recording.rows[(f"/world/vehicles/{i}", False)] == steps
    for name in ("response_rate", "completion_rate", "min_gap"):
        assert recording.rows[(f"/metrics/{name}", False)] == steps
    replans = steps // scenario.timing.replan_steps
    assert recording.rows[("/world/plans", False)] == replans
    assert recording.rows[("/planner/n_subgraphs", False)] == replans
    assert recording.entities("/world/routes/")                                  # A* routes were drawn


def test_one_document_per_vlm_call_and_one_image_per_dispatch(episode):
    _, _, dialogues, recording = episode
    calls = {kind: [d for d in dialogues if d["kind"] == kind] for kind in ("dispatch", "grouping")}
    assert calls["dispatch"] and calls["grouping"]
    assert recording.rows[("/dialogue/dispatch", False)] == len(calls["dispatch"])
    assert recording.rows[("/dialogue/grouping", False)] == len(calls["grouping"])
    assert recording.rows[("/bev/dispatch", False)] == len(calls["dispatch"])
    assert recording.rows[("/bev/grouping", False)] == sum(len(d["images"]) for d in calls["grouping"])
    first = str(recording.column("/dialogue/dispatch", "TextDocument:text")[0])
    assert "Pairing in reverse order." in first and "sk-test" not in first


def test_rerun_verifies_the_episode_file(episode):
    _, result, _, _ = episode
    rerun = Path(sys.executable).with_name("rerun")
    check = subprocess.run([str(rerun), "rrd", "verify", str(result.run_dir / "episode.rrd")], capture_output=True,
                           text=True, env={"RERUN_ANALYTICS": "false", "PATH": "/usr/bin:/bin"})
    assert check.returncode == 0, check.stderr
