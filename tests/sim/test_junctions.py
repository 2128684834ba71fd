"""Junction admission (sim/junctions.py) and signals (sim/signals.py) on a generated grid town: junction clusters,
passage conflicts, first come first served, don't block the box, signal phases and their actuation, and closed
loops through busy junctions without collisions."""

import numpy as np
import pytest

from codrive_cli.config import validate
from codrive_cli.config.schema import Scenario
from codrive_cli.roads.default_town import build_grid_town
from codrive_cli.sim.episode import run_episode
from codrive_cli.sim.junctions import JunctionControl, junction_labels, passages_conflict, route_passages
from codrive_cli.sim.signals import approach_phase, junction_axes
from support import tiny_scenario

SPACING = 100.0   # junctions at 0, 100, 200 m; the one under test at (100, 100)


@pytest.fixture(scope="module")
def town():
    return build_grid_town(3, 3, spacing_m=SPACING)


class _Fleet:
    def __init__(self, routes, speeds):
        self.routes = list(routes)
        self.states = np.array([[r.xy[0, 0], r.xy[0, 1], r.heading[0], v] for r, v in zip(routes, speeds)])
        self.progress = np.zeros(len(routes), dtype=np.int64)

    def __len__(self):
        return len(self.routes)


class _World:
    def __init__(self, network, routes, speeds, **junctions):
        self.scenario = Scenario(junctions={"control": "admission", **junctions})
        self.network, self.fleet = network, _Fleet(routes, speeds)


def _route(town, start, goal, heading):
    route = town.route(np.array(start, float), np.array(goal, float), heading)
    assert route is not None
    return route


def _arms(town, d):
    """Straight routes through junction (100, 100) starting d [m] from its centre: from the west, south, east."""
    return {"west": _route(town, (100 - d, 98.0), (160, 98.0), 0.0),
            "south": _route(town, (102.0, 100 - d), (102.0, 160), np.pi / 2),
            "east": _route(town, (100 + d, 102.0), (40, 102.0), np.pi)}


def test_every_junction_of_a_grid_town_is_one_cluster(town):
    labels = junction_labels(town.node_xy, town.node_in_junction)
    assert labels.max() + 1 == 9
    for label in range(9):
        xy = town.node_xy[labels == label]
        centre = np.round(xy.mean(axis=0) / SPACING) * SPACING
        assert np.abs(xy - centre).max() < 13.0          # the 12 m half-size box of default_town
    assert (labels[~town.node_in_junction] == -1).all()


def test_crossing_passages_conflict_and_opposite_straights_do_not(town):
    labels = junction_labels(town.node_xy, town.node_in_junction)
    arms = _arms(town, 40.0)
    paths = {}
    for name, route in arms.items():
        (p,) = [p for p in route_passages(route, labels, town.node_xy, 4.7) if p.junction == labels[
            np.argmin(np.hypot(*(town.node_xy - 100.0).T))]]
        assert route.s[p.i_in] < 40.0 - 10.0 < route.s[p.i_out]
        paths[name] = route.xy[p.i_in:p.i_tail + 1]
    assert passages_conflict(paths["west"], paths["south"], 2.8)
    assert not passages_conflict(paths["west"], paths["east"], 2.8)
    assert not passages_conflict(paths["west"], paths["west"] + [0.0, 0.3], 2.8)   # a platoon on one entry lane


def test_first_to_ask_goes_first_and_the_conflicting_one_stops_before_the_entry(town):
    near, far = _arms(town, 22.0), _arms(town, 200.0)
    world = _World(town, [near["west"], far["south"]], [5.0, 5.0])
    control = JunctionControl(world)
    assert np.isinf(control.stop_lines(0.0)).all()            # only the western car asks: it is admitted
    world.fleet.routes[1] = near["south"]                     # the southern car arrives, closer than the first
    world.fleet.states[1] = [*near["south"].xy[0], near["south"].heading[0], 5.0]
    stop = control.stop_lines(2.0)
    assert np.isinf(stop[0])
    (entry,) = [p for p in control.passages(1, near["south"]) if p.i_in > 0][:1]
    assert stop[1] < near["south"].s[entry.i_in] - control.front_m
    assert control.holds == 1


def test_compatible_passages_share_the_junction(town):
    arms = _arms(town, 22.0)
    control = JunctionControl(_World(town, [arms["west"], arms["east"]], [5.0, 5.0]))
    assert np.isinf(control.stop_lines(0.0)).all()


