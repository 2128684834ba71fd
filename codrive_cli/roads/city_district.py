"""`builtin:city`: a generated city district, room for a 1,000-vehicle fleet.

A 10 x 10 grid of signal-free junctions 200 m apart (1.8 km x 1.8 km), built by the grid town's code
(roads/default_town.py): every third junction row and column (1, 4, 7) is an arterial with 2 lanes per
direction, the other streets have one lane per direction. About 110 lane-km, 57 km of kerb on the rightmost
lanes clear of junctions (several thousand 8 m kerb places), and strongly connected (no U-turns needed).
`builtin:city-N` is the same district with N x N junctions (N = 13: 2.4 km square, 182 lane-km; `city-1000`), for
longer trips at the same density of kerb stops.
"""

from __future__ import annotations

from codrive_cli.roads.default_town import build_grid_town
from codrive_cli.roads.network import RoadNetwork

CITY_JUNCTIONS = 10
CITY_SPACING_M = 200.0
ARTERIAL_EVERY = 3
ARTERIAL_LANES = 2


def build_city_district(step: float = 1.0, name: str = "builtin:city",
                        junctions: int = CITY_JUNCTIONS) -> RoadNetwork:
    """Lane graph of the city district with nodes at most `step` [m] apart: `junctions` x `junctions` junctions
    (`builtin:city-N`; arterials on every third row and column from the second, as in the 10 x 10 district)."""
    arterials = tuple(range(1, junctions, ARTERIAL_EVERY))
    return build_grid_town(junctions, junctions, spacing_m=CITY_SPACING_M, step=step, name=name,
                           arterial_rows=arterials, arterial_cols=arterials, arterial_lanes=ARTERIAL_LANES)
