"""Rebalancing LP: moves match the surplus/deficit arithmetic and go to the nearest deficits."""

import numpy as np
import pytest

from codrive_cli.pooling.rebalancing import CellGrid, arrival_rates, plan_rebalancing, transport

GRID = CellGrid((0.0, 0.0), 100.0, (2, 1))  # two cells: x in [0, 100) and [100, 200)


def test_two_cells_move_the_predicted_number():
    idle = np.array([[10, 50], [20, 50], [30, 50], [40, 50], [90, 50]], float)  # five idle in cell 0
    plan = plan_rebalancing(GRID, idle, predicted_demand=[1.0, 3.0])
    assert plan.surplus.tolist() == [4, 0] and plan.deficit.tolist() == [0, 3]
    assert plan.flows.tolist() == [[0, 3], [0, 0]]
    # the three nearest the target cell's centre (150, 50) go
    assert sorted(plan.moves[:, 0].tolist()) == [2, 3, 4] and set(plan.moves[:, 1].tolist()) == {1}
    assert plan.cost == pytest.approx(3 * 100.0 / 10.0)


def test_supply_short_of_demand_sends_all_surplus_and_balanced_cells_stay():
    idle = np.array([[10, 50], [20, 50]], float)
    assert plan_rebalancing(GRID, idle, [0.0, 5.0]).flows.tolist() == [[0, 2], [0, 0]]
    assert plan_rebalancing(GRID, idle, [2.0, 5.0]).moves.shape == (0, 2)
    assert plan_rebalancing(GRID, idle, [0.0, 0.4]).flows[0, 1] == 1  # 0.4 expected requests need one vehicle


def test_transport_takes_the_cheapest_pairing():
    # surplus in cells 0 and 1, deficit in 2 and 3; crossing is cheaper than the straight pairing
    cost = np.array([[0, 0, 10, 1], [0, 0, 1, 10], [0, 0, 0, 0], [0, 0, 0, 0]], float)
    flows = transport([1, 1, 0, 0], [0, 0, 1, 1], cost)
    assert flows[0, 3] == 1 and flows[1, 2] == 1 and flows.sum() == 2


def test_arrival_rates_count_recent_origins_per_cell():
    xy = np.array([[10, 10], [150, 10], [160, 20], [170, 30]], float)
    t = np.array([5.0, 50.0, 80.0, 120.0])
    rates = arrival_rates(GRID, xy, t, now=100.0, window_s=60.0)  # t in (40, 100]: the two in cell 1
    np.testing.assert_allclose(rates, [0.0, 2 / 60.0])
    assert CellGrid.covering((0, 0, 250, 90), 100.0).shape == (3, 1)
