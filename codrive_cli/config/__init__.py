"""Scenario configuration: schema (frozen pydantic models) and YAML loading."""

from codrive_cli.config.loader import ScenarioError, load_scenario, scenario_hash, validate
from codrive_cli.config.schema import Scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario", "scenario_hash", "validate"]
