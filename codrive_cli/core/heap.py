"""The episode loop's Python heap: what start-up built is kept out of the cyclic garbage collector's passes.

A map, its network and the scenario's objects (some 200,000 on Helsinki) live as long as the episode. Each full
collection in the loop walked them all again: 0.17 s a pass (0.02 s frozen), 4 % of a 600-s Helsinki loop at 200
taxis, which one such pass took. `gc.freeze` moves them to the permanent generation, which no collection visits;
the loop's own garbage is collected as before. Garbage that was still pending at the freeze waits until
`gc.unfreeze` hands the objects back to the oldest generation, after the loop (no `gc.collect()` first: a pass per
episode would cost the many short episodes of a sweep or of the tests more than it saves).
"""

from __future__ import annotations

import gc
from contextlib import contextmanager
from typing import Iterator


@contextmanager
def startup_frozen() -> Iterator[None]:
    """Inside: the objects that existed on entry are exempt from garbage collection (gc.freeze); on exit they are
    collectable again (gc.unfreeze), also where the body raised. Where the caller had frozen objects of its own (a
    server that freezes before it forks), they stay frozen, and so do those frozen here: unfreezing is its call."""
    outer = gc.get_freeze_count() > 0
    gc.freeze()
    try:
        yield
    finally:
        if not outer:
            gc.unfreeze()
