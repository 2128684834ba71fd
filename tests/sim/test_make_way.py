"""Idle vehicles make way (sim/make_way.py): a free taxi parked too close ahead of a blocked busy one moves on to a
kerb place with room; one parked clear of the busy one's path stays."""

import numpy as np
import pytest

from codrive_cli.config.schema import Scenario
from codrive_cli.core.states import FREE, TO_PICKUP
from codrive_cli.sim.journal import Journal
from codrive_cli.sim.make_way import ROOM_M, SPOT_M, MakeWay
from codrive_cli.sim.router import Router
from codrive_cli.sim.world import build_world
from codrive_cli.recording import make_recorder


@pytest.fixture()
def world(tmp_path):
    sc = Scenario(map="builtin:grid-3x3", fleet={"size": 3, "wait_at": "kerb", "make_way_after_s": 4.0},
                  requests={"model": "none"}, output={"dir": str(tmp_path), "record": False})
    return build_world(sc)


def _place(world, vid, xy, heading, status=FREE):
    world.fleet.states[vid] = [xy[0], xy[1], heading, 0.0]
    world.fleet.status[vid] = status


def _stage(world, tmp_path):
    recorder = make_recorder(False)
    journal = Journal(tmp_path, recorder, 10)
    router = Router(world, journal, recorder)
    return MakeWay(world, router, journal, recorder), router


KERB_Y = -1.75 - 3.05    # the eastbound kerb of the road along y = 0: half a lane, then half a car plus 0.4 m


def _busy_at_kerb(world, router, x, goal_x):
    _place(world, 0, (x, KERB_Y), 0.0, TO_PICKUP)
    world.fleet.target_xy[0] = (goal_x, KERB_Y)
    world.fleet.set_route(0, router.route(0, np.array([goal_x, KERB_Y])))


def test_a_free_taxi_parked_close_ahead_of_a_blocked_one_moves_on_and_one_across_the_road_stays(world, tmp_path):
    stage, router = _stage(world, tmp_path)
    _busy_at_kerb(world, router, 40.0, 130.0)
    _place(world, 1, (49.0, KERB_Y), 0.0)                 # 9 m ahead at the kerb: the busy one cannot pull out
    _place(world, 2, (52.0, -KERB_Y), np.pi)              # at the westbound kerb across the road
    fleet = world.fleet
    assert stage(0.0) == 0                                # not blocked long enough yet
    assert stage(4.0) == 1
    assert fleet.routes[2] is None                        # the taxi across the road is not in the way
    moved = fleet.routes[1]
    assert moved is not None and fleet.status[1] == FREE
    end = moved.xy[-1]
    assert np.hypot(*(end - (49.0, KERB_Y))) > 30.0
    others = np.delete(fleet.states[:, :2], 1, axis=0)
    assert np.hypot(*(others - end).T).min() >= ROOM_M
    assert np.hypot(*(world.places.xy - end).T).min() < 0.5   # it waits at a kerb place
    assert stage(6.0) == 0                                # and is not sent again at once


def test_a_taxi_parked_with_room_ahead_or_a_busy_one_at_its_stop_moves_nobody(world, tmp_path):
    stage, router = _stage(world, tmp_path)
    _busy_at_kerb(world, router, 40.0, 130.0)
    _place(world, 1, (70.0, KERB_Y), 0.0)                 # 30 m ahead: room to pull out and pass
    _place(world, 2, (20.0, KERB_Y), 0.0)                 # behind
    assert stage(0.0) == 0 and stage(10.0) == 0
    _place(world, 1, (49.0, KERB_Y), 0.0)
    world.fleet.target_xy[0] = (42.0, KERB_Y)             # within the pickup radius: it is serving, not blocked
    assert stage(20.0) == 0


def test_make_way_is_off_with_null_or_on_the_lane(tmp_path):
    for fleet in ({"make_way_after_s": None, "wait_at": "kerb"}, {"wait_at": "lane"}):
        sc = Scenario(map="builtin:grid-3x3", fleet={"size": 3, **fleet}, requests={"model": "none"},
                      output={"dir": str(tmp_path), "record": False})
        world = build_world(sc)
        stage, router = _stage(world, tmp_path)
        _busy_at_kerb(world, router, 40.0, 130.0)
        _place(world, 1, (49.0, KERB_Y), 0.0)
        assert not stage.active and stage(0.0) == 0 and stage(30.0) == 0


def test_where_idle_taxis_fill_every_kerb_place_ahead_it_moves_on_to_a_free_spot_between_two(tmp_path):
    sc = Scenario(map="builtin:grid-3x3", fleet={"size": 32, "wait_at": "kerb", "make_way_after_s": 4.0},
                  requests={"model": "none"}, output={"dir": str(tmp_path), "record": False})
    world = build_world(sc)
    stage, router = _stage(world, tmp_path)
    _busy_at_kerb(world, router, 40.0, 130.0)
    _place(world, 1, (49.0, KERB_Y), 0.0)                 # in the busy one's way, as above
    xs = 56.0 + 16.0 * np.arange(15)                      # idle taxis every 16 m on both kerbs ahead: no place
    for k, x in enumerate(xs):                            # has 12 m of room, those midway have 8 m to each
        _place(world, 2 + k, (x, KERB_Y), 0.0)
        _place(world, 17 + k, (x, -KERB_Y), np.pi)
    assert stage(4.0) == 1
    end = world.fleet.routes[1].xy[-1]
    others = np.hypot(*(np.delete(world.fleet.states[:, :2], 1, axis=0) - end).T)
    assert SPOT_M <= others.min() < ROOM_M               # a free spot, though without the full room
    assert np.hypot(*(end - (49.0, KERB_Y))) > 30.0
