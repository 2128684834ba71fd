"""Closed-loop episodes end to end (tiny scenarios on the default town)."""

import json

import numpy as np
import pandas as pd
import pytest

from codrive_cli.config import validate
from codrive_cli.dispatch.rules import POLICIES
from codrive_cli.metrics.episode import without_timing
from codrive_cli.sim.episode import run_episode
from support import tiny_scenario



def run(tmp_path, **sections):
    return run_episode(validate(tiny_scenario(**sections)), out_dir=tmp_path)


def test_episode_writes_results_and_serves_requests(tmp_path):
    result = run(tmp_path)
    files = {p.name for p in result.run_dir.iterdir()}
    assert {"summary.json", "requests.parquet", "steps.parquet", "slots.parquet", "decisions.jsonl"} <= files
    summary = json.loads((result.run_dir / "summary.json").read_text())
    assert summary == json.loads(json.dumps(result.summary, default=str))
    requests = pd.read_parquet(result.run_dir / "requests.parquet")
    steps = pd.read_parquet(result.run_dir / "steps.parquet")
    assert len(steps) == 400 and steps["t"].iloc[-1] == pytest.approx(40.0)
    assert summary["response_rate"] > 0 and summary["n_requests"] == 6
    picked = requests.dropna(subset=["t_pickup"])
    assert (picked["t_pickup"] >= picked["t_assign"]).all() and (picked["t_assign"] >= picked["t_spawn"]).all()
    arrived = requests.dropna(subset=["t_arrival"])
    assert (arrived["t_arrival"] > arrived["t_pickup"]).all()


def test_same_scenario_and_seed_give_identical_metrics(tmp_path):
    a = run(tmp_path / "a").summary
    b = run(tmp_path / "b").summary
    strip = without_timing
    assert strip(a) == strip(b)
    c = run(tmp_path / "c", seed=2).summary
    assert strip(c) != strip(a)


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_every_dispatcher_completes_an_episode(tmp_path, name):
    summary = run(tmp_path, dispatcher={"name": name}).summary
    assert summary["dispatcher"] == name and summary["dispatch_calls"] >= 1
    assert summary["status"] == "finished" and summary["sim_time_s"] == pytest.approx(40.0)   # ran to the end
    decisions = [json.loads(line) for line in (tmp_path / summary["run_id"] / "decisions.jsonl").read_text().splitlines()]
    assert all(d["policy"] == name for d in decisions)


def test_vehicles_stop_where_they_drop_passengers_off(tmp_path):
    result = run(tmp_path, timing={"duration_s": 120.0})
    requests = pd.read_parquet(result.run_dir / "requests.parquet")
    traj = pd.read_parquet(result.run_dir / "trajectories.parquet")
    arrived = requests[requests["state"] == "arrived"]
    assert len(arrived) >= 2
    for r in arrived.itertuples():
        # the carrying vehicle's state at the drop-off time: inside the radius, and standing
        at = traj[(traj["vehicle"] == r.vehicle) & np.isclose(traj["t"], r.t_arrival, atol=1e-6)]
        (x, y, v), = at[["x", "y", "v"]].to_numpy()
        assert np.hypot(x - r.destination_x, y - r.destination_y) <= 5.0
        assert abs(v) < 0.5, f"request {r.request_id} dropped off at {v:.1f} m/s"


def test_csv_replay_snaps_requests_to_lanes(tmp_path):
    csv = tmp_path / "trips.csv"
    pd.DataFrame({"t": [0.0, 5.0], "ox": [10.0, 160.0], "oy": [3.0, 155.0], "dx": [60.0, 200.0],
                  "dy": [2.0, 150.0]}).to_csv(csv, index=False)
    result = run(tmp_path, requests={"model": "csv", "csv": str(csv)})
    requests = pd.read_parquet(result.run_dir / "requests.parquet")
    assert list(requests["t_spawn"]) == [0.0, 5.0]
    assert result.summary["n_requests"] == 2
    from codrive_cli.roads import load_network
    from codrive_cli.sim.requests import StoppingPlaces

    sc = validate(tiny_scenario())
    nodes = StoppingPlaces.for_fleet(load_network("builtin:default"), sc.fleet, sc.vehicle).xy   # lane stops
    for ends, given in ((["origin_x", "origin_y"], [[10.0, 3.0], [160.0, 155.0]]),
                        (["destination_x", "destination_y"], [[60.0, 2.0], [200.0, 150.0]])):
        for snapped, point in zip(requests[ends].to_numpy(), np.array(given)):
            assert np.hypot(*(nodes - snapped).T).min() < 1e-9   # a stopping place on a lane
            assert np.hypot(*(snapped - point)) == pytest.approx(np.hypot(*(nodes - point).T).min())   # the nearest


