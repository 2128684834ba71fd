"""Load a scenario YAML (plus `--set dotted.key=value` overrides) into a validated `Scenario`."""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path
from typing import Any, Iterable

import yaml
from pydantic import ValidationError

from codrive_cli.config.presets import PresetError, apply_preset
from codrive_cli.config.schema import Scenario


class ScenarioError(ValueError):
    """Invalid scenario: `problems` lists (dotted field path, reason)."""

    def __init__(self, source: str, problems: list[tuple[str, str]]):
        self.source = source
        self.problems = problems
        lines = "\n".join(f"  {field}: {reason}" for field, reason in problems)
        super().__init__(f"invalid scenario {source}:\n{lines}")


def parse_override(text: str) -> tuple[str, Any]:
    """`"fleet.size=12"` -> `("fleet.size", 12)`; the value is parsed as YAML (numbers, lists, booleans)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ScenarioError("--set", [(text, "expected dotted.key=value")])
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ScenarioError("--set", [(key, f"value is not valid YAML: {exc}")]) from None
    return key.strip(), value


def set_dotted(data: dict, key: str, value: Any) -> None:
    node = data
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ScenarioError("--set", [(key, f"{part!r} is not a section")])
        node = child
    node[parts[-1]] = value


def _resolve_relative(data: dict, base: Path) -> None:
    """Paths in a file are relative to the working directory, else to the file's own folder."""

    def fix(value: str) -> str:
        if value.startswith("builtin:") or Path(value).is_absolute() or Path(value).exists():
            return value
        candidate = base / value
        return str(candidate) if candidate.exists() else value

    if isinstance(data.get("map"), str):
        data["map"] = fix(data["map"])
    requests = data.get("requests")
    if isinstance(requests, dict) and isinstance(requests.get("csv"), str):
        requests["csv"] = fix(requests["csv"])
    trips = requests.get("trips") if isinstance(requests, dict) else None
    if isinstance(trips, str):   # a trip table path, or {path, zones, ...}
        requests["trips"] = fix(trips)
    elif isinstance(trips, dict):
        trips.update({key: fix(trips[key]) for key in ("path", "zones") if isinstance(trips.get(key), str)})
    charging = data.get("charging")
    stations = charging.get("stations") if isinstance(charging, dict) else None
    if isinstance(stations, dict) and isinstance(stations.get("csv"), str):
        stations["csv"] = fix(stations["csv"])
    traffic = data.get("traffic")
    od = traffic.get("od") if isinstance(traffic, dict) else None
    if isinstance(od, dict):
        od.update({key: fix(od[key]) for key in ("table", "zones") if isinstance(od.get(key), str)})
    sumo = traffic.get("sumo") if isinstance(traffic, dict) else None
    if isinstance(sumo, dict):
        sumo.update({key: fix(sumo[key]) for key in ("routes", "net") if isinstance(sumo.get(key), str)})
        if isinstance(sumo.get("routes"), list):
            sumo["routes"] = [fix(path) if isinstance(path, str) else path for path in sumo["routes"]]


def _dotted(loc: Iterable) -> str:
    return ".".join(str(part) for part in loc if part not in ("function-after", "function-before")) or "<root>"


def validate(data: dict, source: str = "<dict>") -> Scenario:
    """Fill in the preset's settings under `data` (codrive_cli.config.presets), then validate once."""
    try:
        data = apply_preset(data)
    except PresetError as exc:
        raise ScenarioError(source, [("preset", str(exc))]) from None
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            reason = err["msg"].removeprefix("Value error, ")
            if err["type"] == "extra_forbidden":
                reason = "unknown key"
            problems.append((_dotted(err["loc"]), reason))
        raise ScenarioError(source, problems) from None


def load_raw(path: Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(str(path), [("<file>", "scenario file not found")])
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ScenarioError(str(path), [("<file>", f"not valid YAML: {exc}")]) from None
    if not isinstance(data, dict):
        raise ScenarioError(str(path), [("<root>", "a scenario is a mapping of sections")])
    data.setdefault("name", path.stem)
    _resolve_relative(data, path.parent)
    return data


def load_scenario(path: Path, overrides: Iterable[str] = (), extra: dict | None = None) -> Scenario:
    """Read, apply `extra` (dotted key -> value) and `overrides` (`key=value` strings), validate once."""
    data = load_raw(path)
    data = copy.deepcopy(data)
    for key, value in (extra or {}).items():
        set_dotted(data, key, value)
    for text in overrides:
        set_dotted(data, *parse_override(text))
    return validate(data, str(path))


def scenario_hash(scenario: Scenario) -> str:
    """Content hash of everything that changes the simulated outcome (output settings excluded, and the preset's
    name: the settings it filled in are hashed themselves)."""
    payload = scenario.model_dump(mode="json", exclude={"output", "preset"})
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
