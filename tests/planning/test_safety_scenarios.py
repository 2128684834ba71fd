"""Closed-loop safety scenarios (scenarios/safety/): `independent` collides, `admm` never does.

Collisions are oriented-box overlaps of the true vehicle geometry (the episode's metric), and the executed
trajectories must follow the exact bicycle model step by step.
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from codrive_cli.config import load_scenario
from codrive_cli.core.bicycle import step_fleet
from codrive_cli.sim.episode import run_episode

SAFETY = Path(__file__).resolve().parents[2] / "scenarios" / "safety"
SCENARIOS = ["headon", "crossing", "merge", "junction8", "grid50"]


def _run(name, planner, tmp_path):
    scenario = load_scenario(SAFETY / f"{name}.yaml", [f"planner.name={planner}"])
    return run_episode(scenario, out_dir=tmp_path, record=False)


@pytest.mark.parametrize("name", SCENARIOS)
def test_independent_planning_collides(name, tmp_path):
    assert _run(name, "independent", tmp_path).summary["collisions"] > 0


@pytest.mark.parametrize("name", SCENARIOS)
def test_cooperative_planning_is_collision_free_and_dynamically_consistent(name, tmp_path):
    result = _run(name, "admm", tmp_path)
    summary = result.summary
    assert summary["collisions"] == 0
    assert summary["min_gap"] > 0.05  # smallest box-to-box distance over the episode [m]
    traj = pd.read_parquet(result.run_dir / "trajectories.parquet").sort_values(["t", "vehicle"])
    n = summary["n_vehicles"]
    data = traj[["x", "y", "theta", "v", "delta", "a"]].to_numpy().reshape(-1, n, 6)
    assert np.all(np.abs(data[..., 4]) <= 0.6 + 1e-12) and np.all((data[..., 5] >= -5 - 1e-12) & (data[..., 5] <= 3))
    for k in range(len(data) - 1):
        np.testing.assert_allclose(data[k + 1, :, :4], step_fleet(data[k, :, :4], data[k, :, 4:], 0.1, 2.8),
                                   rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", SCENARIOS)
def test_cooperative_planning_within_the_grip_is_collision_free(name, tmp_path):
    """Without a grip limit the evasive manoeuvres of these scenarios reach 8-30 m/s^2 of lateral acceleration;
    with vehicle.lateral_grip = 4 m/s^2 the executed steps keep it, and nobody collides."""
    scenario = load_scenario(SAFETY / f"{name}.yaml", ["planner.name=admm", "vehicle.lateral_grip=4.0"])
    result = run_episode(scenario, out_dir=tmp_path, record=False)
    assert result.summary["collisions"] == 0 and result.summary["min_gap"] > 0.05
    traj = pd.read_parquet(result.run_dir / "trajectories.parquet")
    assert (traj.v ** 2 * np.abs(np.tan(traj.delta)) / 2.8).max() <= 4.0 + 1e-9
