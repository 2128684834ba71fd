"""Shared test fixtures. Tests never reach the network; numba caches go to a writable folder."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / "codrive-numba-cache"))
os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SHARED_MAPS = REPO.parent / "shared" / "maps"


@pytest.fixture(scope="session")
def shared_maps() -> Path:
    if not (SHARED_MAPS / "Town10HD.xodr").is_file():
        pytest.skip("../shared/maps is not present")
    return SHARED_MAPS


@pytest.fixture
def write_scenario(tmp_path):
    """Write a scenario dict as YAML and return its path."""

    def write(data: dict, name: str = "scenario.yaml") -> Path:
        path = tmp_path / name
        path.write_text(yaml.safe_dump(data))
        return path

    return write


def tiny_scenario(**sections) -> dict:
    """A small, fast episode on the default town (3 vehicles, 6 requests, 40 s)."""
    data = {
        "name": "tiny", "map": "builtin:default", "seed": 1,
        "fleet": {"size": 3},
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
