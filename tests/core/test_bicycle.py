"""The exact discrete bicycle against closed-form answers."""

import math

import numpy as np
import pytest

from codrive_cli.core.bicycle import rollout, step_fleet

B = 2.8


def test_straight_line_with_constant_acceleration_matches_discrete_kinematics():
    dt, v0, a, K = 0.1, 4.0, 1.5, 50
    traj = rollout(np.array([1.0, -2.0, 0.0, v0]), np.tile([0.0, a], (K, 1)), dt, B)
    expected_x = 1.0 + K * v0 * dt + a * dt * dt * K * (K - 1) / 2
    assert traj[-1, 0] == pytest.approx(expected_x, abs=1e-9)
    assert traj[-1, 3] == pytest.approx(v0 + K * a * dt, abs=1e-12)
    assert np.all(traj[:, 1] == -2.0) and np.all(traj[:, 2] == 0.0)


def test_heading_rotates_position_update():
    theta = 0.7
    out = step_fleet(np.array([[0.0, 0.0, theta, 10.0]]), np.array([[0.0, 0.0]]), 0.1, B)[0]
    assert out[:2] == pytest.approx([math.cos(theta), math.sin(theta)], abs=1e-12)


@pytest.mark.parametrize("delta", [0.1, 0.3, -0.5])
def test_front_axle_moves_v_dt_along_the_steered_direction(delta):
    # The exact model keeps the front axle on the line of the front wheel: it moves v dt along theta + delta.
    state, dt, v = np.array([3.0, 1.0, 0.4, 8.0]), 0.1, 8.0
    nxt = step_fleet(state[None], np.array([[delta, 0.0]]), dt, B)[0]
    front = state[:2] + B * np.array([math.cos(state[2]), math.sin(state[2])])
    front_next = nxt[:2] + B * np.array([math.cos(nxt[2]), math.sin(nxt[2])])
    expected = v * dt * np.array([math.cos(state[2] + delta), math.sin(state[2] + delta)])
    assert front_next - front == pytest.approx(expected, abs=1e-12)


def _circumcentre(p, q, r):
    ax, ay, bx, by, cx, cy = *p, *q, *r
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / d
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / d
    return np.array([ux, uy])


@pytest.mark.parametrize("delta", [0.1, 0.3, 0.6])
def test_steady_turn_radius_tends_to_b_over_tan_delta(delta):
    v, exact = 5.0, B / math.tan(delta)
    errors = []
    for dt in (0.01, 0.001):
        K = int(2 * math.pi * exact / (v * dt))
        traj = rollout(np.array([0.0, 0.0, 0.0, v]), np.tile([delta, 0.0], (K, 1)), dt, B)[:, :2]
        centre = _circumcentre(traj[0], traj[K // 3], traj[2 * K // 3])
        r = np.hypot(*(traj - centre).T)
        assert np.ptp(r) < 1e-9 * exact  # a steady turn: every step lands on one circle
        errors.append(abs(r.mean() - exact) / exact)
    assert errors[1] < errors[0] / 5  # converges to the continuous radius as dt -> 0
    assert errors[1] < 1e-3


def test_discrete_turn_circle_matches_chord_geometry():
    # Each step moves f along the old heading and turns by asin(g / b): a regular polygon of radius f / (2 sin(d/2)).
    delta, v, dt = 0.3, 10.0, 0.1
    g = v * dt * math.sin(delta)
    f = B + v * dt * math.cos(delta) - math.sqrt(B * B - g * g)
    turn = math.asin(g / B)
    K = int(round(2 * math.pi / turn))
    traj = rollout(np.array([0.0, 0.0, 0.0, v]), np.tile([delta, 0.0], (K, 1)), dt, B)
    assert np.diff(traj[:, 2]) == pytest.approx(np.full(K, turn), abs=1e-12)
    assert np.ptp(traj[:, 1]) == pytest.approx(2 * f / (2 * math.sin(turn / 2)), rel=1e-3)


def test_braking_stops_at_v_min_instead_of_reversing():
    states = np.array([[0.0, 0.0, 0.0, 0.3], [0.0, 5.0, 0.0, 0.3]])
    hard_brake = np.array([[0.0, -5.0], [0.0, -5.0]])
    stopped = step_fleet(states, hard_brake, 0.1, B)  # default v_min = 0: stops after this step of v dt
    assert stopped[:, 3] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert stopped[:, 0] == pytest.approx([0.03, 0.03], abs=1e-12)
    reversing = step_fleet(states, hard_brake, 0.1, B, -2.0)  # v_min < 0 allows reversing down to -2 m/s
    assert reversing[:, 3] == pytest.approx([-0.2, -0.2], abs=1e-12)
    assert step_fleet(states, np.zeros((2, 2)), 0.1, B)[:, 3] == pytest.approx([0.3, 0.3])
