"""Legible BEVs: labels never overlap, routes ahead in each vehicle's colour, lane markings and arrows."""

import itertools
import math
from types import SimpleNamespace

import numpy as np

from codrive_cli.core.states import FREE, TO_PICKUP
from codrive_cli.dispatch.base import WorldView
from codrive_cli.render import palette, render_dispatch, render_grouping
from codrive_cli.render.labels import intersects, place_labels
from codrive_cli.render.markings import compute_markings
from codrive_cli.roads import Lane
from codrive_cli.vlm.grouping import route_ahead


def lane(x0, x1, y, width=3.5, n=121):
    return Lane(centerline=np.column_stack((np.linspace(x0, x1, n), np.full(n, y))), width=width, in_junction=False,
                key=(0, 0, int(y)))


def dense_world(seed=3):
    """20 vehicles and 20 requests scattered within a 40 m square, on a four-lane road."""
    rng = np.random.default_rng(seed)
    states = np.column_stack((rng.uniform(-20, 20, (20, 2)), rng.uniform(-math.pi, math.pi, 20), np.zeros(20)))
    network = SimpleNamespace(lanes=tuple(lane(-60, 60, y) for y in (-5.25, -1.75, 1.75, 5.25)))
    status = np.where(np.arange(20) % 3 == 0, TO_PICKUP, FREE)
    return WorldView(network=network, vehicle_ids=np.arange(20), vehicle_states=states, vehicle_status=status,
                     vehicle_length=4.7, vehicle_width=1.8, request_ids=np.arange(20) + 100,
                     request_xy=rng.uniform(-20, 20, (20, 2)), onboard_destinations=np.full((20, 2), np.nan))


def test_dense_scene_labels_do_not_intersect_and_each_object_has_its_label():
    rendered = render_dispatch(dense_world(), (1024, 1024), 4.0, 1.4)
    labels = rendered.labels
    assert sorted(p.text for p in labels) == sorted([f"V{i}" for i in range(20)] + [f"R{i}" for i in range(100, 120)])
    for a, b in itertools.combinations(labels, 2):
        assert not intersects(a.box, b.box), (a, b)
    h, w = rendered.image.shape[:2]
    assert all(0 <= p.box[0] and 0 <= p.box[1] and p.box[2] <= w and p.box[3] <= h for p in labels)
    assert any(p.leader for p in labels)  # too dense for every label to sit next to its object
    for p in labels:  # each box is drawn: its dark background shows, with white text in it
        patch = rendered.image[p.box[1]:p.box[3], p.box[0]:p.box[2]]
        assert (patch == palette.TEXT).all(axis=2).any() and (patch == palette.LABEL_BOX).all(axis=2).any()


def test_smaller_dense_images_keep_labels_apart_too():
    rendered = render_dispatch(dense_world(seed=11), (640, 480), 4.0, 1.4)
    assert len(rendered.labels) == 40
    for a, b in itertools.combinations(rendered.labels, 2):
        assert not intersects(a.box, b.box)


def test_a_lone_object_keeps_its_label_right_above_it():
    anchor = (100, 100, 120, 110)
    (placed,) = place_labels([("V1", anchor, (30, 15))], [anchor], (400, 300))
    assert not placed.leader
    assert placed.box[3] <= anchor[1] and placed.box[0] < 110 < placed.box[2]  # above, centred


def test_labels_avoid_other_objects_and_reserved_boxes():
    anchor, blocker = (100, 100, 120, 110), (95, 80, 125, 99)   # something sits right above the object
    reserved = [(0, 0, 400, 60)]
    (placed,) = place_labels([("V1", anchor, (30, 15))], [anchor, blocker], (400, 300), reserved)
    assert not intersects(placed.box, blocker) and not intersects(placed.box, reserved[0])


