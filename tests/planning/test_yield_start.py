"""The yielding start (sqp.yielding_start): who gives way, how it stands, and what it does for a symmetric pair."""

import numpy as np
import pytest

from codrive_cli.core.bicycle import rollout
from codrive_cli.planning import PlanningProblem, make_planner
from codrive_cli.planning.traffic.starts import _give_way, yielder

REACH = 7.0
CITY_Q = [1.0, 1.0, 20.0, 2.0]   # the city scenarios' tracking weights


def test_a_follower_gives_way_to_its_leader_whatever_the_order(line):
    leader, follower = line(20, 0, 0.0, 10.0), line(5, 0, 0.0, 10.0)
    assert yielder(follower, leader, True, True, REACH) == 0
    assert yielder(leader, follower, True, True, REACH) == 1


def test_at_a_crossing_the_later_to_arrive_gives_way(line):
    early, late = line(-15, 0, 0.0, 10.0), line(0, -18, np.pi / 2, 10.0)   # 8 and 11 steps from the other's lane
    assert yielder(early, late, True, True, REACH) == 1
    assert yielder(late, early, True, True, REACH) == 0


def test_a_symmetric_pair_breaks_the_tie_by_index_and_a_standing_obstacle_never_yields(line):
    east, north = line(20, 0, np.pi, 10.0), line(0, 20, -np.pi / 2, 10.0)
    assert yielder(east, north, True, True, REACH) == 1 and yielder(north, east, True, True, REACH) == 1
    assert yielder(east, north, False, True, REACH) == 1
    assert yielder(east, north, True, False, REACH) == 0


@pytest.mark.parametrize("steer", [0.0, 0.08])
def test_giving_way_stands_at_the_stop_on_the_plans_own_path(steer):
    """A 3-s plan at 10 m/s (straight, or on a circle) re-timed to stand 15 m on: it passes 15 m by no more than a
    millimetre or two (discrete steps), stands by the end, never reverses or speeds up, and stays on the plan's
    path."""
    H, dt, b, decel = 30, 0.1, 2.8, 4.0
    u = np.zeros((H, 2))
    u[:, 0] = steer
    z = rollout(np.array([0.0, 0.0, 0.0, 10.0]), u, dt, b)
    new_z, new_u = np.empty_like(z), np.empty_like(u)
    _give_way(z, u, 15.0, decel, np.array([-0.6, -6.0]), np.array([0.6, 3.0]), dt, b, new_z, new_u)
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(new_z[:, :2], axis=0).T))))
    assert s[-1] <= 15.005 and new_z[-1, 3] == pytest.approx(0.0, abs=1e-9)
    assert (new_z[:, 3] >= 0.0).all()
    assert new_u[:, 1].min() >= -6.0 and new_z[:, 3].max() <= 10.0 + 1e-9
    # on the plan's path: every re-timed point within centimetres of the plan's polyline (shorter steps of
    # the exact bicycle trace a slightly different arc)
    assert max(_to_polyline(p, z[:, :2]) for p in new_z[:, :2]) < 0.1   # measured: 6 cm after 15 m on a 35-m circle


def _to_polyline(point, poly):
    """Distance [m] from point (2,) to the polyline poly (K, 2)."""
    a, d = poly[:-1], np.diff(poly, axis=0)
    t = np.clip(((point - a) * d).sum(axis=1) / np.maximum((d * d).sum(axis=1), 1e-12), 0.0, 1.0)
    return float(np.hypot(*(a + t[:, None] * d - point).T).min())


def _crossing(line, distance):
    """Two cars at 10 m/s, `distance` m from the crossing of their straight lanes, one from the east, one from
    the north: a symmetric pair."""
    refs = np.stack([line(distance, 0.0, np.pi, 10.0), line(0.0, distance, -np.pi / 2, 10.0)])
    return PlanningProblem(refs[:, 0].copy(), refs, np.arange(2), 0.1)


@pytest.mark.parametrize("distance", [12.0, 16.0])
def test_a_symmetric_crossing_is_solved_one_after_the_other_rather_than_side_by_side(vehicle, timing, line,
                                                                                      distance):
    """From the symmetric starts the solve stays symmetric: both cars swerve towards the same side and end side by
    side (to 3 m apart), several metres out of lane. The yielding start puts one car first: clear, cheaper by
    the planner's own cost, and a pair that ends well apart."""
    problem = _crossing(line, distance)
    plain = make_planner("admm", {"tracking": {"Q": CITY_Q}}, vehicle, timing).plan(problem)
    yielding = make_planner("admm", {"tracking": {"Q": CITY_Q}, "yield_start": {"enabled": True}}, vehicle,
                            timing).plan(problem)

    def progress(z):   # how far each car got towards and past the crossing [m]
        return np.array([distance - z[0, -1, 0], distance - z[1, -1, 1]])

    def apart(z):
        return float(np.hypot(*(z[0, -1, :2] - z[1, -1, :2])))

    assert plain.stats["max_violation_m"] < 0.02 and yielding.stats["max_violation_m"] < 0.02
    assert abs(np.subtract(*progress(plain.states))) < 0.05 and apart(plain.states) < 3.5   # symmetric
    assert abs(np.subtract(*progress(yielding.states))) > 1.0 and apart(yielding.states) > 5.0
    assert yielding.stats["cost"] < 0.8 * plain.stats["cost"]


def test_the_yielding_start_changes_nothing_where_plans_do_not_conflict(vehicle, timing, line):
    problem = _crossing(line, 60.0)
    plain = make_planner("admm", {"tracking": {"Q": CITY_Q}}, vehicle, timing).plan(problem)
    yielding = make_planner("admm", {"tracking": {"Q": CITY_Q}, "yield_start": {"enabled": True}}, vehicle,
                            timing).plan(problem)
    np.testing.assert_array_equal(plain.controls, yielding.controls)
