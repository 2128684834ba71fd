"""The request schedule: what spawns when and where, built once per episode from the `requests:` config.

    schedule = build_schedule(scenario.requests, scenario.timing, scenario.fleet.size, places, network, rng)
    schedule.specs      # [RequestSpec], sorted by t_spawn
    schedule.skipped    # {"off_map": 3, "missing_value": 1, ...}: trip-table rows dropped, by reason
    schedule.events     # [{"t": 0.0, "event": "..."}]: what the episode writes to events.jsonl

`places` (sim.requests.StoppingPlaces) are where vehicles stop; every request starts and ends at one of them.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class RequestSpec:
    t_spawn: float           # [s]
    origin: tuple            # (x, y) [m], a stopping place
    destination: tuple       # (x, y) [m], a stopping place
    reachable: bool = True
    party_size: int = 1      # passengers travelling together


@dataclass(frozen=True)
class Schedule:
    specs: list[RequestSpec]
    skipped: dict[str, int] = field(default_factory=dict)   # reason -> rows dropped
    events: list[dict] = field(default_factory=list)        # {"t": [s], "event": text}


class Skips:
    """Counts rows dropped by reason, in first-seen order."""

    def __init__(self):
        self.counts: Counter[str] = Counter()

    def drop(self, reason: str, mask: np.ndarray) -> np.ndarray:
        """Counts mask's True rows under reason; returns ~mask (the rows kept)."""
        mask = np.asarray(mask, bool)
        if mask.any():
            self.counts[reason] += int(mask.sum())
        return ~mask

    def as_dict(self) -> dict[str, int]:
        return dict(self.counts)


def specs_from_arrays(t: np.ndarray, origin_xy: np.ndarray, dest_xy: np.ndarray, party: np.ndarray | None = None,
                      reachable: np.ndarray | None = None) -> list[RequestSpec]:
    """RequestSpecs sorted by t (stable): t (n,) [s], origin_xy/dest_xy (n, 2) [m], party (n,) int."""
    n = len(t)
    party = np.ones(n, np.int64) if party is None else np.asarray(party, np.int64)
    reachable = np.ones(n, bool) if reachable is None else np.asarray(reachable, bool)
    order = np.argsort(t, kind="stable")
    columns = (np.asarray(t, float)[order], np.asarray(origin_xy, float)[order], np.asarray(dest_xy, float)[order],
               reachable[order], party[order])
    return [RequestSpec(ti, tuple(o), tuple(d), ok, k)
            for ti, o, d, ok, k in zip(*(c.tolist() for c in columns))]


def build_schedule(requests_cfg, timing, fleet_size: int, places, network, rng: np.random.Generator) -> Schedule:
    """The episode's requests for `requests.model`: paper, csv, trips, generated or none.

    Raises RequestFileError (demand.errors) for a trip table that cannot be read or has no usable columns, and
    for a paper / generated configuration that cannot place a request on this map; bad rows are skipped and
    counted instead (Schedule.skipped).
    """
    model = requests_cfg.model
    if model == "paper":
        from codrive_cli.demand.paper import paper_schedule

        return Schedule(paper_schedule(requests_cfg, timing, fleet_size, places, network, rng))
    if model == "csv":
        from codrive_cli.demand.trips import csv_schedule

        return csv_schedule(requests_cfg.csv, timing, places, network)
    if model == "trips":
        from codrive_cli.demand.trips import trips_schedule

        return trips_schedule(requests_cfg.trips, timing, places, network, rng)
    if model == "generated":
        from codrive_cli.demand.generated import generated_schedule

        return generated_schedule(requests_cfg.generated, timing, places, network, rng)
    return Schedule([])
