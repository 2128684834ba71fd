"""The fleet's routes packed for kernels (sim/route_pack.py): blocks replaced in any order read back as set, through
the compactions of the shared array; a vehicle's window of its route is copied in when it gets the route and again
only when it has outrun it."""

import numpy as np

from codrive_cli.roads.routing import make_route
from codrive_cli.sim.route_pack import S, PerVehicle, RoutePack


def test_blocks_read_back_as_set_through_compactions():
    rng = np.random.default_rng(0)
    blocks = PerVehicle(8, 3, np.int64)
    expected = [np.zeros((0, 3), np.int64)] * 8
    capacities = set()
    for _ in range(300):
        i = int(rng.integers(0, 8))
        expected[i] = rng.integers(0, 1000, (int(rng.integers(0, 30)), 3))
        blocks.set(i, expected[i])
        capacities.add(len(blocks.rows))
        for j in range(8):
            np.testing.assert_array_equal(blocks.rows[blocks.first[j]:blocks.first[j] + blocks.size[j]], expected[j])
    assert len(capacities) > 3                        # it grew and compacted
    assert len(blocks.rows) <= 1.5 * 8 * 30           # bounded by the live rows, not by all ever set


def _window(pack, i):
    return pack.rows[pack.first[i]:pack.first[i] + pack.size[i]]


def test_a_window_is_the_route_from_the_progress_index_on_and_moves_only_once_outrun():
    long = make_route(np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 100.0]]), step_m=1.0)
    short = make_route(np.array([[10.0, 0.0], [10.0, 40.0]]), step_m=1.0)
    pack = RoutePack(3, ahead_m=50.0, spare_m=20.0)
    assert pack.update([long, None, short], [0, 0, 0]) == [0, 2]
    first = _window(pack, 0)
    np.testing.assert_array_equal(first, np.column_stack((long.xy, long.s, long.heading))[:len(first)])
    assert 70.0 < first[-1, S] < 72.0 and not pack.whole[0]         # 50 m needed and 20 m spare (and one point)
    assert pack.whole[2] and len(_window(pack, 2)) == len(short.s)  # a short route: whole
    assert pack.update([long, None, short], [15, 0, 30]) == []      # still more than 50 m ahead
    assert pack.update([long, None, short], [25, 0, 30]) == [0]     # 46 m left: it moves on
    assert pack.lo[0] == 25 and _window(pack, 0)[0, S] == long.s[25]
    assert pack.update([long, None, short], [10, 0, 30]) == [0]     # behind its window (a new route's progress)
    assert pack.update([short, None, None], [0, 0, 0]) == [0, 2]    # new routes, and none
    assert pack.size[2] == 0
    np.testing.assert_array_equal(_window(pack, 0), np.column_stack((short.xy, short.s, short.heading)))
