"""The episode loop's frozen start-up heap (core/heap.py)."""

import gc

import pytest

from codrive_cli.core.heap import startup_frozen


def test_startup_objects_are_frozen_inside_and_released_after():
    start_up = [[] for _ in range(1000)]   # lists: objects the collector tracks
    assert gc.get_freeze_count() == 0
    with startup_frozen():
        frozen = gc.get_freeze_count()
        assert frozen >= len(start_up)
        made_in_the_loop = [[] for _ in range(1000)]
        assert gc.get_freeze_count() == frozen      # the loop's own objects stay collectable
        assert len(made_in_the_loop) == 1000
    assert gc.get_freeze_count() == 0


def test_an_exception_still_unfreezes():
    with pytest.raises(RuntimeError):
        with startup_frozen():
            assert gc.get_freeze_count() > 0
            raise RuntimeError("stage failed")
    assert gc.get_freeze_count() == 0


def test_garbage_made_in_the_loop_is_collected():
    class Node:
        pass

    with startup_frozen():
        a, b = Node(), Node()
        a.other, b.other = b, a     # a cycle: only the collector frees it
        del a, b
        assert gc.collect() >= 2


def test_a_freeze_of_the_caller_is_left_to_the_caller():
    gc.freeze()
    try:
        outer = gc.get_freeze_count()
        with startup_frozen():
            pass
        assert gc.get_freeze_count() >= outer     # not unfrozen behind the caller's back
    finally:
        gc.unfreeze()
    assert gc.get_freeze_count() == 0
