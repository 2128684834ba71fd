"""BEV rendering: the world-to-pixel map, and that every object shows in its class colour where it is."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from codrive_cli.core.states import FREE, SCRIPTED, TO_DROPOFF, TO_PICKUP
from codrive_cli.dispatch.base import WorldView
from codrive_cli.render import decode_png, dispatch_view, encode_png, fit_view, grouping_view, palette
from codrive_cli.render.bev import View
from codrive_cli.roads import Lane

SIZE, PX_PER_M, OFFSET = (400, 300), 4.0, 1.4


def straight_road(x0=-60.0, x1=60.0, y=0.0, width=3.5):
    line = np.column_stack((np.linspace(x0, x1, 121), np.full(121, y)))
    return SimpleNamespace(lanes=(Lane(centerline=line, width=width, in_junction=False, key=(0, 0, 0)),))


def world(states, status, request_xy, network=None):
    states = np.asarray(states, dtype=float)
    request_xy = np.asarray(request_xy, dtype=float).reshape(-1, 2)
    return WorldView(network=network or straight_road(), vehicle_ids=np.arange(len(states)), vehicle_states=states,
                     vehicle_status=np.asarray(status), vehicle_length=4.7, vehicle_width=1.8,
                     request_ids=np.arange(len(request_xy)) + 10, request_xy=request_xy,
                     onboard_destinations=np.full((len(states), 2), np.nan))


def colour_at(image, view, xy):
    u, v = view.to_px(np.array([xy]))[0]
    return tuple(int(c) for c in image[v, u])


def test_view_maps_world_axes_to_image_axes():
    view = View(center=(10.0, 5.0), px_per_m=4.0, width=200, height=100)
    px = view.to_px(np.array([[10.0, 5.0], [12.5, 5.0], [10.0, 7.5]]))
    assert px.tolist() == [[100, 50], [110, 50], [100, 40]]  # +x right, +y up
    assert view.world_bounds() == (-15.0, -7.5, 35.0, 17.5)


def test_fit_view_keeps_the_scale_when_the_action_fits_and_zooms_out_when_not():
    near = fit_view(np.array([[0.0, 0.0], [10.0, 10.0]]), (400, 300), 4.0, margin_m=5.0)
    assert near.px_per_m == 4.0 and near.center == (5.0, 5.0)
    far = fit_view(np.array([[0.0, 0.0], [390.0, 10.0]]), (400, 300), 4.0, margin_m=5.0)
    assert far.px_per_m == pytest.approx(400 / 400.0)  # span 390 + 2 * 5 m across 400 px
    assert far.center == (195.0, 5.0)


def test_dispatch_view_draws_each_object_in_its_class_colour():
    states = [[-20, 0, 0, 0], [0, 0, math.pi, 5], [20, 0, 0, 5], [35, 0, 0, 3]]
    status = [FREE, TO_PICKUP, TO_DROPOFF, SCRIPTED]
    image, view = dispatch_view(world(states, status, [[-30, 8], [10, -8]]), SIZE, PX_PER_M, OFFSET)
    assert image.shape == (300, 400, 3) and image.dtype == np.uint8
    box_centre = lambda s: (s[0] + OFFSET * math.cos(s[2]), s[1] + OFFSET * math.sin(s[2]))  # noqa: E731
    # sample beside the centre line of each box (the heading arrow runs along it)
    side = lambda s: (box_centre(s)[0] - 1.5 * math.cos(s[2]), box_centre(s)[1] + 0.5)  # noqa: E731
    assert colour_at(image, view, side(states[0])) == palette.FREE
    assert colour_at(image, view, side(states[1])) == palette.OCCUPIED
    assert colour_at(image, view, side(states[2])) == palette.OCCUPIED
    assert colour_at(image, view, side(states[3])) == palette.SCRIPTED
    assert colour_at(image, view, (-30, 8)) == palette.REQUEST
    assert colour_at(image, view, (10, -8)) == palette.REQUEST
    assert colour_at(image, view, (-52, 0.8)) == palette.ROAD        # lane surface away from objects and arrows
    assert colour_at(image, view, (-52, 0.0)) == palette.CENTRELINE  # 1-px centre line
    assert colour_at(image, view, (-52, 1.75)) == palette.LANE_MARKING  # a lone lane: solid edge lines
    assert colour_at(image, view, (-52, -1.75)) == palette.LANE_MARKING
    assert colour_at(image, view, (-52, 12.0)) == palette.BACKGROUND


def test_heading_arrow_points_forward_and_labels_sit_above_the_objects():
    state = [0.0, 0.0, 0.0, 0.0]
    image, view = dispatch_view(world([state], [FREE], [[0, -20]]), SIZE, PX_PER_M, OFFSET)
    front = OFFSET + 4.7 / 2
    assert colour_at(image, view, (front + 1.5, 0.0)) == palette.ARROW      # ahead of the bumper
    assert colour_at(image, view, (-front + OFFSET - 1.5, 0.0)) != palette.ARROW  # nothing behind
    u, v = view.to_px(np.array([[OFFSET, 0.0]]))[0]
    above = image[v - 25:v - 4, u - 15:u + 15]
    assert (above == palette.TEXT).all(axis=2).sum() > 10  # the "V0" label
    u, v = view.to_px(np.array([[0.0, -20.0]]))[0]
    above = image[v - 30:v - 6, u - 15:u + 15]
    assert (above == palette.TEXT).all(axis=2).sum() > 10  # the "R10" label


def test_grouping_view_shows_every_vehicle_sky_blue_with_its_reference_in_its_own_colour():
    states = np.array([[-10.0, 0.0, 0.0, 8.0], [10.0, 0.0, 0.0, 8.0]])
    refs = np.stack([np.column_stack((s[0] + np.cos(s[2]) * np.linspace(0, 16, 21), np.zeros(21),
                                      np.full(21, s[2]), np.full(21, 8.0))) for s in states])
    image, view = grouping_view(straight_road(), states, np.array([4, 7]), refs, SIZE, PX_PER_M, 4.7, 1.8, OFFSET)
    for s in states:
        centre = (s[0] + OFFSET * math.cos(s[2]), 0.5)
        assert colour_at(image, view, centre) == palette.SKY_BLUE
    for i, s in enumerate(states):  # the reference end: a dot in the vehicle's colour
        assert colour_at(image, view, (s[0] + 16 * math.cos(s[2]), 0.0)) == palette.ROUTE_COLOURS[i]
    assert not (image == palette.FREE).all(axis=2).any()


def test_png_round_trip_is_lossless():
    image, _ = dispatch_view(world([[0, 0, 0, 0]], [FREE], [[5, 5]]), SIZE, PX_PER_M, OFFSET)
    data = encode_png(image)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert np.array_equal(decode_png(data), image)
