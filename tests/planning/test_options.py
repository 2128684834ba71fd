"""Planner options validate at load time: sections of known keys with sane values only, weights as YAML lists, and
a key of the former flat form rejected with its new place (exit 2 through the CLI)."""

import pytest
from pydantic import BaseModel, ValidationError
from typer.testing import CliRunner

from codrive_cli.cli import app
from codrive_cli.config import ScenarioError, load_scenario
from codrive_cli.planning import PLANNER_OPTIONS, make_planner
from codrive_cli.planning.options import FLAT_KEYS, nest_options
from support import tiny_scenario


def test_every_planner_has_options_with_the_authors_weights():
    assert set(PLANNER_OPTIONS) == {"independent", "admm", "centralized"}
    for model in PLANNER_OPTIONS.values():
        assert model().tracking.Q == (1.0, 1.0, 0.0, 0.1) and model().tracking.R == (10.0, 0.1)


def _fields(model: type[BaseModel], prefix=""):
    for name, info in model.model_fields.items():
        yield f"{prefix}{name}", info
        if isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel):
            yield from _fields(info.annotation, f"{prefix}{name}.")


@pytest.mark.parametrize("planner", sorted(PLANNER_OPTIONS))
def test_every_option_is_documented_and_has_a_default(planner):
    for name, info in _fields(PLANNER_OPTIONS[planner]):
        assert info.description, f"{planner}: {name} has no description"
        assert not info.is_required(), f"{planner}: {name} has no default"


def test_nested_sections_from_yaml_are_accepted_and_unknown_or_bad_values_rejected():
    opts = PLANNER_OPTIONS["admm"].model_validate({"tracking": {"Q": [2, 2, 0, 1], "frame": "path"},
                                                   "admm": {"rho": 5, "parallel": "serial"},
                                                   "creep": {"after_s": 4}, "backoff": {"distance_m": 10},
                                                   "safety_net": {"tolerance": 0.1}})
    assert opts.tracking.Q == (2.0, 2.0, 0.0, 1.0) and opts.tracking.path_frame and opts.admm.rho == 5.0
    assert opts.creep.after_s == 4.0 and opts.backoff.distance_m == 10.0 and opts.backoff.after_s is None
    assert opts.safety_net.enabled and opts.safety_net.tolerance == 0.1
    for bad in ({"admm": {"rhoo": 1.0}}, {"admm": {"rho": -1.0}}, {"tracking": {"Q": [1, 1]}},
                {"admm": {"parallel": "gpu"}}, {"admm": {"relaxation": 2.0}}, {"creep": 4.0}, {"hold": {"speed": -1}}):
        with pytest.raises(ValidationError):
            PLANNER_OPTIONS["admm"].model_validate(bad)


def test_make_planner_validates_and_names(vehicle, timing):
    assert make_planner("admm", {"admm": {"rho": 3.0}}, vehicle, timing).name == "admm"
    assert make_planner("independent", PLANNER_OPTIONS["independent"](), vehicle, timing).name == "independent"
    with pytest.raises(ValueError, match="unknown planner"):
        make_planner("magic", {}, vehicle, timing)
    with pytest.raises(ValidationError):
        make_planner("independent", {"admm": {"rho": 1.0}}, vehicle, timing)


@pytest.mark.parametrize("planner", sorted(FLAT_KEYS))
def test_every_flat_key_is_rejected_naming_its_new_place_which_takes_its_value(planner):
    model = PLANNER_OPTIONS[planner]
    defaults = model().model_dump()
    for old, place in FLAT_KEYS[planner].items():
        section, field = place.split(".")
        value = defaults[section][field]
        with pytest.raises(ValidationError, match=f"planner.options.{old} is now planner.options.{place}"):
            model.model_validate({old: value})
        assert getattr(getattr(model.model_validate(nest_options(planner, {old: value})), section), field) == value


def test_nest_options_rewrites_the_flat_form_into_sections_and_keeps_sections():
    flat = {"Q": [1, 1, 20, 2], "creep_after_s": 4.0, "backoff_m": 10.0, "group_conflicts": True,
            "safety_net": {"tolerance": 0.1}, "admm": {"rho": 5.0}, "pair_cutoff": 12.0}
    assert nest_options("admm", flat) == {"tracking": {"Q": [1, 1, 20, 2]}, "creep": {"after_s": 4.0},
                                          "backoff": {"distance_m": 10.0}, "group_conflicts": {"enabled": True},
                                          "safety_net": {"tolerance": 0.1}, "admm": {"rho": 5.0, "pair_cutoff": 12.0}}
    assert nest_options("centralized", {"pair_cutoff": 12.0}) == {"ipopt": {"pair_cutoff": 12.0}}


def test_a_flat_key_in_a_scenario_file_is_named_with_its_new_place(write_scenario):
    path = write_scenario(tiny_scenario(planner={"name": "admm", "options": {"creep_after_s": 4.0}}))
    with pytest.raises(ScenarioError, match=r"planner.options.creep_after_s is now planner.options.creep.after_s"):
        load_scenario(path)
    assert load_scenario(path, ["planner.options={creep: {after_s: 4.0}}"]).planner.options["creep"]["after_s"] == 4.0


@pytest.mark.parametrize("override, old, place", [
    ("planner.options.creep_after_s=4.0", "creep_after_s", "creep.after_s"),
    ("planner.options.backoff_m=10", "backoff_m", "backoff.distance_m"),
    ("planner.options.Q=[1, 1, 20, 2]", "Q", "tracking.Q"),
    ("planner.options.safety_net=false", "safety_net", "safety_net.enabled"),
])
def test_a_flat_key_through_set_exits_2_naming_its_new_place(tmp_path, write_scenario, override, old, place):
    out = tmp_path / "out"
    path = write_scenario(tiny_scenario(planner={"name": "admm"}))
    result = CliRunner().invoke(app, ["run", str(path), "--out", str(out), "--no-record", "-q", "--set", override])
    assert result.exit_code == 2, result.output
    assert f"planner.options.{old} is now planner.options.{place}" in " ".join(result.output.split())
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert not out.exists()
