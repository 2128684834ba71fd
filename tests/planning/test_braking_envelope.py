"""The braking envelope in closed loop: a car at cruise speed passing taxis parked at the kerb keeps its lane with
the closest-approach normals (collision.brake_normal), and still stops for one parked in its lane."""

import numpy as np
import pytest

from codrive_cli.core.bicycle import step_fleet
from codrive_cli.planning import PlanningProblem, make_planner

H, DT = 20, 0.1


def _drive(vehicle, timing, options, parked, seconds=8.0):
    """One car from (0, 0) east at 10 m/s along y = 0, re-planned every 2 s round standing cars `parked` (K, 4);
    returns its executed states (steps, 4)."""
    planner = make_planner("admm", options, vehicle, timing)
    parked = np.asarray(parked, float)
    state, log = np.array([0.0, 0.0, 0.0, 10.0]), []
    for k in range(int(seconds / DT)):
        if k % H == 0:
            ref = np.zeros((H + 1, 4))
            ref[:, 0] = state[0] + 10.0 * DT * np.arange(H + 1)
            ref[:, 3] = 10.0
            refs = np.concatenate([ref[None], np.repeat(parked[:, None], H + 1, axis=1)])
            plan = planner.plan(PlanningProblem(states=np.concatenate([state[None], parked]), references=refs,
                                                vehicle_ids=np.arange(1 + len(parked)), dt=DT, t=k * DT))
            start = k
        j = k - start
        error = state - plan.states[0, j]
        u = np.clip(plan.controls[0, j] + plan.gains[0, j] @ error, [-0.6, -5.0], [0.6, 3.0])
        log.append(state)
        state = step_fleet(state[None], u[None], DT, vehicle.wheelbase)[0]
    return np.array(log)


KERB = [[40.0 + 7.0 * m, -3.05, 0.0, 0.0] for m in range(3)]   # three taxis at the kerb: 1.25 m of box gap


@pytest.mark.parametrize("normal, swerve", [("terminal", True), ("closest", False)])
def test_passing_taxis_parked_at_the_kerb(normal, swerve, vehicle, timing):
    log = _drive(vehicle, timing, {"collision": {"brake_normal": normal}}, KERB)
    assert log[:, 3].min() > 9.5                                     # never brakes: nothing is in its way
    if swerve:
        assert np.abs(log[:, 1]).max() > 0.3                         # the terminal normal sees a conflict
    else:
        assert np.abs(log[:, 1]).max() < 0.02 and np.abs(log[:, 2]).max() < 0.005


@pytest.mark.parametrize("normal", ["terminal", "closest"])
def test_a_car_parked_in_the_lane_is_stopped_for(normal, vehicle, timing):
    log = _drive(vehicle, timing, {"collision": {"brake_normal": normal}}, [[45.0, 0.0, 0.0, 0.0]], seconds=10.0)
    front = log[:, 0] + vehicle.wheelbase + 0.95                      # front bumper (rear axle + b + overhang)
    assert front.max() < 45.0 - 0.95 and abs(log[-1, 3]) < 0.1       # stops behind the parked car's rear
