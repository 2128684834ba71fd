"""Scenario configuration: the schema (frozen pydantic models), presets, YAML loading, and the reference generated
from the schema (`codrive schema`).

The schema composes the options models that their packages own (demand.options, planning.options) and calls
their validators (the dispatcher registry, the OSM source parser); it never imports planners, memory or demand
generators.
"""

from codrive_cli.config.loader import ScenarioError, load_scenario, scenario_hash, validate
from codrive_cli.config.schema import Scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario", "scenario_hash", "validate"]