def test_no_vehicle_enters_when_its_exit_lane_is_blocked(town):
    arms = _arms(town, 22.0)
    exit_queue = _route(town, (120.0, 98.0), (160, 98.0), 0.0)   # a car standing just past the exit
    world = _World(town, [arms["west"], exit_queue], [5.0, 0.0])
    stop = JunctionControl(world).stop_lines(0.0)
    assert np.isfinite(stop[0])


def test_a_route_that_starts_in_the_box_does_not_let_a_waiting_vehicle_in(town):
    # A car re-routed while it waits at the stop line gets a route from the first junction node: it must still ask,
    # and wait for the crossing car already inside, rather than count as inside because of where its route starts.
    crossing = _route(town, (102.0, 95.0), (102.0, 160), np.pi / 2)     # northbound, its front in the box
    labels = junction_labels(town.node_xy, town.node_in_junction)
    box_xy = town.node_xy[labels == labels[np.argmin(np.hypot(*(town.node_xy - 100.0).T))]]
    from_box = _route(town, (box_xy[:, 0].min() + 0.5, 98.0), (160, 98.0), 0.0)
    assert town.node_in_junction[from_box.nodes[0]]
    world = _World(town, [crossing, from_box], [5.0, 0.0])
    control = JunctionControl(world)
    world.fleet.states[1, 0] = box_xy[:, 0].min() - control.front_m - 1.0   # front bumper 1 m before the box
    stop = control.stop_lines(0.0)
    assert np.isinf(stop[0])                      # the crossing car is inside: it goes on
    assert np.isfinite(stop[1])                   # the waiting car is held at its line
    world.fleet.states[1, 0] = box_xy[:, 0].min() - control.front_m + 1.0   # its front crept 1 m in: still held
    assert np.isfinite(control.stop_lines(2.0)[1])
    world.fleet.states[1, 0] = box_xy[:, 0].min() + 1.0                     # bodily in the box: inside
    assert np.isinf(JunctionControl(world).stop_lines(0.0)[1])


def test_a_refused_vehicle_that_overshoots_its_stop_line_is_still_held(town):
    near = _arms(town, 22.0)
    world = _World(town, [near["south"], near["west"]], [5.0, 5.0])
    control = JunctionControl(world)
    stop = control.stop_lines(0.0)
    assert np.isinf(stop[0]) and np.isfinite(stop[1])       # the southern car asked first (ties: by gap, id)
    route = near["west"]
    (entry,) = [p for p in control.passages(1, route)][:1]
    s_over = route.s[entry.i_in] - control.front_m + 0.8     # its front 0.8 m past the entry line
    world.fleet.states[1] = [*route.xy[np.searchsorted(route.s, s_over)], route.heading[0], 0.5]
    assert np.isfinite(control.stop_lines(2.0)[1])


@pytest.mark.parametrize("speed, admitted", [(8.0, True), (2.0, False), (0.0, False)])
def test_a_crossing_car_already_through_the_conflict_lets_the_next_one_go_in_time(town, speed, admitted):
    # The western car is in the box, its rear axle 4 m short of the southern car's lane. At 8 m/s its tail clears
    # that lane before the southern car, starting at rest at its stop line, can reach it; at 2 m/s, or standing,
    # it does not.
    west = _route(town, (60.0, 98.0), (160, 98.0), 0.0)
    south = _route(town, (102.0, 80.0), (102.0, 160), np.pi / 2)
    world = _World(town, [west, south], [speed, 0.0])
    world.fleet.states[0, 0] = 98.0
    world.fleet.progress[0] = int(np.searchsorted(west.s, 38.0))
    stop = JunctionControl(world).stop_lines(0.0)
    assert np.isinf(stop[0])
    assert np.isinf(stop[1]) == admitted


def test_signal_axes_follow_the_grid_and_opposite_arms_share_a_phase(town):
    labels = junction_labels(town.node_xy, town.node_in_junction)
    for turn in (0.0, 0.3, -0.6):
        axes = junction_axes(labels, town.graph, town.node_heading + turn)   # as if the town were turned
        assert len(axes) == 9
        off = np.angle(np.exp(4j * (axes - turn))) / 4          # the axis modulo a right angle [rad]
        assert np.abs(off).max() < np.radians(0.5)
    assert approach_phase(0.05, 0.0) == approach_phase(np.pi - 0.05, 0.0) == 0          # eastbound, westbound
    assert approach_phase(np.pi / 2, 0.0) == approach_phase(-np.pi / 2 + 0.1, 0.0) == 1  # northbound, southbound
    assert approach_phase(0.3 + np.pi / 2, 0.3) == 1


