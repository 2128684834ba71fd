"""Turning loops: Dubins paths against closed forms, and the builder laying them in place of hairpins."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from codrive_cli.roads.builder import (MIN_TURN_RADIUS_M, LaneChangeRequests, LaneDraft, assemble, is_hairpin,
                                      resample_polyline)
from codrive_cli.roads.turning import dubins_path, path_end, sample_path

R = 4.0


def _curvature(xy: np.ndarray) -> np.ndarray:
    """Discrete curvature [1/m] of a polyline: heading change per metre between consecutive segments."""
    seg = np.diff(xy, axis=0)
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs((np.diff(heading) + math.pi) % (2 * math.pi) - math.pi)
    return turn / (0.5 * (np.hypot(*seg[:-1].T) + np.hypot(*seg[1:].T)))


@pytest.mark.parametrize("end, heading, length", [
    ((0.0, 2 * R), math.pi, math.pi * R),        # U-turn two radii across: a half circle
    ((R, R), math.pi / 2, math.pi * R / 2),      # quarter circle to the left
    ((R, -R), -math.pi / 2, math.pi * R / 2),    # ... and to the right
    ((25.0, 0.0), 0.0, 25.0),                    # straight on
])
def test_dubins_paths_match_closed_forms(end, heading, length):
    path = dubins_path((0.0, 0.0), 0.0, end, heading, R)
    assert path.length == pytest.approx(length, abs=1e-9)


def test_a_u_turn_narrower_than_the_turning_circle_is_the_symmetric_keyhole():
    """Right by a, left by pi + 2a, right by a, all of radius R, ends heading back; a is found by root-finding on
    the lateral offset w, by geometry independent of the Dubins formulas, and the length is R (pi + 4a)."""
    w = 3.2

    def lateral(a):   # lateral offset of the keyhole's end for a first swing of a [rad]
        pose = (0.0, 0.0, 0.0)
        for kind, turn in (("R", a), ("L", math.pi + 2 * a), ("R", a)):
            x, y, h = pose
            sign = 1.0 if kind == "L" else -1.0
            pose = (x + sign * R * (math.sin(h + sign * turn) - math.sin(h)),
                    y - sign * R * (math.cos(h + sign * turn) - math.cos(h)), h + sign * turn)
        return pose[1] - w

    a = brentq(lateral, 1e-6, math.pi / 2)
    path = dubins_path((0.0, 0.0), 0.0, (0.0, w), math.pi, R)
    assert path.word == "RLR"
    assert path.length == pytest.approx(R * (math.pi + 4 * a), rel=1e-9)


def test_every_dubins_path_lands_on_its_end_pose_within_the_turning_radius():
    rng = np.random.default_rng(7)
    for _ in range(300):
        start, end = rng.uniform(-30, 30, 2), rng.uniform(-30, 30, 2)
        h0, h1 = rng.uniform(-math.pi, math.pi, 2)
        path = dubins_path(start, h0, end, h1, R)
        x, y, h = path_end(path)
        assert np.hypot(x - end[0], y - end[1]) < 1e-6
        assert abs((h - h1 + math.pi) % (2 * math.pi) - math.pi) < 1e-6
        assert path.length >= np.hypot(*(end - start)) - 1e-9   # never shorter than the chord
        xy, heading = sample_path(path, 0.5)
        assert np.allclose(xy[0], start) and abs(heading[0] - (h0 + math.pi) % (2 * math.pi) + math.pi) < 1e-9
        assert (_curvature(np.vstack((xy, end))) <= 1.01 / R).all()   # chords: a hair above 1 / R


def _lane(points, successors, in_junction=False, step=1.0):
    xy, heading, end = resample_polyline(np.asarray(points, float), step)
    return LaneDraft(xy, heading, end, 3.2, in_junction, (len(points), in_junction, float(points[0][0])),
                     successors)


def test_the_builder_lays_a_drivable_loop_in_place_of_a_dead_ends_u_turn():
    """A two-way street with netconvert-like U-turns of 1.6 m radius at both ends: without the loops the only way
    round needs a turn no car makes; with them every lane stays in the network, starts and ends where it did, and
    no stretch of it turns tighter than MIN_TURN_RADIUS_M."""
    arc = lambda cx, cy, a0, a1: [(cx + 1.6 * math.cos(a), cy + 1.6 * math.sin(a)) for a in np.linspace(a0, a1, 9)]
    east = _lane([(0.0, 0.0), (60.0, 0.0)], [1])
    turn_east = _lane(arc(60.0, 1.6, -math.pi / 2, math.pi / 2), [2], in_junction=True)
    west = _lane([(60.0, 3.2), (0.0, 3.2)], [3])
    turn_west = _lane(arc(0.0, 1.6, math.pi / 2, 3 * math.pi / 2), [0], in_junction=True)
    original = [(d.node_xy[0].copy(), d.end_xy.copy()) for d in (east, turn_east, west, turn_west)]
    net = assemble("dead-ends", [east, turn_east, west, turn_west], LaneChangeRequests(), 1.0)
    assert net.pruned.hairpins == 2 and net.pruned.nodes == 0 and len(net.lanes) == 4
    for lane, (first, end) in zip(net.lanes, original):
        assert np.allclose(lane.centerline[0], first) and np.allclose(lane.centerline[-1], end)
    loops = [lane.centerline for lane in net.lanes if lane.in_junction]
    for loop in loops:
        assert (_curvature(loop) <= 1 / MIN_TURN_RADIUS_M + 0.02).all()
        assert np.hypot(*np.diff(loop, axis=0).T).sum() > math.pi * MIN_TURN_RADIUS_M   # longer than a half circle


@pytest.mark.parametrize("radius, sweep, hairpin", [
    (1.6, math.pi, True),                     # netconvert's dead-end U-turn
    (3.0, 5 * math.pi / 6, True),            # turning back by 150 deg, too tight
    (MIN_TURN_RADIUS_M + 1.0, math.pi, False),  # a U-turn a car drives
    (1.6, math.pi / 2, False),                # a tight right-angle corner is not turning back
])
def test_hairpins_are_lanes_turning_back_tighter_than_a_car(radius, sweep, hairpin):
    points = [(radius * math.sin(a), radius - radius * math.cos(a)) for a in np.linspace(0, sweep, 15)]
    assert is_hairpin(_lane([(-10.0, 0.0)] + points, [])) is hairpin
