import math

import numpy as np
import pytest

from codrive_cli.dispatch.base import FREE, TO_DROPOFF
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


def test_lane_edges_of_a_straight_lane_are_half_a_width_either_side():
    centerline = np.stack([np.linspace(0, 10, 6), np.full(6, 5.0)], axis=1)   # driving +x at y = 5
    left, right = geo.lane_edges(centerline, 4.0)
    np.testing.assert_allclose(left[:, 1], 7.0)
    np.testing.assert_allclose(right[:, 1], 3.0)
    np.testing.assert_allclose(left[:, 0], centerline[:, 0])


def test_lane_edges_follow_a_circle():
    angle = np.linspace(0, math.pi / 2, 50)
    centerline = 20.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1)      # counter-clockwise: left is inward
    left, right = geo.lane_edges(centerline, 3.0)
    np.testing.assert_allclose(np.linalg.norm(left, axis=1), 18.5, atol=1e-2)
    np.testing.assert_allclose(np.linalg.norm(right, axis=1), 21.5, atol=1e-2)


class FakeLane:
    def __init__(self, k, width=3.0):
        self.centerline = np.stack([np.arange(k, dtype=float), np.zeros(k)], axis=1)
        self.width = width
        self.in_junction = False


def test_road_mesh_has_two_triangles_per_segment_and_valid_indices():
    mesh = geo.road_mesh([FakeLane(4), FakeLane(1), FakeLane(3)])   # the one-point lane is skipped
    assert mesh.vertices.shape == (2 * 4 + 2 * 3, 3)
    assert mesh.triangles.shape == (2 * 3 + 2 * 2, 3)
    assert mesh.triangles.max() == len(mesh.vertices) - 1
    # the surface of a 3 m wide, 3 m long lane is 9 m^2 (first lane: triangles 0..5)
    v = mesh.vertices.astype(np.float64)
    tri = v[mesh.triangles[:6]]
    area = 0.5 * np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]).sum()
    assert area == pytest.approx(9.0)


def test_colour_lookup_greys_out_unknown_codes():
    colors = geo.lookup_colors(geo.VEHICLE_COLOR_TABLE, np.array([[FREE, TO_DROPOFF, 99, -1]]))
    assert colors.shape == (1, 4, 4)
    assert tuple(colors[0, 0]) == geo.VEHICLE_COLORS[FREE]
    assert tuple(colors[0, 1]) == geo.VEHICLE_COLORS[TO_DROPOFF]
    assert tuple(colors[0, 2]) == geo.UNKNOWN_COLOR == tuple(colors[0, 3])


def test_heading_vectors_have_the_requested_length():
    states = np.array([[0.0, 0.0, math.pi / 2, 3.0], [1.0, 1.0, math.pi, 0.0]])
    np.testing.assert_allclose(geo.heading_vectors(states, 2.0), [[0, 2, 0], [-2, 0, 0]], atol=1e-6)
