"""Jam-aware routing (sim/jams.py): a busy vehicle standing in its lane long enough marks a jam; busy vehicles whose
route runs through it take another way when that is cheaper, new routes avoid it, and with the option off (the
default) nothing changes."""

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from codrive_cli.config.schema import Scenario
from codrive_cli.core.states import FREE, TO_DROPOFF, TO_PICKUP
from codrive_cli.recording import make_recorder
from codrive_cli.sim.jams import SPREAD_M, JamAvoidance
from codrive_cli.sim.journal import Journal
from codrive_cli.sim.router import Router
from codrive_cli.sim.world import build_world

# builtin:grid-3x3: roads every 150 m, two lanes each way; the middle road runs along y = 150 (eastbound lanes at
# y = 148.25 and 144.75), and the goal lies on the southbound lane of the east road.
LANE_Y = 148.25
GOAL = np.array([298.25, 75.0])


def _setup(tmp_path, avoid: bool):
    sc = Scenario(map="builtin:grid-3x3", fleet={"size": 4}, requests={"model": "none"},
                  routing={"avoid_jams": avoid, "jam_after_s": 30.0, "refresh_s": 10.0},
                  output={"dir": str(tmp_path), "record": False})
    world = build_world(sc)
    recorder = make_recorder(False)
    journal = Journal(tmp_path, recorder, 10)
    router = Router(world, journal, recorder)
    fleet = world.fleet
    # vehicles 0 and 3 stand side by side in both eastbound lanes of the middle road's east block, bound for pickups
    for vid, y in ((0, LANE_Y), (3, LANE_Y - 3.5)):
        fleet.states[vid] = [225.0, y, 0.0, 0.0]
        fleet.status[vid], fleet.target_xy[vid] = TO_PICKUP, (10.0, 290.0)
    # vehicle 1 drives east in the west block, taking a passenger beyond the jam
    fleet.states[1] = [30.0, LANE_Y, 0.0, 8.0]
    fleet.status[1], fleet.target_xy[1] = TO_DROPOFF, GOAL
    fleet.set_route(1, router.route(1, GOAL))
    return world, router, JamAvoidance(world, router, journal, recorder)


def _passes(world, route, xy, within_m=1.0) -> bool:
    return bool((np.hypot(*(world.network.node_xy[route.nodes] - xy).T) < within_m).any())


def _detour_m(world, route, jammed) -> float:
    """How much longer the shortest way round the jammed nodes is (scipy's Dijkstra without them)."""
    net = world.network
    graph = net.graph.tolil()
    graph[:, jammed] = 0
    graph = graph.tocsr()
    graph.eliminate_zeros()
    return float(dijkstra(graph, indices=int(route.nodes[0]))[route.nodes[-1]]) - net.path_length(route.nodes)


def test_a_vehicle_routed_through_a_queue_that_has_stood_long_takes_another_way(tmp_path):
    world, router, jams = _setup(tmp_path, avoid=True)
    fleet, net = world.fleet, world.network
    straight = fleet.routes[1]
    jam_xy = fleet.states[0, :2]
    at = net.nearest_nodes(fleet.states[[0, 3], :2], fleet.states[[0, 3], 2])
    # the lane stretch each jam covers: its lane's nodes within SPREAD_M of it
    jammed = np.flatnonzero(np.isin(net.node_lane, net.node_lane[at]) &
                            (np.hypot(*(net.node_xy[:, None, :] - net.node_xy[at][None]).transpose(2, 0, 1))
                             .min(axis=1) <= SPREAD_M + 1e-6))
    assert _passes(world, straight, jam_xy)
    cfg = world.scenario.routing
    extra = _detour_m(world, straight, jammed)
    assert 100.0 < extra < 400.0                  # round the block to the north
    # its lane's jam costs delay_m_per_s per second stood (a lane change past both costs more), so it switches at
    # the first refresh after jam_after_s at which that exceeds the way round plus the gain
    worth = max(cfg.jam_after_s, (extra + cfg.switch_gain_m) / cfg.delay_m_per_s)
    assert jams(0.0) == 0
    t = cfg.refresh_s
    while t <= worth:
        assert jams(t) == 0 and fleet.routes[1] is straight
        t += cfg.refresh_s
    assert jams(t) == 1 and jams.switches == 1 and jams.jam_nodes == len(jammed)
    detour = fleet.routes[1]
    assert not _passes(world, detour, jam_xy)
    assert net.path_length(detour.nodes) == pytest.approx(net.path_length(straight.nodes) + extra)
    assert np.allclose(detour.xy[-1], straight.xy[-1])                  # same destination ...
    assert np.hypot(*(detour.xy[0] - fleet.states[1, :2])) < 1.0         # ... from where the vehicle is
    assert not _passes(world, router.route(1, GOAL), jam_xy)            # new routes avoid the jam too
    fleet.states[[0, 3], 3] = 5.0                                        # the queue moves on
    assert jams(t + cfg.refresh_s) == 0 and router.weights is None
    assert fleet.routes[1] is detour                                     # a switched route stays
    assert _passes(world, router.route(1, GOAL), jam_xy)                # routes are by length again


@pytest.mark.parametrize("why", ["option off", "vehicle at its stop", "vehicle free"])
def test_nothing_is_rerouted_without_a_jam(tmp_path, why):
    world, router, jams = _setup(tmp_path, avoid=why != "option off")
    fleet = world.fleet
    for vid in (0, 3):
        if why == "vehicle at its stop":
            fleet.target_xy[vid] = fleet.states[vid, :2]      # they stand there to pick someone up
        if why == "vehicle free":
            fleet.status[vid] = FREE
    straight = fleet.routes[1]
    for t in (0.0, 40.0, 80.0):
        assert jams(t) == 0
    assert fleet.routes[1] is straight and jams.switches == 0 and router.weights is None
