"""Sweep files: a base scenario (or several), methods, a grid over dotted scenario fields, and seeds.

    name: paper_table2
    base: [../paper/10x30.yaml, ../paper/20x40.yaml]   # one file or a list; relative to this file
    methods: [distance_first, fcfs, {label: codrivevlm, set: {dispatcher.name: vlm, memory.enabled: true}}]
    grid: {planner.name: [independent, admm]}             # any dotted scenario field -> values
    seeds: 3                                              # 0, 1, 2; or a list [0, 7, 9]
    set: {output.record: false}                           # applied to every run
    distance: euclidean                                   # the distance matrix of every method (the default)
    out: results/paper_table2                             # relative to the working directory

Expansion is the product base x methods x grid x seeds. Each point becomes a validated Scenario (through
codrive_cli.config.loader.load_scenario) and is named by run_id(scenario), a hash of the resolved scenario,
so a rerun finds its finished runs again and identical points collapse into an error instead of a duplicate.

Fair comparisons: every method of a sweep sees the same distance matrix, `distance` (the paper's Euclidean unless
the sweep says otherwise), instead of each policy's own default (optimal's is road distance). A sweep that sets
`dispatcher.distance` itself (in the base file, `set`, a method or the grid) keeps what it sets.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from codrive_cli.config.loader import ScenarioError, load_raw, load_scenario, parse_override
from codrive_cli.config.schema import DistanceKind, Scenario
from codrive_cli.sim.identity import run_id

# Methods known by name beyond the dispatcher names (`methods: [codrivevlm]` or `--methods codrivevlm`).
METHOD_PRESETS: dict[str, dict[str, Any]] = {
    # the paper's full method: VLM dispatch, VLM collision-risk subgraphs, few-shot memory
    "codrivevlm": {"dispatcher.name": "vlm", "planner.grouping": "vlm", "memory.enabled": True},
}


class SweepError(ValueError):
    """An invalid sweep file or a grid point that is not a valid scenario."""


class Method(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    label: str
    set: dict[str, Any] = Field(default_factory=dict)


def method_from_name(name: str) -> Method:
    """A method named in a sweep file or on the command line: a preset, else a dispatcher name."""
    return Method(label=name, set=METHOD_PRESETS.get(name, {"dispatcher.name": name}))


class SweepSpec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    name: str = "sweep"
    base: tuple[Path, ...]
    methods: tuple[Method, ...] | None = None
    grid: dict[str, tuple[Any, ...]] = Field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)
    set: dict[str, Any] = Field(default_factory=dict)
    distance: DistanceKind = Field("euclidean", description="the distance matrix every method uses, unless the "
                                   "sweep sets dispatcher.distance itself")
    out: Path = Path("results/sweep")

    @field_validator("base", mode="before")
    @classmethod
    def _one_or_many(cls, value):
        return [value] if isinstance(value, (str, Path)) else value

    @field_validator("methods", mode="before")
    @classmethod
    def _names(cls, value):
        if value is None:
            return None
        return [method_from_name(v) if isinstance(v, str) else v for v in value]

    @field_validator("seeds", mode="before")
    @classmethod
    def _count_or_list(cls, value):
        if isinstance(value, int):
            if value < 1:
                raise ValueError("a seed count must be >= 1")
            return list(range(value))
        return value

    @field_validator("seeds")
    @classmethod
    def _some_seeds(cls, value):
        if not value:
            raise ValueError("no seeds")
        return value

    @field_validator("grid")
    @classmethod
    def _non_empty_axes(cls, value):
        for key, values in value.items():
            if not values:
                raise ValueError(f"grid axis {key!r} has no values")
            if key == "seed":
                raise ValueError("give seeds under `seeds:`, not in the grid")
        return value


@dataclass(frozen=True)
class PlannedRun:
    """One grid point, resolved."""

    run_id: str
    scenario: Scenario
    base: str                     # the base scenario file
    method: str | None            # method label, when the sweep has methods
    seed: int
    params: dict[str, Any] = field(default_factory=dict)   # the grid values of this point (dotted keys)


def _resolve(path: Path, folder: Path) -> Path:
    """Like scenario paths: as given when it exists (relative to the working directory), else beside the sweep file."""
    path = Path(path).expanduser()
    if path.is_absolute() or path.exists():
        return path
    return Path(os.path.normpath(folder / path))


def load_sweep(path: Path) -> SweepSpec:
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise SweepError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise SweepError(f"{path}: a sweep is a mapping (base, methods, grid, seeds, set, out)")
    data.setdefault("name", path.stem)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        lines = [f"  {'.'.join(str(p) for p in err['loc'])}: {err['msg']}" for err in exc.errors()]
        raise SweepError(f"invalid sweep {path}:\n" + "\n".join(lines)) from None
    return spec.model_copy(update={"base": tuple(_resolve(b, path.parent) for b in spec.base)})


def _parse_values(text: str) -> list:
    """`"0,1,2"` or `"[0, 1, 2]"` -> [0, 1, 2] (each value parsed as YAML)."""
    parsed = yaml.safe_load(text)
    if isinstance(parsed, list):
        return parsed
    return [yaml.safe_load(part) for part in text.split(",")]


def restrict(spec: SweepSpec, *, methods: str | None = None, seeds: str | None = None,
             grid: list[str] = (), overrides: list[str] = (), out: Path | None = None) -> SweepSpec:
    """Command-line changes: `methods` "a,b" (a preset or dispatcher name is allowed beyond the file's),
    `seeds` "N" or "a,b", `grid` ["key=v1,v2"] replaces or adds an axis, `overrides` ["key=value"] for all runs."""
    update: dict[str, Any] = {}
    if methods:
        known = {m.label: m for m in spec.methods or ()}
        update["methods"] = tuple(known.get(name) or method_from_name(name) for name in methods.split(","))
    if seeds:
        count = yaml.safe_load(seeds)
        update["seeds"] = tuple(range(count)) if isinstance(count, int) else tuple(_parse_values(seeds))
    if grid:
        axes = dict(spec.grid)
        for item in grid:
            key, sep, values = item.partition("=")
            if not sep:
                raise SweepError(f"--grid expects key=v1,v2, got {item!r}")
            axes[key.strip()] = tuple(_parse_values(values))
        update["grid"] = axes
    if overrides:
        update["set"] = {**spec.set, **dict(parse_override(text) for text in overrides)}
    if out is not None:
        update["out"] = Path(out)
    return SweepSpec.model_validate({**spec.model_dump(), **update})


DISTANCE_KEY = "dispatcher.distance"


def _sets_distance(base: Path) -> bool:
    try:
        dispatcher = load_raw(base).get("dispatcher")
    except ScenarioError:
        return False   # expand reports the broken file
    return isinstance(dispatcher, dict) and dispatcher.get("distance") is not None


def expand(spec: SweepSpec) -> list[PlannedRun]:
    """Every grid point as a validated scenario; raises SweepError listing every invalid or duplicate point."""
    methods = spec.methods or (None,)
    keys = list(spec.grid)
    runs, problems, seen = [], [], {}
    for base in spec.base:
        pinned = {} if _sets_distance(base) else {DISTANCE_KEY: spec.distance}
        for method in methods:
            for values in itertools.product(*(spec.grid[k] for k in keys)):
                params = dict(zip(keys, values))
                for seed in spec.seeds:
                    extra = {**pinned, **spec.set, **(method.set if method else {}), **params, "seed": seed}
                    where = f"{base} method={method.label if method else '-'} {params} seed={seed}"
                    try:
                        scenario = load_scenario(base, extra=extra)
                    except ScenarioError as exc:
                        problems.append(f"{where}:\n" + "\n".join(f"    {f}: {r}" for f, r in exc.problems))
                        continue
                    rid = run_id(scenario)
                    if rid in seen:
                        problems.append(f"{where}: the same scenario as {seen[rid]} (a grid value that changes "
                                        f"nothing?)")
                        continue
                    seen[rid] = where
                    runs.append(PlannedRun(rid, scenario, str(base), method.label if method else None, seed, params))
    if problems:
        raise SweepError(f"sweep {spec.name!r} has {len(problems)} invalid point(s):\n" + "\n".join(problems))
    return runs
