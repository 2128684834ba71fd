import math

import numpy as np
import pytest

from codrive_cli.roads import make_route


def _gaps(xy):
    return np.hypot(*np.diff(xy, axis=0).T)


def test_straight_line_is_densified_with_exact_endpoints_and_constant_heading():
    route = make_route(np.array([[0.0, 0.0], [30.0, 40.0]]), step_m=1.0)
    assert np.allclose(route.xy[0], [0, 0]) and np.allclose(route.xy[-1], [30, 40])
    assert _gaps(route.xy).max() <= 1.0 + 1e-9
    assert np.allclose(route.heading, math.atan2(40, 30))
    assert route.length == pytest.approx(50.0)
    assert route.s[0] == 0.0 and np.all(np.diff(route.s) > 0)
    assert route.nodes.size == 0


def test_circle_headings_follow_the_tangent():
    radius = 20.0
    angle = np.linspace(0.0, 1.5 * math.pi, 200)
    points = radius * np.column_stack((np.cos(angle), np.sin(angle)))
    route = make_route(points, step_m=0.5)
    theta = np.arctan2(route.xy[:, 1], route.xy[:, 0])
    tangent = np.unwrap(theta) + math.pi / 2
    err = (route.heading - tangent + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(err[5:-5]).max() < 0.02
    assert np.all(np.abs(np.diff(route.heading)) < 0.1)  # unwrapped: no 2 pi jumps


def test_smoothing_reduces_lateral_noise_and_keeps_endpoints():
    rng = np.random.default_rng(1)
    x = np.arange(0.0, 101.0)
    noisy = np.column_stack((x, rng.normal(0.0, 0.3, x.size)))
    noisy[0, 1] = noisy[-1, 1] = 0.0
    route = make_route(noisy, step_m=1.0)
    assert np.allclose(route.xy[0], noisy[0]) and np.allclose(route.xy[-1], noisy[-1])
    inner = (route.xy[:, 0] > 10) & (route.xy[:, 0] < 90)
    assert np.abs(route.xy[inner, 1]).std() < 0.5 * np.abs(noisy[10:90, 1]).std()
    raw_turning = np.abs(np.diff(np.arctan2(np.diff(noisy[:, 1]), np.diff(noisy[:, 0])))).sum()
    assert np.abs(np.diff(route.heading)).sum() < 0.3 * raw_turning
    assert _gaps(route.xy).max() <= 1.0 + 1e-9


def test_one_and_two_point_paths():
    one = make_route(np.array([[3.0, 4.0]]))
    assert one.xy.shape == (1, 2) and one.length == 0.0 and one.heading.shape == (1,)
    two = make_route(np.array([[0.0, 0.0], [0.0, 0.5]]))
    assert two.xy.shape == (2, 2) and two.heading == pytest.approx([math.pi / 2] * 2)
    dup = make_route(np.array([[1.0, 1.0], [1.0, 1.0], [2.0, 1.0]]))
    assert dup.xy.shape == (2, 2) and dup.length == pytest.approx(1.0)


def test_window_and_order_are_clipped_for_short_paths():
    points = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.5], [3.0, 0.0]])  # 4 points: window 3, order 2
    route = make_route(points, step_m=5.0, window=15, order=3)
    assert route.xy.shape == (4, 2)
    assert np.allclose(route.xy[[0, -1]], points[[0, -1]])


def test_locate_progresses_monotonically_on_a_route_that_doubles_back_next_to_itself():
    # 60 m east on y = 0, a half turn of radius 1.75 m, 60 m back west on y = 3.5 (the opposite lane).
    out = np.column_stack((np.arange(0.0, 61.0), np.zeros(61)))
    turn_angle = np.linspace(-math.pi / 2, math.pi / 2, 8)[1:-1]
    turn = np.column_stack((60 + 1.75 * np.cos(turn_angle), 1.75 + 1.75 * np.sin(turn_angle)))
    back = np.column_stack((np.arange(60.0, -1.0, -1.0), np.full(61, 3.5)))
    route = make_route(np.vstack((out, turn, back)), step_m=1.0, window=3, order=1)
    # A vehicle driving the legs 1.4 m off the route towards the other leg (2.1 m away from it).
    toward_other_leg = np.where(route.xy[:, 0] > 58.0, 0.0, np.where(route.xy[:, 1] < 1.75, 1.4, -1.4))
    index = 0
    found = []
    for k in range(0, len(route.xy), 3):
        index = route.locate(route.xy[k] + [0.0, toward_other_leg[k]], index)
        found.append(index)
    assert found == list(range(0, len(route.xy), 3))
    # The global nearest point jumps to the other leg, which is why locate searches forward only.
    jumped = [route.nearest_index(route.xy[k] + [0.0, 2.0]) for k in range(5, 50)]
    assert all(route.s[j] > 60.0 for j in jumped)


def test_locate_window_limits_the_search():
    route = make_route(np.column_stack((np.arange(0.0, 101.0), np.zeros(101))))
    assert route.locate([80.0, 0.0], hint=0, window_m=30.0) == 30
    assert route.locate([80.0, 0.0], hint=60, window_m=30.0) == 80
    assert route.locate([5.0, 0.0], hint=60) == 60  # never goes back


def test_densify_splits_long_segments_evenly():
    from codrive_cli.roads.routing import densify

    out = densify(np.array([[0.0, 0.0], [2.5, 0.0], [3.0, 0.0]]), step_m=1.0)
    assert np.allclose(out[:, 0], [0.0, 2.5 / 3, 5.0 / 3, 2.5, 3.0]) and np.allclose(out[:, 1], 0.0)


def _curvature(route):
    d1 = np.gradient(route.xy, route.s, axis=0)
    d2 = np.gradient(d1, route.s, axis=0)
    return np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def test_lead_in_rejoins_the_route_ahead_from_a_pose_beside_it_within_the_turning_radius():
    from codrive_cli.roads.routing import lead_in

    route = make_route(np.array([[0.0, 0.0], [100.0, 0.0]]), step_m=0.5)
    pose = np.array([10.0, 2.5, math.radians(-30.0)])   # pushed 2.5 m to the left, turned 30 deg toward the lane
    max_curvature = math.tan(0.6) / 2.8
    joined = lead_in(route, pose, start_index=20, ahead_m=15.0, max_curvature=max_curvature, step_m=0.5)
    assert joined is not None
    assert joined.xy[0] == pytest.approx(pose[:2], abs=1e-6)
    assert joined.heading[0] == pytest.approx(pose[2], abs=0.05)      # leaves along the vehicle's heading
    assert joined.xy[-1] == pytest.approx(route.xy[-1], abs=1e-6)
    assert np.all(np.diff(joined.xy[:, 0]) > 0)                       # forward all the way, no loop back
    on_lane = joined.xy[:, 0] >= 10.0 + 15.0 + 1.0
    assert np.abs(joined.xy[on_lane, 1]).max() < 0.05                 # the rest is the route itself
    assert _curvature(joined).max() <= 1.05 * max_curvature
    # a vehicle turned back against the route cannot join it that close, nor can any joint lie past the end
    assert lead_in(route, np.array([10.0, 2.5, math.radians(150.0)]), 20, 15.0, max_curvature) is None
    assert lead_in(route, pose, 20, 95.0, max_curvature) is None
