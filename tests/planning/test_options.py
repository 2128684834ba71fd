"""Planner options validate at load time: known keys with sane values only, weights as YAML lists."""

import pytest
from pydantic import ValidationError

from codrive_cli.planning import PLANNER_OPTIONS, make_planner


def test_every_planner_has_options_with_the_authors_weights():
    assert set(PLANNER_OPTIONS) == {"independent", "admm", "centralized"}
    for model in PLANNER_OPTIONS.values():
        assert model().Q == (1.0, 1.0, 0.0, 0.1) and model().R == (10.0, 0.1)


def test_lists_from_yaml_are_accepted_and_unknown_or_bad_values_rejected():
    opts = PLANNER_OPTIONS["admm"].model_validate({"Q": [2, 2, 0, 1], "rho": 5, "parallel": "serial"})
    assert opts.Q == (2.0, 2.0, 0.0, 1.0) and opts.rho == 5.0
    for bad in ({"rhoo": 1.0}, {"rho": -1.0}, {"Q": [1, 1]}, {"parallel": "gpu"}, {"relaxation": 2.0}):
        with pytest.raises(ValidationError):
            PLANNER_OPTIONS["admm"].model_validate(bad)


def test_make_planner_validates_and_names(vehicle, timing):
    assert make_planner("admm", {"rho": 3.0}, vehicle, timing).name == "admm"
    assert make_planner("independent", PLANNER_OPTIONS["independent"](), vehicle, timing).name == "independent"
    with pytest.raises(ValueError, match="unknown planner"):
        make_planner("magic", {}, vehicle, timing)
    with pytest.raises(ValidationError):
        make_planner("independent", {"rho": 1.0}, vehicle, timing)
