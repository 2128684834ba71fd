"""The stage contract: what an episode runs each step, how often, which wall clock it counts in, what it reports.

A stage reads and updates the world (sim.world.World) and keeps its own counters. The episode calls the stages of
its list in order at every step k whose k is a multiple of the stage's cadence, times each call, and merges what
their `metrics()` return into summary.json (a field comes from one stage only).
"""

from __future__ import annotations

from typing import Protocol

# summary.json's wall_<clock>_s fields [s]; "routing" is the router's own time, wherever a stage routes
CLOCKS = ("dispatch", "routing", "planning", "simulation", "serving", "recording")


class Stage(Protocol):
    name: str          # the stage's name in the episode's list
    clock: str         # one of CLOCKS but "routing": the wall_<clock>_s field its time counts in
    every: int         # cadence [steps]: runs at the steps k with k % every == 0 (1: every step)
    after_step: bool   # runs after the bicycle step, at t = (k + 1) dT; otherwise at t = k dT

    def __call__(self, t: float) -> object:
        """Run at time t [s] (the step is world.k)."""

    def metrics(self) -> dict:
        """Its summary.json fields, at the end of the episode."""


def merged_metrics(sources) -> dict:
    """One dict of every source's metrics(); a field reported by two sources is a bug."""
    out: dict = {}
    for source in sources:
        fields = source.metrics()
        twice = out.keys() & fields.keys()
        if twice:
            raise ValueError(f"{type(source).__name__} reports {sorted(twice)}, which another stage reports")
        out.update(fields)
    return out