def _signals(town, routes, speeds, **timing):
    world = _World(town, routes, speeds, control="signals", **timing)
    return world, JunctionControl(world)


def test_on_red_a_vehicle_waits_even_where_admission_would_let_it_in(town):
    # The southern car asks alone: admission would let it in at once, but phase 0 (east-west) is green and holds
    # for min_green_s; then, with nobody asking on phase 0, the signal gaps out and the car goes.
    arms = _arms(town, 22.0)
    assert np.isinf(JunctionControl(_World(town, [arms["south"]], [5.0])).stop_lines(0.0)).all()
    world, control = _signals(town, [arms["south"]], [5.0], min_green_s=6.0)
    control.signals.green_since[:] = 0.0
    assert np.isfinite(control.stop_lines(2.0)[0])
    assert np.isfinite(control.stop_lines(4.0)[0])
    assert np.isinf(control.stop_lines(6.0)[0])
    assert control.signal_switches == 1 and control.holds == 2


def test_a_green_phase_serves_both_directions_and_ends_at_max_green(town):
    # All three stand 2 m before their stop lines, so each asks again at every re-plan (an admission lapses when
    # its vehicle stands before the entry): east-west demand never gaps out, and only max_green_s ends it.
    arms = _arms(town, 18.0)
    world, control = _signals(town, [arms["west"], arms["east"], arms["south"]], [0.0, 0.0, 0.0],
                              min_green_s=2.0, max_green_s=10.0)
    for t in (0.0, 4.0, 8.0):
        stop = control.stop_lines(t)
        assert np.isinf(stop[:2]).all() and np.isfinite(stop[2])
    stop = control.stop_lines(10.0)
    assert np.isfinite(stop[:2]).all() and np.isinf(stop[2])
    assert control.signal_switches == 1


def test_max_green_cannot_be_shorter_than_min_green():
    with pytest.raises(ValueError, match="max_green_s"):
        Scenario(junctions={"control": "signals", "min_green_s": 10.0, "max_green_s": 5.0})


@pytest.mark.parametrize("control", ["keep_clear", "admission", "signals"])
def test_a_busy_town_with_junction_control_serves_requests_without_collisions(tmp_path, control):
    sc = validate(tiny_scenario(fleet={"size": 16}, planner={"name": "admm"}, junctions={"control": control},
                                requests={"model": "paper", "total": 24, "per_period": [6, 10],
                                          "origin_distance": [40, 400]},
                                timing={"duration_s": 90.0}))
    summary = run_episode(sc, out_dir=tmp_path).summary
    assert summary["collisions"] == 0 and summary["reversing_samples"] == 0
    assert summary["junction_holds"] > 0 or control == "keep_clear"   # (it stops vehicles only for a knot)
    assert summary["response_rate"] > 0.5
    assert (summary["signal_switches"] > 0) == (control == "signals")


@pytest.mark.parametrize("speed, admitted", [(8.0, True), (2.0, True), (0.0, False)])
def test_keep_clear_leaves_moving_crossings_to_the_planner_and_stops_vehicles_only_for_standing_ones(
        town, speed, admitted):
    # The same crossing car in the box: under admission the southern car waits for it at 2 m/s; under
    # keep_clear it waits only while that car stands in its way.
    west = _route(town, (60.0, 98.0), (160, 98.0), 0.0)
    south = _route(town, (102.0, 80.0), (102.0, 160), np.pi / 2)
    world = _World(town, [west, south], [speed, 0.0], control="keep_clear")
    world.fleet.states[0, 0] = 98.0
    world.fleet.progress[0] = int(np.searchsorted(west.s, 38.0))
    control = JunctionControl(world)
    stop = control.stop_lines(0.0)
    assert np.isinf(stop[0])
    assert np.isinf(stop[1]) == admitted
    world.fleet.states[0, 3] = 0.0
    for t in (2.0, 4.0, 6.0, 8.0):      # waiting never reserves the junction: the standing car is not held back
        assert np.isinf(control.stop_lines(t)[0])


