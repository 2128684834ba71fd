"""On small conflicts the cooperative planner reaches the centralized IPOPT optimum of the nonlinear OCP.

IPOPT may stop at its iteration cap on the kink of the braking rows (stopping distance once at rest); its last
iterate is then still feasible, and it is the reference either way.
"""

import numpy as np
import pytest

from codrive_cli.planning import PlanningProblem, make_planner
from codrive_cli.planning.admm.collision import pair_values

pytest.importorskip("casadi")

Q = np.array([1.0, 1.0, 0.0, 0.1])
R = np.array([10.0, 0.1])


def _cost(plan, refs):
    return float(((plan.states[:, 1:] - refs[:, 1:]) ** 2 * Q).sum() + (plan.controls ** 2 * R).sum())


@pytest.mark.parametrize("case", ["crossing", "head-on", "closing on a slower car"])
def test_admm_cost_within_one_percent_of_ipopt(vehicle, timing, line, case):
    refs = {"crossing": [line(0, 0, 0.0, 10.0), line(25, -25, np.pi / 2, 10.0)],
            "head-on": [line(0, 0, 0.0, 10.0), line(40, 0.5, np.pi, 10.0)],
            "closing on a slower car": [line(0, 0, 0.0, 10.0), line(25, 0, 0.0, 4.0)]}[case]
    refs = np.stack(refs)
    problem = PlanningProblem(refs[:, 0].copy(), refs, np.array([4, 9]), 0.1)
    plans = {name: make_planner(name, {}, vehicle, timing).plan(problem) for name in ("admm", "centralized")}
    independent = make_planner("independent", {}, vehicle, timing).plan(problem)
    geom = make_planner("admm", {}, vehicle, timing).geometry
    assert pair_values(independent.states[0], independent.states[1], geom)[0] < -1.0  # a real conflict
    for plan in plans.values():
        assert pair_values(plan.states[0], plan.states[1], geom)[0] >= -1e-3
    assert _cost(plans["admm"], refs) == pytest.approx(_cost(plans["centralized"], refs), rel=0.01)
