"""Helpers shared by tests (import as `from support import ...`)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED_MAPS = REPO.parent / "shared" / "maps"


def tiny_scenario(**sections) -> dict:
    """A small, fast episode on the default town (3 vehicles, 6 requests, 40 s, the `independent` planner)."""
    data = {
        "name": "tiny", "map": "builtin:default", "seed": 1,
        "fleet": {"size": 3},
        "planner": {"name": "independent"},  # the schema's default is admm; tests about planning choose it
        "requests": {"model": "paper", "total": 6, "origin_distance": [15, 200]},
        "timing": {"duration_s": 40.0},
        "output": {"record": False},
    }
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return data


def rejected_run(scenario_path: Path, out: Path) -> str:
    """`codrive run SCENARIO --out OUT` through Typer's runner, asserted to exit 2 before writing anything in OUT;
    returns its output on one line (the error message, wrapped by rich, unwrapped)."""
    from typer.testing import CliRunner

    from codrive_cli.cli import app

    result = CliRunner().invoke(app, ["run", str(scenario_path), "--out", str(out), "--no-record", "-q"])
    assert result.exit_code == 2, result.output
    assert not out.exists() or not any(out.iterdir())   # nothing written
    return " ".join(result.output.split())