def test_keep_clear_still_keeps_vehicles_out_of_a_blocked_exit(town):
    arms = _arms(town, 22.0)
    exit_queue = _route(town, (120.0, 98.0), (160, 98.0), 0.0)
    world = _World(town, [arms["west"], exit_queue], [5.0, 0.0], control="keep_clear")
    assert np.isfinite(JunctionControl(world).stop_lines(0.0)[0])


def test_a_vehicle_kept_out_of_a_full_exit_takes_another_exit_after_detour_after_s(tmp_path):
    # On the default town: a car stands at its stop line before a junction it means to cross straight on, and a
    # car stands just past the far side, in its exit lane. After detour_after_s it gets a new route through another
    # exit of that junction, still ending at its stop; before that it waits.
    from codrive_cli.recording import make_recorder
    from codrive_cli.sim.journal import Journal
    from codrive_cli.sim.router import Router
    from codrive_cli.sim.world import build_world

    sc = validate(tiny_scenario(fleet={"size": 2}, junctions={"control": "keep_clear", "detour_after_s": 4.0}))
    world = build_world(sc)
    net, fleet = world.network, world.fleet
    labels = junction_labels(net.node_xy, net.node_in_junction)
    centre = net.node_xy[labels == 5].mean(axis=0)                     # an inner junction of the 4 x 4 grid
    east = lambda xy: (abs(np.cos(net.node_heading)) > 0.99) & (np.cos(net.node_heading) > 0) & (
        np.hypot(*(net.node_xy - xy).T) < 3.0)
    start_xy = centre + [-20.0, -2.0]
    goal_xy = centre + [60.0, -2.0]
    assert east(start_xy).any() and east(goal_xy).any()
    recorder = make_recorder(False)
    router = Router(world, Journal(tmp_path, recorder), recorder)
    fleet.states[:] = [[*start_xy, 0.0, 0.0], [*(centre + [17.0, -2.0]), 0.0, 0.0]]
    fleet.set_route(0, router.route(0, goal_xy))
    fleet.set_route(1, None)
    control = JunctionControl(world, router)
    (passage,) = [p for p in control.passages(0, fleet.routes[0]) if p.junction == 5]
    straight_exit = fleet.routes[0].xy[passage.i_out].copy()
    for t in (0.0, 2.0):
        assert np.isfinite(control.stop_lines(t)[0])
    assert control.detours == 0
    control.stop_lines(4.0)
    assert control.detours == 1
    route = fleet.routes[0]
    detour = [p for p in control.passages(0, route) if p.junction == 5][0]   # (it may come back round the block)
    assert np.hypot(*(route.xy[detour.i_out] - straight_exit)) > 5.0      # leaves the junction elsewhere
    assert np.hypot(*(route.xy[-1] - goal_xy)) < 2.0


@pytest.mark.parametrize("head_on_apart", [False, True])
def test_keep_clear_keeps_a_passage_out_while_one_inside_meets_its_path_head_on(town, head_on_apart):
    # A car from the west drives straight through the box; a car from the east turning left (south) would meet its
    # path head on, the two headings 139 deg apart where the paths cross: with head_on_apart it waits at its line.
    # A car from the south crossing the same path at right angles is not held: the planner lets one brake.
    from_west = _route(town, (60.0, 98.0), (160, 98.0), 0.0)
    east_left = _route(town, (122.0, 102.0), (98.0, 40.0), np.pi)
    world = _World(town, [from_west, east_left], [8.0, 5.0], control="keep_clear", head_on_apart=head_on_apart)
    world.fleet.states[0, 0] = 92.0
    world.fleet.progress[0] = int(np.searchsorted(from_west.s, 32.0))
    stop = JunctionControl(world).stop_lines(0.0)
    assert np.isinf(stop[0])
    assert np.isfinite(stop[1]) == head_on_apart
    from_south = _route(town, (102.0, 78.0), (102.0, 160), np.pi / 2)
    world = _World(town, [from_west, from_south], [8.0, 5.0], control="keep_clear", head_on_apart=head_on_apart)
    world.fleet.states[0, 0] = 92.0
    world.fleet.progress[0] = int(np.searchsorted(from_west.s, 32.0))
    assert np.isinf(JunctionControl(world).stop_lines(0.0)).all()