def test_scripted_head_on_collides_without_coordination(tmp_path):
    sc = tiny_scenario(
        fleet={"size": 2, "scripted": [{"path": [[0, 0], [80, 0]], "start_speed": 10.0},
                                        {"path": [[80, 0.3], [0, 0.3]], "start_speed": 10.0}]},
        requests={"model": "none"}, timing={"duration_s": 10.0}, planner={"name": "independent"})
    result = run_episode(validate(sc), out_dir=tmp_path)
    assert result.summary["collisions"] == 1
    assert result.summary["min_gap"] == 0.0
    steps = pd.read_parquet(result.run_dir / "steps.parquet")
    assert steps["collisions"].iloc[-1] == 1


def test_executed_trajectory_satisfies_the_bicycle_dynamics(tmp_path):
    from codrive_cli.core.bicycle import step_fleet

    sc = tiny_scenario(fleet={"size": 1, "scripted": [{"path": [[0, 0], [120, 0], [140, 20]], "start_speed": 0.0}]},
                       requests={"model": "none"}, timing={"duration_s": 30.0})
    result = run_episode(validate(sc), out_dir=tmp_path)
    traj = pd.read_parquet(result.run_dir / "trajectories.parquet")
    z, u = traj[["x", "y", "theta", "v"]].to_numpy(), traj[["delta", "a"]].to_numpy()
    predicted = step_fleet(z[:-1], u[:-1], 0.1, 2.8)
    assert np.abs(predicted - z[1:]).max() < 1e-12
    assert np.abs(u[:, 0]).max() <= 0.6 and u[:, 1].min() >= -5.0 and u[:, 1].max() <= 3.0
    assert z[:, 3].max() == pytest.approx(10.0, abs=0.5)  # cruises at v_ref
    assert np.hypot(z[-1, 0] - 140, z[-1, 1] - 20) < 2.0 and abs(z[-1, 3]) < 0.5  # stops at the path end


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_paper_setting_on_town10hd_completes_with_every_dispatcher(tmp_path, shared_maps, name):
    from codrive_cli.config import load_scenario
    from support import REPO

    sc = load_scenario(REPO / "scenarios" / "paper" / "20x40.yaml",
                       [f"map={shared_maps / 'Town10HD.xodr'}", f"dispatcher.name={name}", "output.record=false"])
    summary = run_episode(sc, out_dir=tmp_path).summary
    assert summary["sim_time_s"] == pytest.approx(200.0)
    assert summary["n_vehicles"] == 20 and summary["n_requests"] == 40
    assert summary["response_rate"] > 0.5


def test_kerb_stops_keep_idle_vehicles_out_of_the_lanes(tmp_path):
    from codrive_cli.roads import load_network

    result = run(tmp_path, fleet={"size": 3, "wait_at": "kerb"}, timing={"duration_s": 80.0})
    net = load_network("builtin:default")
    requests = pd.read_parquet(result.run_dir / "requests.parquet")
    gap, _ = net._kdtree.query(requests[["origin_x", "origin_y"]].to_numpy())
    assert np.all(gap > 2.5)  # passengers wait beside the road
    assert result.summary["response_rate"] > 0
    traj = pd.read_parquet(result.run_dir / "trajectories.parquet")
    start = traj[traj["t"] == 0.0][["x", "y"]].to_numpy()
    assert np.all(net._kdtree.query(start)[0] > 2.5)  # vehicles start parked at the kerb


@pytest.mark.parametrize("wait_at", ["kerb", "lane"])
def test_at_the_kerb_a_vehicle_whose_trip_ended_finishes_pulling_over_out_of_the_lane(wait_at, tmp_path):
    """A stop is served as soon as the vehicle stands within the pickup radius, possibly half in the lane. With
    kerb stops a vehicle with nothing more to do still drives its route's last metres, then parks: its reference
    ends at rest at the kerb point. On the lane (the authors' rule) it holds where it served."""
    from codrive_cli.sim.journal import Journal
    from codrive_cli.sim.router import Router
    from codrive_cli.sim.world import build_world
    from codrive_cli.recording import make_recorder

    world = build_world(validate(tiny_scenario(fleet={"size": 3, "wait_at": wait_at})))
    fleet, recorder = world.fleet, make_recorder(False)
    router = Router(world, Journal(tmp_path, recorder, 1), recorder)
    far = world.network.node_xy[world.network.spawn_nodes()].max(axis=0)   # a corner of the town
    goal = world.places.snap(far)[1]
    route = router.route(0, goal)
    stop_at = int(np.searchsorted(route.s, route.length - 4.0))   # served 4 m short of the kerb point
    fleet.states[0] = [*route.xy[stop_at], route.heading[stop_at], 0.0]
    fleet.set_route(0, route)
    fleet.progress[0] = stop_at - 5                                # as the plan stage last located it
    fleet.stops[0] = []
    router.next_stop(5.0, 0)
    if wait_at == "lane":
        assert fleet.routes[0] is None
        return
    refs = fleet.references(5.0, 80, world.dt)
    assert fleet.status[0] == 0 and refs[0, -1, 3] < 0.01                      # free, and coming to rest ...
    assert np.hypot(*(refs[0, -1, :2] - goal)) < np.hypot(*(fleet.states[0, :2] - goal))  # ... nearer the kerb
