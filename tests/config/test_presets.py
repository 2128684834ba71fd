"""Presets: a named bundle filled in under the scenario file, which the file and then --set override."""

import pytest
import yaml

from codrive_cli.config import ScenarioError, load_scenario, scenario_hash, validate
from codrive_cli.config.presets import PRESETS, deep_merge, preset_settings
from support import REPO, tiny_scenario

CITY = preset_settings("city")


def admm_scenario(**sections) -> dict:
    data = tiny_scenario(**sections)
    data["planner"] = {"name": "admm", **sections.get("planner", {})}   # the city options are admm's
    return data


def leaves(data: dict, prefix: str = ""):
    for key, value in data.items():
        if isinstance(value, dict):
            yield from leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def test_city_preset_fills_in_its_bundle(write_scenario):
    paper = load_scenario(write_scenario(admm_scenario()))
    city = load_scenario(write_scenario(admm_scenario(preset="city")))
    assert city.preset == "city" and paper.preset == "paper"
    filled = city.model_dump(mode="json")
    assert [key for key, value in leaves(CITY) if get_raw(filled, key) != value] == []
    assert paper.fleet.wait_at == "lane" and paper.planner.options == {}
    assert city.fleet.size == paper.fleet.size == 3  # what the bundle does not name stays the file's


def test_the_scenario_overrides_the_preset_key_by_key(write_scenario):
    sc = load_scenario(write_scenario(admm_scenario(
        preset="city", fleet={"size": 3, "wait_at": "lane"}, planner={"options": {"tracking": {"Q": [1, 1, 0, 0.1]}}})))
    assert sc.fleet.wait_at == "lane" and sc.planner.options["tracking"]["Q"] == [1, 1, 0, 0.1]
    assert sc.planner.options["group_conflicts"]["enabled"] is True and sc.vehicle.lateral_grip == 7.0  # the rest stays


def test_set_overrides_the_scenario_and_can_choose_the_preset(write_scenario):
    path = write_scenario(admm_scenario(preset="city", fleet={"size": 3, "wait_at": "lane"}))
    assert load_scenario(path, ["fleet.wait_at=kerb"]).fleet.wait_at == "kerb"
    assert load_scenario(path, ["vehicle.lateral_grip=null"]).vehicle.lateral_grip is None
    paper_file = write_scenario(admm_scenario(), "paper.yaml")
    assert load_scenario(paper_file, ["preset=city"]).following.mode == "leader"
    assert load_scenario(path, ["preset=paper"]).following.mode == "none"


def test_another_planner_gets_none_of_the_presets_planner_options(write_scenario):
    """The city options are the cooperative planner's; `independent` takes none of them (nor would it accept them)."""
    sc = load_scenario(write_scenario(tiny_scenario(preset="city")))   # tiny_scenario names `independent`
    assert sc.planner.name == "independent" and sc.planner.options == {}
    assert sc.following.mode == "leader"   # the rest of the bundle still applies
    admm = load_scenario(write_scenario(tiny_scenario(preset="city")), ["planner.name=admm"])
    assert admm.planner.options["group_conflicts"]["enabled"] is True


def test_paper_preset_is_the_schemas_defaults(write_scenario):
    data = admm_scenario()
    assert preset_settings("paper") == {}
    assert validate({**data, "preset": "paper"}) == validate(data)


def test_unknown_preset_names_the_field_and_the_known_ones(write_scenario):
    with pytest.raises(ScenarioError) as err:
        load_scenario(write_scenario(tiny_scenario(preset="suburb")))
    assert err.value.problems == [("preset", "unknown preset 'suburb'; known: paper, city")]


def test_the_hash_sees_the_settings_not_the_presets_name(write_scenario):
    spelled_out = deep_merge(CITY, admm_scenario())
    with_preset = admm_scenario(preset="city")
    assert scenario_hash(validate(with_preset)) == scenario_hash(validate(spelled_out))
    assert scenario_hash(validate(with_preset)) != scenario_hash(validate(admm_scenario()))


def test_deep_merge_merges_mappings_and_replaces_everything_else():
    base = {"a": {"b": 1, "c": [1, 2]}, "d": 1}
    assert deep_merge(base, {"a": {"c": [3]}, "e": None}) == {"a": {"b": 1, "c": [3]}, "d": 1, "e": None}
    assert base == {"a": {"b": 1, "c": [1, 2]}, "d": 1}   # not modified


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_is_a_partial_scenario(name):
    assert validate({"preset": name}).preset == name


@pytest.mark.parametrize("path", sorted((REPO / "scenarios" / "city").glob("*.yaml")), ids=lambda p: p.name)
def test_city_scenarios_use_the_preset_instead_of_copies(path):
    raw = yaml.safe_load(path.read_text())
    assert raw["preset"] == "city"
    copies = [key for key, value in leaves(CITY) if get_raw(raw, key) == value]
    assert copies == [], f"{path.name} restates the city preset's {copies}"


def get_raw(data: dict, dotted: str):
    for part in dotted.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data