def test_route_ahead_takes_the_next_distance_along_the_route():
    xy = np.column_stack((np.arange(0.0, 201.0), np.zeros(201)))
    route = SimpleNamespace(xy=xy, s=xy[:, 0].copy())
    ahead = route_ahead(route, 30, 50.0)
    assert ahead[0].tolist() == [30.0, 0.0] and ahead[-1].tolist() == [80.0, 0.0]
    assert route_ahead(route, 195, 50.0)[-1].tolist() == [200.0, 0.0]   # the route ends first
    assert route_ahead(None, 0, 50.0) is None


def test_grouping_view_draws_each_route_ahead_in_its_own_colour_beyond_the_reference():
    states = np.array([[-40.0, 1.75, 0.0, 8.0], [40.0, -1.75, math.pi, 8.0]])
    refs = np.stack([np.column_stack((s[0] + np.cos(s[2]) * np.linspace(0, 16, 21), np.full(21, s[1]),
                                      np.full(21, s[2]), np.full(21, 8.0))) for s in states])
    routes = [np.column_stack((np.linspace(-40, 10, 51), np.full(51, 1.75))),
              np.column_stack((np.linspace(40, -10, 51), np.full(51, -1.75)))]
    network = SimpleNamespace(lanes=(lane(-60, 60, 1.75), lane(60, -60, -1.75)))
    rendered = render_grouping(network, states, np.array([3, 8]), refs, (800, 400), 4.0, 4.7, 1.8, 1.4, routes)
    image, view = rendered.image, rendered.view

    def colour(xy):
        u, v = view.to_px(np.array([xy]))[0]
        return tuple(int(c) for c in image[v, u])

    # 40 m ahead: far past the 16 m references, on each vehicle's own route
    assert colour((0.0, 1.75)) == palette.ROUTE_COLOURS[0]
    assert colour((0.0, -1.75)) == palette.ROUTE_COLOURS[1]
    assert colour((10.0, 1.75)) == palette.ROUTE_COLOURS[0]  # the end dot


def test_markings_tell_edges_same_direction_and_opposite_neighbours_apart():
    same = compute_markings((lane(-50, 50, 0.0), lane(-50, 50, 3.5)))
    styles = sorted(m.style for m in same.markings)
    assert styles == ["dashed", "edge", "edge"]  # the shared boundary once, dashed; both outer edges solid
    opposite = compute_markings((lane(-50, 50, 0.0), lane(50, -50, 3.5)))
    assert sorted(m.style for m in opposite.markings) == ["centre", "edge", "edge"]
    for arrow in same.arrows:  # arrows point along the lane's driving direction, 25 m apart
        assert arrow.tip[0] - arrow.tail[0] > 2.5 and arrow.tip[1] == arrow.tail[1]
    assert len([a for a in same.arrows if a.lane == 0]) == 4  # at 12.5, 37.5, 62.5, 87.5 m of 100 m


def test_a_dashed_boundary_alternates_paint_and_road_and_arrows_show_on_the_lane():
    network = SimpleNamespace(lanes=(lane(-60, 60, -1.75), lane(-60, 60, 1.75)))
    world = WorldView(network=network, vehicle_ids=np.arange(1), vehicle_states=np.array([[50.0, -1.75, 0, 0]]),
                      vehicle_status=np.array([FREE]), vehicle_length=4.7, vehicle_width=1.8,
                      request_ids=np.array([1]), request_xy=np.array([[-50.0, 1.75]]),
                      onboard_destinations=np.full((1, 2), np.nan))
    rendered = render_dispatch(world, (800, 400), 4.0, 1.4)
    image, view = rendered.image, rendered.view
    u = view.to_px(np.column_stack((np.arange(-30.0, 30.0, 0.25), np.zeros(240))))
    boundary = image[u[:, 1], u[:, 0]]
    painted = (boundary == palette.LANE_MARKING).all(axis=1)
    assert 0.3 < painted.mean() < 0.7  # 3 m on, 3 m off
    assert (image == palette.LANE_ARROW).all(axis=2).sum() > 20
