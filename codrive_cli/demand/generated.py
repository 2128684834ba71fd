"""Generated city demand (`requests.model: generated`): a time-of-day Poisson process and a gravity model.

Times: over each stretch of one clock hour h, trips arrive as a Poisson process of rate trips_per_hour * w_h
(w: the profile, mean 1). Space: stopping places fall into square cells of cell_m; cell c has mass m_c (its
places) and attraction a_c = (1 - s) + s * H_c / mean(H), H_c the sum of Gaussian hotspots at its centre and s
the hotspot share. Origins are drawn with P(c) ~ m_c a_c; destinations with

    P(d | o) ~ m_d a_d g(r_od) / r_od,   g = log-normal density (median trip_length_m, shape trip_length_sigma),

so that with uniform attraction over a uniform road mass, trip lengths r follow g (the 1/r undoes the ring
area 2 pi r dr). Same-cell trips and r < min_trip_m are not drawn. A place inside each chosen cell is picked
uniformly. Only places in the largest strongly connected part of the road graph take part, so every trip is
routable; nothing is searched per trip. All draws are vectorised (tens of thousands of trips in milliseconds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components

from codrive_cli.demand.errors import RequestFileError
from codrive_cli.demand.options import GeneratedDemand
from codrive_cli.demand.schedule import Schedule, specs_from_arrays

MAX_CELLS = 2000   # the (C, C) destination table stays <= 32 MB


@dataclass(frozen=True)
class Cells:
    """Stopping places grouped by cell.

    place: (p,) int, indices into places.xy of the routable places, sorted by cell; start/count: (C,) int, each
    cell's run in `place`; centre: (C, 2) [m] mean position of its places; size_m: the cell edge [m].
    """

    place: np.ndarray
    start: np.ndarray
    count: np.ndarray
    centre: np.ndarray
    size_m: float


def routable_places(places, network) -> np.ndarray:
    """Indices of the places in the strongly connected part of the road graph that holds the most places."""
    _, labels = connected_components(network.graph, directed=True, connection="strong")
    label = labels[np.asarray(places.nodes, np.int64)]
    if not label.size:
        return np.zeros(0, np.int64)
    return np.flatnonzero(label == np.bincount(label).argmax())


def make_cells(xy: np.ndarray, index: np.ndarray, cell_m: float) -> Cells:
    """Cells of cell_m [m] over xy[index] (enlarged until at most MAX_CELLS hold places)."""
    pts = xy[index]
    size = cell_m
    while True:
        key = np.floor((pts - pts.min(axis=0)) / size).astype(np.int64)
        flat = key[:, 0] * (int(key[:, 1].max()) + 1) + key[:, 1]
        cell_ids, cell_of = np.unique(flat, return_inverse=True)
        if len(cell_ids) <= MAX_CELLS:
            break
        size *= math.sqrt(len(cell_ids) / MAX_CELLS) * 1.05
    order = np.argsort(cell_of, kind="stable")
    count = np.bincount(cell_of, minlength=len(cell_ids))
    start = np.concatenate(([0], np.cumsum(count)[:-1]))
    centre = np.column_stack([np.bincount(cell_of, pts[:, k]) / count for k in range(2)])
    return Cells(index[order], start, count, centre, size)


def attraction(cfg: GeneratedDemand, centre: np.ndarray, candidates_xy: np.ndarray) -> np.ndarray:
    """a_c (C,): (1 - share) + share * H_c / mean(H), hotspots given or placed by hotspot_seed among candidates."""
    if isinstance(cfg.hotspots, int):
        pick = np.random.default_rng(cfg.hotspot_seed).choice(len(candidates_xy), min(cfg.hotspots,
                                                              len(candidates_xy)), replace=False)
        spots = [(candidates_xy[i], 1.0, cfg.hotspot_sigma_m) for i in pick]
    else:
        spots = [(np.asarray(h.xy, float), h.weight, h.sigma_m) for h in cfg.hotspots]
    if not spots or cfg.hotspot_share == 0:
        return np.ones(len(centre))
    heat = sum(w * np.exp(-((centre - xy) ** 2).sum(axis=1) / (2 * s * s)) for xy, w, s in spots)
    mean = heat.mean()
    return (1 - cfg.hotspot_share) + cfg.hotspot_share * (heat / mean if mean > 0 else 1.0)


def destination_weights(cfg: GeneratedDemand, cells: Cells, attract: np.ndarray) -> np.ndarray:
    """W (C, C): W[o, d] ~ m_d a_d g(r_od) / r_od, zero on the diagonal and below min_trip_m."""
    r = np.hypot(*(cells.centre[:, None, :] - cells.centre[None, :, :]).transpose(2, 0, 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (np.log(r) - math.log(cfg.trip_length_m)) / cfg.trip_length_sigma
        kernel = np.exp(-0.5 * z * z) / (r * r)   # g(r) / r up to a constant
    kernel[~np.isfinite(kernel) | (r < max(cfg.min_trip_m, 1e-9))] = 0.0
    np.fill_diagonal(kernel, 0.0)
    return kernel * (cells.count * attract)[None, :]


def arrival_times(cfg: GeneratedDemand, duration_s: float, rng: np.random.Generator) -> np.ndarray:
    """Sorted spawn times [s] in [0, duration_s]: piecewise-constant Poisson rate per clock hour."""
    weights = np.asarray(cfg.weights())
    t0 = cfg.start_hour * 3600.0
    edges = np.arange(math.floor(t0 / 3600.0) * 3600.0, t0 + duration_s + 3600.0, 3600.0) - t0
    edges = np.clip(edges, 0.0, duration_s)
    lo, hi = edges[:-1], edges[1:]
    hour = (np.floor((lo + t0) / 3600.0 + 1e-9).astype(np.int64)) % 24
    counts = rng.poisson(cfg.trips_per_hour * weights[hour] * (hi - lo) / 3600.0)
    times = np.concatenate([rng.uniform(a, b, k) for a, b, k in zip(lo, hi, counts)]) if counts.size else []
    return np.sort(np.asarray(times, float))


def _inverse_cdf(rows: np.ndarray, u: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Column drawn per entry: rows (n,) into table (C, C) of row-normalised cumulative sums, u (n,) in [0, 1)."""
    c = table.shape[1]
    flat = (table + np.arange(len(table))[:, None]).ravel()
    col = np.searchsorted(flat, rows + u, side="right") - rows * c
    return np.minimum(col, c - 1)