def test_head_on_is_judged_where_the_paths_meet_not_by_the_arms(town):
    # Two straight passages from neighbouring arms conflict at right angles: not head on. A straight and the
    # opposing left turn meet head on, whichever asks.
    from codrive_cli.sim.junctions import _Claim, head_on

    labels = junction_labels(town.node_xy, town.node_in_junction)

    def claim(start, goal, heading):
        route = _route(town, start, goal, heading)
        (p,) = [p for p in route_passages(route, labels, town.node_xy, 4.7)
                if np.hypot(*(route.xy[p.i_in] - 100.0)) < 20.0]
        return _Claim(0, route, p, route.xy[p.i_in:p.i_tail + 1], 1.0, 0.0, p.i_in, 0.0)

    south_straight = claim((102.0, 70.0), (102.0, 160.0), np.pi / 2)
    east_left = claim((130.0, 102.0), (98.0, 30.0), np.pi)       # westbound, turns left to the south
    west_straight = claim((70.0, 98.0), (160.0, 98.0), 0.0)
    assert passages_conflict(west_straight.path, south_straight.path, 2.8)
    assert not head_on(west_straight, south_straight)
    assert head_on(west_straight, east_left) and head_on(east_left, west_straight)


@pytest.mark.parametrize("box_speed", [None, 5.0])
def test_box_speed_caps_references_through_junction_boxes_and_is_met_by_braking(box_speed):
    # A straight route through an inner junction of the default town: inside the box the reference speed is capped
    # at box_speed, and before it the cap follows the comfortable braking envelope down to it; without the option,
    # a straight passage keeps the cruise speed.
    from codrive_cli.sim.world import build_world

    sc = validate(tiny_scenario(fleet={"size": 1}, junctions={"box_speed": box_speed}))
    world = build_world(sc)
    net, fleet, v = world.network, world.fleet, sc.vehicle
    labels = junction_labels(net.node_xy, net.node_in_junction)
    centre = net.node_xy[labels == 5].mean(axis=0)
    route = net.route(centre + [-60.0, -2.0], centre + [60.0, -2.0], 0.0)
    fleet.set_route(0, route)
    cap = fleet.caps[0]
    near_box = np.hypot(*(route.xy[:, None, :] - net.node_xy[net.node_in_junction][None]).transpose(2, 0, 1))
    in_box = near_box.min(axis=1) < 4.0
    assert in_box.any() and not in_box[:10].any()
    first = int(np.argmax(in_box))
    before = np.arange(first - 30, first)
    if box_speed is None:
        np.testing.assert_allclose(cap[in_box & (route.s < route.s[-1] - 60.0)], v.v_ref)
        return
    assert cap[in_box].max() <= box_speed + 1e-12
    envelope = np.minimum(v.v_ref, np.sqrt(box_speed ** 2 + 2.0 * v.decel_comfort * (route.s[first] - route.s[before])))
    np.testing.assert_allclose(cap[before], envelope, rtol=1e-9)
    assert cap[int(np.argmax(route.s > route.s[first] + 40.0))] == v.v_ref   # past the box: cruise again


@pytest.mark.parametrize("merge_in_turn", [False, True])
def test_keep_clear_with_merge_in_turn_holds_a_car_bound_for_the_exit_of_one_inside(town, merge_in_turn):
    # A car from the west drives straight through the box to the east at 8 m/s; a car from the south turning right
    # into the same exit lane would reach the merge before the first has cleared it: with merge_in_turn it waits at
    # its line. A car from the south going straight on crosses the same path at right angles: not held.
    from_west = _route(town, (60.0, 98.0), (160, 98.0), 0.0)
    south_right = _route(town, (102.0, 70.0), (130.0, 98.0), np.pi / 2)
    from_south = _route(town, (102.0, 78.0), (102.0, 160), np.pi / 2)
    for other, merges in ((south_right, True), (from_south, False)):
        world = _World(town, [from_west, other], [8.0, 5.0], control="keep_clear", merge_in_turn=merge_in_turn)
        world.fleet.states[0, 0] = 92.0
        world.fleet.progress[0] = int(np.searchsorted(from_west.s, 32.0))
        stop = JunctionControl(world).stop_lines(0.0)
        assert np.isinf(stop[0])
        assert np.isfinite(stop[1]) == (merge_in_turn and merges)


