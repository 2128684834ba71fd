"""Off-route recovery (Router.recover): a standing vehicle pushed off its route gets a route it can drive from
where it stands, rejoining its own route ahead; one on its route, or moving, keeps its route; each vehicle at
most once per `every_s`; summary.json counts the recoveries."""

import math

import numpy as np

from codrive_cli.config.schema import Scenario
from codrive_cli.recording import make_recorder
from codrive_cli.sim.journal import Journal
from codrive_cli.sim.router import Router
from codrive_cli.sim.world import build_world


def _world_and_router(tmp_path):
    sc = Scenario(map="builtin:grid-3x3", fleet={"size": 2}, requests={"model": "none"},
                  output={"dir": str(tmp_path), "record": False})
    world = build_world(sc)
    recorder = make_recorder(False)
    return world, Router(world, Journal(tmp_path, recorder, 10), recorder)


def _route_east(world, router, vid, x0=30.0, x1=120.0):
    world.fleet.states[vid] = [x0, -1.75, 0.0, 0.0]
    route = router.route(vid, np.array([x1, -1.75]))
    world.fleet.set_route(vid, route)
    return route


def test_a_standing_vehicle_off_its_route_rejoins_it_ahead_and_one_on_it_keeps_its_route(tmp_path):
    world, router = _world_and_router(tmp_path)
    fleet = world.fleet
    pushed = _route_east(world, router, 0)
    kept = _route_east(world, router, 1, x0=60.0)
    fleet.states[0] = [50.0, 1.2, 0.35, 0.0]          # 3 m left of its lane, 20 deg off, at rest
    assert router.recover(0.0) == 1 and router.recoveries == 1
    new = fleet.routes[0]
    assert new is not pushed and fleet.routes[1] is kept
    assert np.hypot(*(new.xy[0] - fleet.states[0, :2])) < 0.5           # it starts where the vehicle stands
    assert abs(math.remainder(new.heading[0] - fleet.states[0, 2], 2 * math.pi)) < 0.2   # and as it points
    assert np.hypot(*(new.xy[-1] - pushed.xy[-1])) < 1e-6                 # and ends where the old one did
    lane = np.abs(new.xy[:, 1] + 1.75) < 0.05
    assert lane.any() and new.s[np.argmax(lane)] < 25.0                   # back in its lane within 25 m
    b = world.scenario.vehicle.wheelbase
    turn = np.abs(np.diff(np.unwrap(new.heading))) / np.maximum(np.diff(new.s), 1e-9)
    assert turn.max() <= math.tan(world.scenario.vehicle.steer_max) / b + 0.05   # a bicycle can drive it
    assert router.recover(5.0) == 0                                       # not again within every_s


def test_a_moving_vehicle_off_its_route_is_left_to_its_planner(tmp_path):
    world, router = _world_and_router(tmp_path)
    route = _route_east(world, router, 0)
    world.fleet.states[0] = [50.0, 1.2, 0.35, 4.0]
    assert router.recover(0.0) == 0 and world.fleet.routes[0] is route and router.recoveries == 0
