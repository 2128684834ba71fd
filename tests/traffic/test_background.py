"""Background traffic in the closed loop: entering and leaving, the drivers, the planner's predictions, bad input."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from codrive_cli.config import validate
from codrive_cli.core.states import OFF_MAP
from codrive_cli.planning import PlanningProblem, make_planner
from codrive_cli.planning.traffic.safety import pair_min_rows
from codrive_cli.planning.admm.collision import geometry_for
from codrive_cli.planning.options import Collision
from codrive_cli.sim.episode import run_episode
from codrive_cli.sim.world import build_world
from codrive_cli.traffic.flows import TrafficError
from support import rejected_run, tiny_scenario



def mixed(**traffic) -> dict:
    """The tiny town with 3 idle taxis and a dense background flow, cooperative planner and its junction rules."""
    return tiny_scenario(requests={"model": "none"}, planner={"name": "admm"}, timing={"duration_s": 120.0},
                         junctions={"control": "keep_clear"}, following={"mode": "leader"},
                         traffic={"generated": {"trips_per_hour": 900.0, "min_trip_m": 80.0}, **traffic})


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("mixed")
    result = run_episode(validate(mixed(cav_share=0.3)), out_dir=out, record=False)
    return result.run_dir, result.summary


def test_background_vehicles_enter_drive_their_trips_and_leave(episode):
    run_dir, summary = episode
    trips = pd.read_parquet(run_dir / "traffic.parquet")
    assert summary["status"] == "finished"
    assert summary["background_entered"] >= 15 and summary["background_arrived"] == len(trips) >= 8
    assert summary["background_entered"] == summary["background_arrived"] + summary["background_on_map_at_end"]
    assert set(trips["kind"]) <= {"human", "cav"} and {"human", "cav"} <= set(trips["kind"])
    travel = trips["t_exit"] - trips["t_enter"]
    # nobody drives faster than its free-flow time, which already drives the route at its caps from the start
    assert (travel >= 0.95 * trips["free_flow_s"]).all()
    assert (trips["t_enter"] >= trips["t_planned"] - 1e-9).all()
    assert summary["background_travel_time_s_mean"] == pytest.approx(travel.mean())
    assert summary["collisions"] == 0 and summary["reversing_samples"] == 0
    assert summary["collisions_cooperative_human"] == summary["collisions_human_human"] == 0
    assert summary["n_vehicles"] == 3 and summary["vkt_km"] == 0.0   # idle taxis: the background is not the fleet


def test_the_planner_is_measured_against_what_the_drivers_did(episode):
    _, summary = episode
    # the IDM prediction along the route is close over a 2-s horizon, not exact: the leader changes speed
    assert 0.0 < summary["prediction_error_m_mean"] < 1.5
    assert summary["prediction_error_horizon_m_mean"] >= summary["prediction_error_m_mean"]


def test_steps_count_background_vehicles_by_kind(episode):
    run_dir, summary = episode
    steps = pd.read_parquet(run_dir / "steps.parquet")
    assert {"n_human", "n_cav", "background_mean_speed"} <= set(steps.columns)
    assert steps["n_human"].max() > 0 and steps["n_cav"].max() > 0
    assert (steps["n_human"] + steps["n_cav"]).iloc[-1] == summary["background_on_map_at_end"]
    trajectories = pd.read_parquet(run_dir / "trajectories.parquet")
    assert trajectories["x"].min() > -1e5   # rows between trips are not written


def test_a_scenario_without_traffic_has_no_background_rows():
    world = build_world(validate(tiny_scenario()))
    assert world.background is None and len(world.fleet) == world.fleet.taxis == 3


def test_rows_between_trips_are_off_the_map_and_never_dispatchable():
    world = build_world(validate(mixed()))
    fleet = world.fleet
    rows = world.background.rows
    assert (fleet.status[rows] == OFF_MAP).all() and rows[0] == fleet.taxis
    assert (fleet.states[rows, 0] < -1e5).all() and np.isinf(fleet.start_at[rows]).all()


def test_cav_share_sets_the_kind_of_each_trip():
    shares = []
    for share in (0.0, 0.5, 1.0):
        world = build_world(validate(mixed(cav_share=share)))
        shares.append(world.background.trips.cooperative.mean())
    assert shares[0] == 0.0 and shares[2] == 1.0 and 0.2 < shares[1] < 0.8


def test_cooperative_planner_keeps_clear_of_a_predicted_human_and_never_changes_its_plan():
    """Two vehicles on crossing paths; the one at row 1 is human-driven with a given prediction (straight on at
    8 m/s): the planner must keep row 0 clear of it, and return the prediction for row 1 untouched."""
    sc = validate(tiny_scenario(planner={"name": "admm"}))
    planner = make_planner("admm", None, sc.vehicle, sc.timing)
    horizon, dt = sc.timing.horizon_steps, sc.timing.dt
    k = np.arange(horizon + 1) * dt
    ego_ref = np.stack([-20.0 + 8.0 * k, np.zeros_like(k), np.zeros_like(k), np.full_like(k, 8.0)], axis=1)
    human = np.stack([np.zeros_like(k), -20.0 + 8.0 * k, np.full_like(k, np.pi / 2), np.full_like(k, 8.0)], axis=1)
    refs = np.stack([ego_ref, human])
    problem = PlanningProblem(states=refs[:, 0].copy(), references=refs, vehicle_ids=np.array([0, 1]), dt=dt,
                              external=np.array([False, True]), external_states=refs.copy(),
                              external_controls=np.zeros((2, horizon, 2)))
    result = planner.plan(problem)
    assert np.array_equal(result.states[1], human)
    assert 1 not in result.traffic.safety_fallbacks
    geom = geometry_for(Collision(), sc.vehicle.wheelbase)
    assert pair_min_rows(result.states, np.array([[0, 1]]), geom)[0] > -0.05   # clear, to the net's tolerance
    # without the prediction both would have reached the crossing together
    assert pair_min_rows(refs, np.array([[0, 1]]), geom)[0] < -1.0


def test_a_human_row_in_the_problem_needs_its_prediction():
    refs = np.zeros((1, 3, 4))
    with pytest.raises(ValueError, match="external needs"):
        PlanningProblem(states=refs[:, 0], references=refs, vehicle_ids=np.array([0]), dt=0.1,
                        external=np.array([True]))


# --- bad input ------------------------------------------------------------------------------------------------

def write(path, text):
    path.write_text(text)
    return path


def test_an_od_table_with_an_unknown_zone_exits_2_naming_the_row(tmp_path, write_scenario):
    zones = write(tmp_path / "zones.csv", "zone,x,y\nnorth,100,300\nsouth,100,20\n")
    table = write(tmp_path / "od.csv", "origin,destination,vehicles_per_hour\nnorth,south,200\nnorth,east,50\n")
    path = write_scenario(mixed(model="od", od={"table": table.name, "zones": zones.name}))
    text = rejected_run(path, tmp_path / "out")
    assert "row 3" in text and "destination zone 'east' is not in the zone table" in text


@pytest.mark.parametrize("zones, table, reason", [
    ("zone,x,y\na,100,300\nb,oops,20\n", "origin,destination,vehicles_per_hour\na,b,10\n", "row 3: zone 'b' needs"),
    ("zone,x,y\na,100,300\nb,100,20\n", "origin,destination,vehicles_per_hour\na,b,-3\n", "row 2: vehicles_per_hour"),
    ("zone,x,y\na,100,300\na,100,20\n", "origin,destination,vehicles_per_hour\na,a,1\n", "row 3: zone 'a' is listed"),
    ("zone,x,y\na,100,300\nb,100,20\n", "from,to\na,b\n", "no vehicles_per_hour column"),
    ("zone,x,y\na,9000,9000\nb,100,20\n", "origin,destination,vehicles_per_hour\na,b,5\n", "zone 'a' has no lane node"),
])
def test_bad_od_input_names_the_file_row_and_reason(tmp_path, zones, table, reason):
    write(tmp_path / "zones.csv", zones)
    write(tmp_path / "od.csv", table)
    sc = validate(mixed(model="od", od={"table": str(tmp_path / "od.csv"), "zones": str(tmp_path / "zones.csv")}))
    with pytest.raises(TrafficError, match=reason.replace("(", r"\(")):
        build_world(sc)


def test_a_flow_the_map_has_no_room_for_exits_2_naming_the_field(tmp_path, write_scenario):
    path = write_scenario(mixed(generated={"trips_per_hour": 2.0e6, "min_trip_m": 80.0}))
    text = rejected_run(path, tmp_path / "out")
    assert "traffic.generated.trips_per_hour: map 'builtin:default' has no room for the background flow" in text


def test_od_flows_replay_their_rates(tmp_path):
    write(tmp_path / "zones.csv", "zone,x,y\nw,20,150\ne,280,150\n")
    write(tmp_path / "od.csv", "origin,destination,vehicles_per_hour\nw,e,3600\ne,w,0\n")
    sc = validate(mixed(model="od", od={"table": str(tmp_path / "od.csv"), "zones": str(tmp_path / "zones.csv"),
                                        "zone_radius_m": 40.0}))
    world = build_world(sc)
    trips, xy = world.background.trips, world.network.node_xy
    assert 90 <= len(trips) <= 150   # Poisson, mean 120 over 120 s
    assert (xy[trips.origin, 0] < 70).all() and (xy[trips.destination, 0] > 230).all()


def test_traffic_and_batteries_are_refused_together():
    with pytest.raises(Exception, match="traffic with fleet.energy is not supported yet"):
        validate(mixed() | {"fleet": {"size": 3, "energy": {}}, "charging": {"stations": {"source": "generated"}}})


def test_the_journal_states_the_background_flow(episode):
    run_dir, summary = episode
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    started = [e["event"] for e in events if e.get("kind") == "input" and "background traffic" in e["event"]]
    assert any("cooperative (cav_share 0.3)" in text for text in started), started


def test_background_vehicles_have_their_own_colours_and_rows_between_trips_are_invisible():
    from codrive_cli.core.states import CAV, HUMAN, OFF_MAP, STATUS_NAMES
    from codrive_cli.recording.geometry import VEHICLE_COLOR_TABLE
    from codrive_cli.render.palette import vehicle_colour

    others = [tuple(VEHICLE_COLOR_TABLE[s]) for s in STATUS_NAMES if s not in (HUMAN, CAV, OFF_MAP)]
    assert tuple(VEHICLE_COLOR_TABLE[HUMAN]) not in others and tuple(VEHICLE_COLOR_TABLE[CAV]) not in others
    assert VEHICLE_COLOR_TABLE[HUMAN].tolist() != VEHICLE_COLOR_TABLE[CAV].tolist()
    assert VEHICLE_COLOR_TABLE[OFF_MAP][3] == 0   # transparent
    bev = {vehicle_colour(s) for s in STATUS_NAMES if s not in (HUMAN, CAV, OFF_MAP)}
    assert vehicle_colour(HUMAN) not in bev and vehicle_colour(CAV) not in bev
