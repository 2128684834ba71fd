import math

import numpy as np
import pytest

from codrive_cli.core.states import FREE, TO_DROPOFF
from codrive_cli.recording import geometry as geo


def rotate(quat, vector):
    """Rotate a 3-vector by an [x, y, z, w] quaternion (v' = q v q*)."""
    x, y, z, w = quat
    u = np.array([x, y, z])
    return 2 * np.dot(u, vector) * u + (w * w - np.dot(u, u)) * vector + 2 * w * np.cross(u, vector)


@pytest.mark.parametrize("theta", [0.0, 0.3, math.pi / 2, -2.5, math.pi])
def test_yaw_quaternion_turns_the_x_axis_onto_the_heading(theta):
    quat = geo.yaw_quaternions(np.array([theta]))[0].astype(np.float64)
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(rotate(quat, np.array([1.0, 0.0, 0.0])), [math.cos(theta), math.sin(theta), 0.0],
                               atol=1e-6)


class FakeLane:
    def __init__(self, centerline, width=3.0, in_junction=False):
        self.centerline = np.asarray(centerline, dtype=float)
        self.width = width
        self.in_junction = in_junction


def straight(k, y=0.0):
    return np.stack([np.arange(k, dtype=float), np.full(k, y)], axis=1)


def test_edges_of_a_straight_lane_are_half_a_width_either_side():
    geometry = geo.lane_geometry([FakeLane(straight(6, y=5.0), width=4.0)])   # driving +x at y = 5
    np.testing.assert_allclose(geometry.left[:, 1], 7.0)
    np.testing.assert_allclose(geometry.right[:, 1], 3.0)
    np.testing.assert_allclose(geometry.left[:, 0], np.arange(6))


def test_edges_follow_a_circle_and_lanes_stay_separate():
    angle = np.linspace(0, math.pi / 2, 50)
    arc = 20.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1)      # counter-clockwise: left is inward
    reverse = straight(3, y=-10.0)[::-1]                                # driving -x: left is -y
    geometry = geo.lane_geometry([FakeLane(arc), FakeLane(np.zeros((1, 2))), FakeLane(reverse, in_junction=True)])
    assert list(geometry.offsets) == [0, 50, 53]                        # the one-point lane is dropped
    assert list(geometry.in_junction) == [False, True]
    left, right = geo.split_lanes(geometry.left, geometry.offsets), geo.split_lanes(geometry.right, geometry.offsets)
    np.testing.assert_allclose(np.linalg.norm(left[0], axis=1), 18.5, atol=1e-2)
    np.testing.assert_allclose(np.linalg.norm(right[0], axis=1), 21.5, atol=1e-2)
    np.testing.assert_allclose(left[1][:, 1], -11.5)                    # the arc's end does not bend this lane
    np.testing.assert_allclose(right[1][:, 1], -8.5)


def test_road_mesh_has_two_triangles_per_segment_covering_the_lane_area():
    geometry = geo.lane_geometry([FakeLane(straight(4)), FakeLane(straight(3, y=10.0))])
    mesh = geo.road_mesh(geometry)
    assert mesh.vertices.shape == (2 * 7, 3)
    assert mesh.triangles.shape == (2 * (3 + 2), 3)
    assert mesh.triangles.max() == len(mesh.vertices) - 1
    v = mesh.vertices.astype(np.float64)
    tri = v[mesh.triangles]
    area = 0.5 * np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]).sum()
    assert area == pytest.approx(3.0 * 3 + 3.0 * 2)                    # 3 m wide, 3 m and 2 m long
    assert geo.road_mesh(geo.lane_geometry([])).triangles.shape == (0, 3)


def test_colour_lookup_greys_out_unknown_codes():
    colors = geo.lookup_colors(geo.VEHICLE_COLOR_TABLE, np.array([[FREE, TO_DROPOFF, 99, -1]]))
    assert colors.shape == (1, 4, 4)
    assert tuple(colors[0, 0]) == geo.VEHICLE_COLORS[FREE]
    assert tuple(colors[0, 1]) == geo.VEHICLE_COLORS[TO_DROPOFF]
    assert tuple(colors[0, 2]) == geo.UNKNOWN_COLOR == tuple(colors[0, 3])
    assert geo.pack_colors(np.array([[1, 2, 3, 4]]))[0] == 0x01020304