def _random_routes(town, rng, count):
    """Routes between random points of the grid town (some through several junctions, some short)."""
    routes = []
    while len(routes) < count:
        start, goal = rng.uniform(-10.0, 2 * SPACING + 10.0, (2, 2))
        route = town.route(start, goal, rng.uniform(-np.pi, np.pi))
        if route is not None:
            routes.append(route)
    return routes


def _reference_passages(route, labels, node_xy, tail_m):
    """route_passages as first written: a walk over the route's nodes."""
    from codrive_cli.sim.junctions import Passage
    from codrive_cli.roads.routing import locate_index

    def locate(xy, hint, window_m):
        return int(locate_index(route.xy, route.s, float(xy[0]), float(xy[1]), int(hint), float(window_m)))

    nodes = route.nodes
    if len(nodes) == 0 or len(route.xy) < 2:
        return ()
    junction = labels[nodes]
    passages, hint, s_hint = [], 0, 0.0
    step = np.hypot(*np.diff(node_xy[nodes], axis=0).T)
    s_node = np.concatenate(([0.0], np.cumsum(step)))
    a = 0
    while a < len(nodes):
        if junction[a] < 0:
            a += 1
            continue
        b = a
        while b + 1 < len(nodes) and junction[b + 1] == junction[a]:
            b += 1
        i_in = locate(node_xy[nodes[a]], hint, s_node[a] - s_hint + 10.0)
        i_out = locate(node_xy[nodes[b]], i_in, s_node[b] - s_node[a] + 10.0)
        i_tail = int(np.searchsorted(route.s, route.s[i_out] + tail_m))
        passages.append(Passage(int(junction[a]), i_in, i_out, min(i_tail, len(route.s) - 1)))
        hint, s_hint, a = i_out, s_node[b], b + 1
    return tuple(passages)


def test_route_passages_are_the_runs_of_junction_nodes_along_the_route(town):
    # The town's own junctions, and random labels (neighbouring junctions, one-node junctions, routes starting or
    # ending in one) against the node walk.
    rng = np.random.default_rng(0)
    labels = junction_labels(town.node_xy, town.node_in_junction)
    routes = _random_routes(town, rng, 12)
    assert sum(len(route_passages(r, labels, town.node_xy, 4.7)) for r in routes) >= 12
    for labelling in [labels] + [rng.integers(-1, 3, len(labels)) for _ in range(3)]:
        for route in routes:
            assert route_passages(route, labelling, town.node_xy, 4.7) == _reference_passages(
                route, labelling, town.node_xy, 4.7)


def test_the_next_passage_kernel_matches_a_walk_over_each_vehicle_and_its_passages(town):
    # Vehicles spread along random routes (off them a little, some behind their progress index, some reversing),
    # some without a route; every other call they move on (the packed windows of their routes, kept short here, move
    # with them). Each one's next passage, arc length, gap and reach, as the per-vehicle walk computes them.
    from codrive_cli.sim.junction_kernel import ApproachParams, next_passages
    from codrive_cli.sim.route_pack import PerVehicle, RoutePack

    rng = np.random.default_rng(1)
    labels = junction_labels(town.node_xy, town.node_in_junction)
    routes = _random_routes(town, rng, 10)
    n = 60
    params = ApproachParams(3.8, 2.0, 2.0, 5.0)
    packed, passage_rows, near = RoutePack(n, spare_m=5.0), PerVehicle(n, 2), 0
    for call in range(6):
        if call % 2 == 0:
            fleet_routes = [routes[k] if k < len(routes) else None for k in rng.integers(0, len(routes) + 2, n)]
            at = [rng.integers(0, len(routes[0].s) if r is None else len(r.s)) for r in fleet_routes]
        else:
            at = [min(k + rng.integers(0, 40), len(routes[0].s if r is None else r.s) - 1)
                  for r, k in zip(fleet_routes, at)]
        states, progress = np.zeros((n, 4)), np.zeros(n, np.int64)
        for i, (route, k) in enumerate(zip(fleet_routes, at)):
            xy = (routes[0] if route is None else route).xy[k]
            states[i] = [*(xy + rng.normal(0.0, 0.5, 2)), 0.0, rng.uniform(-1.0, 12.0)]
            progress[i] = max(k - rng.integers(0, 40), 0)
        moved = packed.update(fleet_routes, progress)
        all_passages = [() if r is None else route_passages(r, labels, town.node_xy, 4.7) for r in fleet_routes]
        for i in moved:
            route = fleet_routes[i]
            passage_rows.set(i, np.array([(route.s[p.i_in], route.s[p.i_tail]) for p in all_passages[i]],
                                         np.float64).reshape(-1, 2))
        found = next_passages(states, progress, packed.lo, packed.first, packed.size, packed.rows, passage_rows.first,
                              passage_rows.size, passage_rows.rows, params)
        for i, (route, passages) in enumerate(zip(fleet_routes, all_passages)):
            if route is None or not passages:
                assert found.passage[i] == -1
                continue
            s_now = route.s[route.locate(states[i, :2], int(progress[i]))]
            ahead = [k for k, p in enumerate(passages) if route.s[p.i_tail] > s_now]
            if not ahead:
                assert found.passage[i] == -1
                continue
            p = passages[ahead[0]]
            v = max(float(states[i, 3]), 0.0)
            assert (found.passage[i], found.s_now[i]) == (ahead[0], s_now)
            assert found.gap[i] == route.s[p.i_in] - s_now - params.front_m
            assert found.reach[i] == v * v / (2.0 * params.decel) + v * params.replan_s + params.approach_margin_m
        near += (found.passage >= 0).sum()
    assert near >= 60


