"""The references kernel over route windows (sim/reference_pack.py) against the per-vehicle loop it replaces
(Route.locate and sample_reference on each whole route): bit-identical references and progress indices over many
cycles of vehicles driving along random routes, through new routes, dropped routes and windows copied in again."""

import numpy as np
import pytest

from codrive_cli.roads.routing import make_route
from codrive_cli.sim.reference import sample_reference, speed_caps
from codrive_cli.sim.reference_pack import ReferencePack, ReferenceParams

PARAMS = ReferenceParams(horizon=20, dt=0.1, accel=2.1, decel_stop=2.0, window_m=30.0)


def _random_route(rng):
    corners = np.cumsum(rng.normal(size=(int(rng.integers(2, 8)), 2)) * rng.uniform(5.0, 120.0), axis=0)
    return make_route(corners, step_m=float(rng.uniform(0.5, 2.0)))


def _caps(route, rng):
    limit = np.where(rng.random(len(route.s)) < 0.1, 4.0, np.inf)
    return speed_caps(route.s, route.heading, float(rng.uniform(8.0, 16.0)), 3.0, 2.0, limit)


def _loop(routes, caps, progress, states, stop_s, following):
    refs = np.empty((len(routes), PARAMS.horizon + 1, 4))
    progress = progress.copy()
    for i, route in enumerate(routes):
        if not following[i]:
            refs[i, :, :3], refs[i, :, 3] = states[i, :3], 0.0
            continue
        idx = route.locate(states[i, :2], int(progress[i]))
        progress[i] = idx
        refs[i] = sample_reference(route.xy, route.heading, route.s, caps[i], float(route.s[idx]), float(states[i, 3]),
                                   PARAMS.horizon, PARAMS.dt, PARAMS.accel, float(states[i, 2]), float(stop_s[i]),
                                   PARAMS.decel_stop)
    return refs, progress


@pytest.mark.parametrize("seed", range(4))
def test_window_references_equal_the_per_vehicle_loop(seed):
    rng = np.random.default_rng(seed)
    n = 12
    pack = ReferencePack(n, spare_m=float(rng.uniform(0.0, 40.0)))   # little spare: windows copied in often
    routes = [_random_route(rng) for _ in range(n)]
    caps = [_caps(r, rng) for r in routes]
    progress = np.zeros(n, np.int64)
    states = np.array([[r.xy[0, 0], r.xy[0, 1], r.heading[0], 0.0] for r in routes])
    copies = 0
    for cycle in range(60):
        for i in rng.choice(n, int(rng.integers(0, 3)), replace=False):   # new routes (from where it is), or none
            if rng.random() < 0.2:
                routes[i], caps[i] = None, None
            else:
                routes[i] = make_route(np.vstack([states[i, :2], _random_route(rng).xy[-1] + states[i, :2]]))
                caps[i] = _caps(routes[i], rng)
            progress[i] = 0
        following = np.array([r is not None for r in routes]) & (rng.random(n) < 0.9)
        states[:, 3] = rng.uniform(-0.5, 15.0, n)
        stop_s = np.where(rng.random(n) < 0.3, rng.uniform(0.0, 200.0, n), np.inf)
        expected, expected_progress = _loop(routes, caps, progress, states, stop_s, following)
        before = pack.first.copy()
        pack.update(routes, caps, progress, states[:, 3], PARAMS)
        copies += int(np.count_nonzero(pack.first != before))
        refs = pack.references(following, progress, states, stop_s, PARAMS)
        assert np.array_equal(refs.view(np.int64), expected.view(np.int64))
        assert np.array_equal(progress, expected_progress)
        for i in np.flatnonzero(following):   # on along the route, a little off it
            states[i, :2] = expected[i, int(rng.integers(5, PARAMS.horizon + 1)), :2] + rng.normal(size=2) * 0.3
            states[i, 2] = expected[i, -1, 2]
    assert copies > n and not pack.whole.all()   # windows were copied in again, and some end short of the route


def test_a_window_starts_a_point_before_the_progress_point_and_is_copied_again_when_read_beyond():
    route = make_route(np.array([[0.0, 0.0], [1000.0, 0.0]]), step_m=1.0)
    cap = np.full(len(route.s), 10.0)
    pack = ReferencePack(2, spare_m=50.0)
    progress = np.array([0, 300], np.int64)
    pack.update([route, route], [cap, cap], progress, np.array([0.0, 10.0]), PARAMS)
    assert pack.lo.tolist() == [0, 299] and not pack.whole.any()
    # what a cycle reads: 30 m located, 0.1 s x (10 m/s + 20 x 10 m/s) travelled, 1 m margin; and 50 m spare
    reach = 30.0 + 0.1 * (10.0 + 20 * 10.0) + 1.0 + 50.0
    assert route.s[299 + pack.size[1] - 1] == pytest.approx(route.s[300] + reach, abs=1.0)
    first = pack.first.copy()
    progress[1] = 320   # 30 m on: still inside
    pack.update([route, route], [cap, cap], progress, np.array([0.0, 10.0]), PARAMS)
    assert np.array_equal(pack.first, first)
    progress[1] = 360   # too close to the window's end now
    pack.update([route, route], [cap, cap], progress, np.array([0.0, 10.0]), PARAMS)
    assert pack.lo[1] == 359 and pack.first[0] == first[0]
