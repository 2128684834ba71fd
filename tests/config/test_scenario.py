"""Scenario validation: bad input is rejected at load, naming the field and the reason."""

from pathlib import Path

import pytest

from codrive_cli.config import ScenarioError, load_scenario, scenario_hash
from support import REPO, tiny_scenario

SCENARIOS = sorted((REPO / "scenarios").rglob("*.yaml"))


@pytest.mark.parametrize("path", [p for p in SCENARIOS if "sweeps" not in p.parts], ids=lambda p: p.name)
def test_shipped_scenarios_validate(path):
    assert load_scenario(path).fleet.size >= 1


def test_paper_settings_have_the_papers_fleet_and_request_counts():
    for setting in ("10x30", "15x30", "15x40", "20x40", "25x40"):
        sc = load_scenario(REPO / "scenarios" / "paper" / f"{setting}.yaml")
        assert f"{sc.fleet.size}x{sc.requests.total}" == setting


@pytest.mark.parametrize("patch, field, reason", [
    ({"fleet": {"size": 3, "colour": "red"}}, "fleet.colour", "unknown key"),
    ({"fleet": {"size": -2}}, "fleet.size", "greater than or equal to 1"),
    ({"map": "no/such/town.xodr"}, "map", "map file not found"),
    ({"dispatcher": {"name": "telepathy"}}, "dispatcher", "unknown dispatcher 'telepathy'"),
    ({"timing": {"horizon_s": 2.05}}, "timing", "horizon_s=2.05 is not a positive multiple of dt=0.1"),
    ({"planner": {"name": "teleport"}}, "planner", "unknown planner 'teleport'"),
    ({"requests": {"per_period": [3, 1]}}, "requests.per_period", "low <= high"),
    ({"vlm": {"api_key_env": "sk-abc-123"}}, "vlm.api_key_env", "NAME of an environment variable"),
    ({"vehicle": {"lateral_grip": 2.0}}, "vehicle", "below lateral_accel_max"),
])
def test_invalid_fields_are_named(write_scenario, patch, field, reason):
    with pytest.raises(ScenarioError) as err:
        load_scenario(write_scenario(tiny_scenario(**patch)))
    fields = [f for f, _ in err.value.problems]
    assert field in fields, err.value.problems
    assert reason in str(err.value)


def test_overrides_are_validated_like_the_file(write_scenario):
    path = write_scenario(tiny_scenario())
    assert load_scenario(path, ["fleet.size=7", "timing.duration_s=20"]).fleet.size == 7
    with pytest.raises(ScenarioError) as err:
        load_scenario(path, ["fleet.size=zero"])
    assert err.value.problems[0][0] == "fleet.size"


def test_hash_ignores_output_settings_but_not_the_seed(write_scenario):
    path = write_scenario(tiny_scenario())
    base = scenario_hash(load_scenario(path))
    assert scenario_hash(load_scenario(path, ["output.dir=elsewhere"])) == base
    assert scenario_hash(load_scenario(path, ["seed=2"])) != base


def test_scenarios_are_frozen(write_scenario):
    sc = load_scenario(write_scenario(tiny_scenario()))
    with pytest.raises(Exception):
        sc.fleet.size = 4


def test_map_paths_resolve_relative_to_the_scenario_file(tmp_path, write_scenario):
    (tmp_path / "maps").mkdir()
    town = tmp_path / "maps" / "town.xodr"
    town.write_text("<OpenDRIVE/>")
    sc = load_scenario(write_scenario(tiny_scenario(map="maps/town.xodr")))
    assert Path(sc.map) == town
