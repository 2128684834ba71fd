"""Pooled dispatch in the closed loop, and the validator for pooled (VLM) answers on a real world state."""

import json

import numpy as np
import pytest
from support import tiny_scenario

from codrive_cli.config.schema import Scenario
from codrive_cli.metrics.episode import without_timing
from codrive_cli.service.batch import constraints_for
from codrive_cli.service.travel import RoadTravel
from codrive_cli.service.validate import invalid_schedules_reason, validate_pooled_answer
from codrive_cli.sim.episode import run_episode
from codrive_cli.sim.fleet import DROPOFF, PICKUP
from codrive_cli.sim.world import build_world


def pooled_scenario(**over):
    data = tiny_scenario(dispatcher={"name": "rtv"}, fleet={"size": 3, "capacity": 3},
                         requests={"model": "paper", "total": 12, "origin_distance": [15, 150],
                                   "destination_distance": [40, 120]},
                         timing={"duration_s": 90.0, "dispatch_period_s": 10.0})
    data.update(over)
    return Scenario.model_validate(data)


@pytest.mark.parametrize("name", ["rtv", "insertion"])
def test_pooled_episode_serves_and_reports_pooling_metrics(tmp_path, name):
    sc = pooled_scenario(dispatcher={"name": name}, rebalancing={"name": "lp", "period_s": 20.0, "cell_m": 100.0})
    summary = run_episode(sc, out_dir=tmp_path, record=False).summary
    assert summary["status"] == "finished"
    assert summary["completion_rate"] > 0
    for key in ("occupancy_mean", "shared_ride_share", "detour_ratio_mean", "served_within_max_wait_share",
                "vkm_per_passenger", "empty_km_share_incl_rebalancing", "batch_mean_compute_ms"):
        assert key in summary
    assert "occupancy_share_4" not in summary   # never more than 3 seats taken
    assert summary["occupancy_share_0"] + summary["occupancy_share_1"] + summary["occupancy_share_2"] \
        + summary["occupancy_share_3"] == pytest.approx(1.0)
    run_dir = next(tmp_path.iterdir())
    decisions = [json.loads(line) for line in (run_dir / "decisions.jsonl").read_text().splitlines()]
    assigned = [r for d in decisions for _, r in d["pairs"]]
    assert len(assigned) == len(set(assigned))   # each request is handed out once


def test_pooled_episode_is_deterministic(tmp_path):
    sc = pooled_scenario(rebalancing={"name": "lp", "period_s": 20.0, "cell_m": 100.0})
    a = run_episode(sc, out_dir=tmp_path / "a", record=False).summary
    b = run_episode(sc, out_dir=tmp_path / "b", record=False).summary
    assert without_timing(a) == without_timing(b)


def world_with_rider_on_board(capacity, max_wait_s, max_detour_ratio=2.0):
    """Vehicle 0 carries request 0 (picked at t=0) toward a far destination; requests 1.. wait."""
    sc = pooled_scenario(fleet={"size": 3, "capacity": capacity},
                         service={"max_wait_s": max_wait_s, "max_detour_ratio": max_detour_ratio, "max_delay_s": 600})
    world = build_world(sc)
    world.requests.spawn_until(0.0)
    fleet, req = world.fleet, world.requests
    xy = world.places.xy
    far = xy[np.argmax(np.hypot(*(xy - fleet.states[0, :2]).T))]
    req.destination[0] = far
    req.assign(0, 0, 0.0)
    req.pick(0, 0.0)
    fleet.board(0, 0)
    fleet.stops[0] = [(0, DROPOFF)]
    fleet.refresh_status(0)
    return world, sc


def test_validator_rejects_a_full_vehicle_a_late_pickup_and_a_detour():
    travel_cache = {}

    def check(world, sc, answer):
        travel = travel_cache.setdefault(id(world.network), RoadTravel(world.network, sc.vehicle.v_ref))
        return validate_pooled_answer(world, answer, travel, constraints_for(sc), 0.0)

    # full: capacity 1, vehicle 0 busy
    world, sc = world_with_rider_on_board(capacity=1, max_wait_s=600)
    schedules, reason = check(world, sc, [[0, 1]])
    assert schedules is None and "busy" in reason
    # capacity 2 but the new party needs 2 seats on top of the rider on board, and it must be picked at once
    world, sc = world_with_rider_on_board(capacity=2, max_wait_s=1.0)
    world.requests.origin[1] = world.fleet.states[0, :2]
    world.requests.party_size[1] = 2
    schedules, reason = check(world, sc, [[0, 1]])
    assert schedules is None and "capacity" in reason
    # pickup past max_wait_s: a request far from every vehicle with 1 s of patience
    world, sc = world_with_rider_on_board(capacity=4, max_wait_s=1.0)
    world.requests.origin[2] = world.requests.destination[0]
    schedules, reason = check(world, sc, [[1, 2]])
    assert schedules is None and "max_wait" in reason
    # detour: no detour allowed and 5 s of patience: a new rider picked up where vehicle 0 stands but going the
    # other way would ride via the first rider's far destination, or delay that rider
    world, sc = world_with_rider_on_board(capacity=4, max_wait_s=5.0, max_detour_ratio=1.0)
    xy = world.places.xy
    start = world.fleet.states[0, :2]
    world.requests.origin[1] = start
    world.requests.destination[1] = xy[np.argmax(np.hypot(*(xy - world.requests.destination[0]).T))]
    schedules, reason = check(world, sc, [[0, 1]])
    assert schedules is None and "detour" in reason
    # and a feasible pooled answer comes back as a schedule keeping the rider on board
    world, sc = world_with_rider_on_board(capacity=4, max_wait_s=600)
    schedules, reason = check(world, sc, [[0, 1]])
    assert reason is None and (0, DROPOFF) in schedules[0] and (1, PICKUP) in schedules[0]
    assert invalid_schedules_reason(world.fleet, world.requests, schedules) is None
    assert "would not drop off" in invalid_schedules_reason(world.fleet, world.requests, {0: [(1, PICKUP), (1, DROPOFF)]})
    assert "two schedules" in invalid_schedules_reason(world.fleet, world.requests,
                                                       {1: [(1, PICKUP), (1, DROPOFF)], 2: [(1, PICKUP), (1, DROPOFF)]})
