"""The CLI through Typer's runner: success, help with examples, and exit code 2 on bad input."""

import json
import re

import pytest
from typer.testing import CliRunner

from codrive_cli.cli import app
from support import tiny_scenario

runner = CliRunner()


def test_help_shows_examples():
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0 and "Example: codrive run" in result.output
    result = runner.invoke(app, ["run", "--help"])
    assert result.exit_code == 0 and "Example:" in result.output


def test_run_prints_metrics_and_writes_summary(tmp_path, write_scenario):
    path = write_scenario(tiny_scenario(timing={"duration_s": 20.0}))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--no-record", "-q",
                                 "--set", "fleet.size=2"])
    assert result.exit_code == 0, result.output
    assert "response rate" in result.output
    (summary_path,) = (tmp_path / "out").glob("*/summary.json")
    summary = json.loads(summary_path.read_text())
    assert summary["n_vehicles"] == 2
    printed = " ".join(result.output.split())
    for label, key, fmt in (("response rate", "response_rate", "{:.1%}"), ("completion rate", "completion_rate",
                                                                            "{:.1%}"), ("collisions", "collisions", "{}")):
        assert re.search(rf"{label}\W+{re.escape(fmt.format(summary[key]))}", printed)   # the run's metrics


@pytest.mark.parametrize("patch, overrides, field", [
    ({"fleet": {"size": 3, "wings": 2}}, [], "fleet.wings"),
    ({"fleet": {"size": -1}}, [], "fleet.size"),
    ({"map": "missing.xodr"}, [], "map"),
    ({"dispatcher": {"name": "oracle"}}, [], "dispatcher"),
    ({"timing": {"horizon_s": 1.95}}, [], "timing"),
    ({}, ["timing.dt=-0.1"], "timing.dt"),
])
def test_invalid_scenarios_exit_2_naming_the_field(tmp_path, write_scenario, patch, overrides, field):
    path = write_scenario(tiny_scenario(**patch))
    args = ["run", str(path), "--out", str(tmp_path / "out"), "-q"] + [a for o in overrides for a in ("--set", o)]
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert f"{field}:" in result.output
    assert not (tmp_path / "out").exists()  # rejected before any work


def test_malformed_yaml_and_missing_file_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("fleet: [unclosed")
    assert runner.invoke(app, ["run", str(bad)]).exit_code == 2
    assert runner.invoke(app, ["run", str(tmp_path / "nope.yaml")]).exit_code == 2
