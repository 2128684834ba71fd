"""A small slice of benchmarks/stress_safety.py: paper episodes with `admm` never collide and never reverse."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("stress_safety", ROOT / "benchmarks" / "stress_safety.py")
stress = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stress)


@pytest.mark.parametrize("setting, dispatcher", [("15x40", "distance_first"), ("20x40", "mixed_first")])
def test_paper_episode_slice_has_no_collision_and_no_reversing(setting, dispatcher):
    job = (str(ROOT / "scenarios" / "paper" / f"{setting}.yaml"), "builtin:default", dispatcher, 1, 40.0)
    result = stress.episode(job)
    assert result["samples"] > 0
    assert result["collisions"] == 0
    assert result["reversing"] == 0 and result["v_min"] >= -1e-9
    row = stress.summarise([result])[0]
    assert row["episodes"] == 1 and row["reversing"] == 0.0
