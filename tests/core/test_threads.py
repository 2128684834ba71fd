"""core/threads.py: the atomic counter that hands out tasks to numba's threads."""

from __future__ import annotations

import numpy as np
from numba import get_num_threads, njit, prange

from codrive_cli.core.threads import fetch_add


@njit(parallel=True)
def _hand_out(tasks, repeat):
    """Every thread takes task indices until none is left; each task records how often it was taken."""
    taken = np.zeros(1, np.int64)
    counts = np.zeros(tasks, np.int64)
    for _ in prange(get_num_threads()):
        while True:
            t = fetch_add(taken, 0, 1)
            if t >= tasks:
                break
            for _r in range(repeat):   # some work, so that the threads overlap
                counts[t] += 1
    return counts, fetch_add(taken, 0, 0)   # (taken[0] here reads the zeros numba thinks it still holds)


@njit
def _add(counter, index, value):
    return fetch_add(counter, index, value)


def test_each_task_is_handed_out_exactly_once():
    counts, taken = _hand_out(20_000, 50)
    assert (counts == 50).all()                      # none twice, none skipped
    assert taken == 20_000 + get_num_threads()       # and each thread's last take found the queue empty


def test_fetch_add_returns_the_value_before_and_adds():
    counter = np.array([3, 10], np.int64)
    assert _add(counter, 1, 5) == 10 and _add(counter, 1, -2) == 15
    assert counter.tolist() == [3, 13]