def generated_schedule(cfg: GeneratedDemand, timing, places, network, rng: np.random.Generator) -> Schedule:
    """Requests drawn from the generated city demand (see the module docstring)."""
    usable = routable_places(places, network)
    if len(usable) < 2:
        raise RequestFileError("generated demand needs at least two connected stopping places on the map")
    extent = float(np.hypot(*np.ptp(places.xy[usable], axis=0)))
    cfg = cfg.fit_to(extent)
    cells = make_cells(places.xy, usable, cfg.cell_m)
    attract = attraction(cfg, cells.centre, places.xy[usable])
    weights = destination_weights(cfg, cells, attract)
    row_sum = weights.sum(axis=1)
    origin_weight = cells.count * attract * (row_sum > 0)
    if not origin_weight.sum() > 0:
        raise RequestFileError(f"generated demand: no two cells of {cells.size_m:.0f} m lie at least min_trip_m="
                               f"{cfg.min_trip_m:g} m apart on this map: lower min_trip_m or cell_m")
    t = arrival_times(cfg, timing.duration_s, rng)
    n = len(t)
    o_cell = rng.choice(len(origin_weight), n, p=origin_weight / origin_weight.sum())
    cdf = np.cumsum(weights, axis=1)
    cdf /= np.where(row_sum > 0, cdf[:, -1], 1.0)[:, None]   # exact 1.0 from the last drawable cell on
    d_cell = _inverse_cdf(o_cell, rng.random(n), cdf)
    o = cells.place[cells.start[o_cell] + (rng.random(n) * cells.count[o_cell]).astype(np.int64)]
    d = cells.place[cells.start[d_cell] + (rng.random(n) * cells.count[d_cell]).astype(np.int64)]
    party = rng.choice(len(cfg.party_sizes), n, p=np.asarray(cfg.party_sizes) / sum(cfg.party_sizes)) + 1
    length = np.hypot(*(places.xy[o] - places.xy[d]).T)
    events = [f"generated demand: {n} trips over {timing.duration_s:g} s from {cfg.start_hour:g} h, "
              f"{len(cells.count)} cells of {cells.size_m:.0f} m, trip-length median {cfg.trip_length_m:.0f} m "
              f"(drawn: {np.median(length) if n else 0:.0f} m), min {cfg.min_trip_m:.0f} m"]
    specs = specs_from_arrays(t, places.xy[o], places.xy[d], party)
    return Schedule(specs, {}, [{"t": 0.0, "event": text} for text in events])
