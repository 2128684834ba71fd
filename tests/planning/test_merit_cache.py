"""The loop's merits and linearisation with the pairs' normal shifts kept (admm/sqp.py pair_merits,
linearize_pairs_with) give what pair_values, violated_pairs and linearize_pairs give, bit for bit."""

import numpy as np
import pytest

from codrive_cli.core.bicycle import rollout
from codrive_cli.planning.admm.collision import make_geometry, n_blocks, pair_values
from codrive_cli.planning.admm.sqp import grow_pairs, linearize_pairs, linearize_pairs_with, merit_terms, pair_merits
from codrive_cli.planning.traffic.starts import violated_pairs

CLOSEST = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.2, 4.0, 5, "closest")
TERMINAL = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.2, 4.0, 5, "terminal")
BARE = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.2)
CUTOFF = 15.0


def _subgraph(seed, n=7, H=20):
    """n vehicles within a few car lengths, crossing and following, some standing (moving False), human reaches."""
    rng = np.random.default_rng(seed)
    x0 = np.c_[rng.uniform(-15, 15, (n, 2)), rng.uniform(-np.pi, np.pi, n), rng.uniform(0, 12, n)]
    u = np.c_[rng.uniform(-0.2, 0.2, (n, H)).ravel(), rng.uniform(-4, 2, (n, H)).ravel()].reshape(n, H, 2)
    traj = np.stack([rollout(x0[i], u[i], 0.1, 2.8) for i in range(n)])
    moving = rng.random(n) < 0.7
    moving[0] = True
    reach = np.c_[np.where(rng.random(n) < 0.3, 1.0, 0.0), np.full(n, 4.0)]
    reach[reach[:, 0] > 0, 1] = 3.0
    return traj, u, moving, reach


@pytest.mark.parametrize("geom", [CLOSEST, TERMINAL, BARE])
@pytest.mark.parametrize("seed", range(6))
def test_pair_merits_match_pair_values_fresh_and_cached(geom, seed):
    traj, _, moving, reach = _subgraph(seed)
    n = len(traj)
    viol, worst, bad, near = 0.0, np.inf, np.zeros((n, n), bool), np.zeros((n, n), bool)
    for i in range(n):
        for j in range(i + 1, n):
            close = grow_pairs(traj[[i, j]], moving[[i, j]], CUTOFF, geom, reach[[i, j]], np.zeros((2, 2), bool),
                               np.empty((0, 2), np.int64), np.zeros((0, 2, 25, 4)))[0].shape[0] > 0
            if close:
                near[i, j] = True
                h, v = pair_values(traj[i], traj[j], geom, reach[i], reach[j])
                viol += v
                worst = min(worst, h)
                bad[i, j] = v > 0.0
    shifts, known, violated = np.zeros((n, n, 4, 2)), np.zeros((n, n), bool), np.zeros((n, n), bool)
    assert pair_merits(traj, moving, geom, reach, CUTOFF, shifts, known, violated) == (viol, worst)
    np.testing.assert_array_equal(violated, bad)
    np.testing.assert_array_equal(violated, violated_pairs(traj, moving, geom, reach, CUTOFF))
    np.testing.assert_array_equal(known, near & (geom.brake_samples > 0))   # kept where computed
    assert near.any()
    again = np.zeros((n, n), bool)
    assert pair_merits(traj, moving, geom, reach, CUTOFF, shifts, known, again) == (viol, worst)   # from the cache
    np.testing.assert_array_equal(again, bad)
    refs = traj.copy()
    assert merit_terms(traj, np.zeros((n, 20, 2)), refs, moving, np.ones(4), np.ones(2), False, geom, reach,
                       CUTOFF)[1:] == (viol, worst)


@pytest.mark.parametrize("seed", range(6))
def test_linearisation_with_kept_shifts_matches_the_fresh_one(seed):
    traj, _, moving, reach = _subgraph(seed)
    n, H = traj.shape[0], traj.shape[1] - 1
    pair_veh = np.array([(i, j) for i in range(n) for j in range(i + 1, n) if moving[i] or moving[j]], np.int64)
    NB = n_blocks(CLOSEST, H)
    fresh = np.empty((len(pair_veh), 2, NB, 4, 4)), np.empty((len(pair_veh), NB, 4))
    linearize_pairs(traj, pair_veh, CLOSEST, reach, 0.5, *fresh)
    shifts, known = np.zeros((n, n, 4, 2)), np.zeros((n, n), bool)
    pair_merits(traj, moving, CLOSEST, reach, CUTOFF, shifts, known, np.zeros((n, n), bool))   # some kept, some not
    kept = np.empty_like(fresh[0]), np.empty_like(fresh[1])
    linearize_pairs_with(traj, pair_veh, CLOSEST, reach, 0.5, *kept, shifts, known)
    np.testing.assert_array_equal(kept[0], fresh[0])
    np.testing.assert_array_equal(kept[1], fresh[1])
    assert known[pair_veh[:, 0], pair_veh[:, 1]].all()
