"""Scenario configuration: the schema (frozen pydantic models), presets, YAML loading, and the reference generated
from the schema (`codrive schema`)."""

from codrive_cli.config.loader import ScenarioError, load_scenario, run_id, scenario_hash, validate
from codrive_cli.config.schema import Scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario", "run_id", "scenario_hash", "validate"]