def test_the_geometry_kernels_answer_as_numpy_and_a_kd_tree_do_on_random_paths():
    # Where two random polylines come within a clearance (numpy's distance matrix), their closest pair of points (its
    # argmin), and whether an occupying vehicle stands within a lane half-width of one (a k-d tree's ball query).
    from scipy.spatial import cKDTree

    from codrive_cli.sim.junction_kernel import closest_pair, occupied_near
    from codrive_cli.sim.junctions import LANE_HALF_WIDTH_M, conflict_span

    rng = np.random.default_rng(2)
    spans = occupied = 0
    for _ in range(300):
        a = np.cumsum(rng.normal(0.0, 1.0, (int(rng.integers(0, 15)), 2)), axis=0)
        b = np.cumsum(rng.normal(0.0, 1.0, (int(rng.integers(1, 15)), 2)), axis=0) + rng.uniform(-3.0, 3.0, 2)
        clearance = rng.uniform(0.5, 3.0)
        close = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2) < clearance * clearance
        expected = (None if not close.any() else
                    (int(np.flatnonzero(close.any(axis=1))[0]), int(np.flatnonzero(close.any(axis=0))[-1])))
        assert conflict_span(a, b, clearance) == expected
        spans += expected is not None
        if len(a):
            d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
            assert closest_pair(a, b) == np.unravel_index(int(np.argmin(d2)), d2.shape)
        states = np.column_stack((rng.uniform(-8.0, 8.0, (30, 2)), np.zeros((30, 2))))
        in_exit, vid = rng.random(30) < 0.5, int(rng.integers(0, 30))
        near = cKDTree(states[:, :2]).query_ball_point(b, LANE_HALF_WIDTH_M)
        expected = any(j != vid and in_exit[j] for hits in near for j in hits)
        assert occupied_near(b, states, in_exit, vid, LANE_HALF_WIDTH_M) == expected
        occupied += expected
    assert 50 < spans < 250 and 50 < occupied < 250


def test_junction_boxes_hold_the_points_their_triangulations_do(town):
    """inside_box (the hull's edges) against the triangulation's find_simplex it replaced, on random points in and
    around every junction box of the grid town (points on a hull edge, where find_simplex's walk is itself
    unsure, are left out)."""
    from scipy.spatial import Delaunay

    from codrive_cli.sim.junctions import HULL_TOLERANCE_M, inside_box, junction_boxes

    labels = junction_labels(town.node_xy, town.node_in_junction)
    boxes = junction_boxes(labels, town.node_xy)
    rng = np.random.default_rng(5)
    checked = 0
    for label, box in enumerate(boxes):
        if box is None:
            continue
        tri = Delaunay(town.node_xy[labels == label])
        span = box.hi - box.lo
        for xy in box.lo - 0.2 * span + rng.random((300, 2)) * 1.4 * span:
            if np.abs(box.normals @ xy - box.offsets).min() < 1e3 * HULL_TOLERANCE_M:
                continue
            assert inside_box(box, xy) == (tri.find_simplex(xy) >= 0)
            checked += 1
    assert checked > 1000
