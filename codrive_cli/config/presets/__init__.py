"""Presets: named bundles of scenario settings, filled in at load time before validation.

A scenario picks one with `preset:` (default `paper`). Each preset is a partial scenario, a YAML file beside this
module; the loader merges the scenario file into it key by key (`deep_merge`), then the `--set` overrides into
that, so every field stays overridable: preset < scenario file < `--set`.

- `paper` (default): the paper's settings, which are the schema's defaults. Use it to reproduce the paper and to
  compare with it, on the paper's maps and demand (scenarios/paper, the safety scenarios).
- `city`: the settings that make cooperative taxis work on a city's road network (a real one, an `osm:` or
  imported map, or a builtin city district): tyre grip, kerb stops, keep-clear junctions, leader following,
  jam-aware routing, and the planner options that keep dense traffic moving (city.yaml says why, line by line).
  They are the cooperative planner's (admm) options: a scenario that names another planner gets none of them.
"""

from __future__ import annotations

import copy
from functools import lru_cache
from importlib import resources
from typing import Any, Literal, get_args

import yaml

PresetName = Literal["paper", "city"]
PRESETS: tuple[str, ...] = get_args(PresetName)
DEFAULT_PRESET = "paper"


class PresetError(ValueError):
    """An unknown preset name."""


def deep_merge(base: dict, over: dict) -> dict:
    """`base` updated by `over`: mappings merge key by key, any other value of `over` (a list too) replaces."""
    merged = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            value = deep_merge(merged[key], value)
        merged[key] = value
    return merged


def preset_text(name: str) -> str:
    """The preset's file, comments and all."""
    return resources.files(__package__).joinpath(f"{name}.yaml").read_text()


@lru_cache(maxsize=None)
def _bundle(name: str) -> dict:
    return yaml.safe_load(preset_text(name)) or {}


def preset_settings(name: Any) -> dict:
    """The partial scenario of preset `name` (a fresh copy)."""
    if name not in PRESETS:
        raise PresetError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return copy.deepcopy(_bundle(name))


def apply_preset(data: dict) -> dict:
    """The raw scenario `data` (file and overrides merged) on top of its preset's settings."""
    settings = preset_settings(data.get("preset", DEFAULT_PRESET))
    planner = data["planner"] if isinstance(data.get("planner"), dict) else {}
    preset_planner = settings.get("planner", {}).get("name")
    if planner.get("name", preset_planner) != preset_planner:
        settings.pop("planner", None)   # options belong to one planner: another one takes none of the preset's
    return deep_merge(settings, data)
