"""The authors' request generator (paper phases): (fleet + 1) requests at t = 0, then randint(lo, hi) every T_s."""

from __future__ import annotations

import numpy as np

from codrive_cli.demand.errors import RequestFileError
from codrive_cli.demand.schedule import RequestSpec


def _sample_near(rng, candidates_xy: np.ndarray, centre: np.ndarray, low: float, high: float) -> int | None:
    d = np.hypot(*(candidates_xy - centre).T)
    pool = np.flatnonzero((d >= low) & (d <= high))
    return int(rng.choice(pool)) if pool.size else None


def paper_schedule(cfg, timing, fleet_size: int, places, network, rng: np.random.Generator,
                   max_tries: int = 200) -> list[RequestSpec]:
    """The authors' generator: (fleet + 1) requests at t = 0, then randint(lo, hi) every T_s until `total`.

    Origins lie origin_distance [m] from a seed point, destinations destination_distance [m] (Euclidean) from their
    origin and reachable by road; both at the `places` where vehicles stop (kerb spots or lane nodes).
    """
    nodes, xy = places.nodes, places.xy
    seed_point = np.asarray(cfg.seed_point) if cfg.seed_point is not None else xy[rng.integers(len(xy))]
    initial = cfg.initial if cfg.initial is not None else fleet_size + 1
    times, t, count = [], 0.0, min(initial, cfg.total)
    while len(times) < cfg.total and t < timing.duration_s:
        times += [t] * min(count, cfg.total - len(times))
        t += timing.request_period_s
        count = int(rng.integers(cfg.per_period[0], cfg.per_period[1] + 1))
    specs = []
    for t_spawn in times:
        for _ in range(max_tries):
            o = _sample_near(rng, xy, seed_point, *cfg.origin_distance)
            if o is None:
                raise RequestFileError(f"no stopping place lies {cfg.origin_distance} m from the seed point "
                                       f"{seed_point.tolist()}: widen requests.origin_distance")
            d = _sample_near(rng, xy, xy[o], *cfg.destination_distance)
            if d is not None and d != o and network.shortest_path(int(nodes[o]), int(nodes[d])) is not None:
                specs.append(RequestSpec(float(t_spawn), tuple(xy[o]), tuple(xy[d])))
                break
        else:
            raise RequestFileError(f"could not place a reachable request after {max_tries} tries: "
                                   "check requests.destination_distance")
    return specs
