"""BEV rendering time per dispatch image (it runs at every dispatch): the default town at the paper's 10 x 30
setting, and a dense scene (20 vehicles and 20 requests within 40 m), at 1024 x 1024 px and 4 px/m.

    python benchmarks/bench_render.py

Columns: median and p95 of `render_dispatch` + PNG encoding [ms] over REPEATS images, the labels placed away
from their objects (leader lines), and the smallest gap between two label boxes [px] (>= 0: none overlap).
"""

from __future__ import annotations

import math
import time

import numpy as np

from codrive_cli.core.states import FREE, TO_PICKUP
from codrive_cli.dispatch.base import WorldView
from codrive_cli.render import encode_png, render_dispatch
from codrive_cli.roads import load_network

REPEATS, SIZE, PX_PER_M = 30, (1024, 1024), 4.0


def scattered(network, n_vehicles: int, n_requests: int, span_m: float, rng) -> WorldView:
    """Vehicles and requests on the network's nodes within a span_m square around the map's centre."""
    xy = np.asarray(network.node_xy)
    centre = xy.mean(axis=0)
    near = xy[np.all(np.abs(xy - centre) <= span_m / 2, axis=1)]
    if len(near) < n_vehicles + n_requests:  # not enough nodes: anywhere in the square
        near = centre + rng.uniform(-span_m / 2, span_m / 2, (n_vehicles + n_requests, 2))
    picks = near[rng.choice(len(near), n_vehicles + n_requests, replace=False)]
    states = np.column_stack((picks[:n_vehicles], rng.uniform(-math.pi, math.pi, n_vehicles), np.zeros(n_vehicles)))
    status = np.where(np.arange(n_vehicles) % 3 == 0, TO_PICKUP, FREE)
    return WorldView(network, np.arange(n_vehicles), states, status, 4.7, 1.8, np.arange(n_requests) + 100,
                     picks[n_vehicles:], np.full((n_vehicles, 2), np.nan))


def gap(labels) -> float:
    best = math.inf
    for i, a in enumerate(labels):
        for b in labels[i + 1:]:
            dx = max(b.box[0] - a.box[2], a.box[0] - b.box[2])
            dy = max(b.box[1] - a.box[3], a.box[1] - b.box[3])
            best = min(best, max(dx, dy))
    return best


def bench(name: str, world: WorldView) -> dict:
    render_dispatch(world, SIZE, PX_PER_M, 1.4)  # markings cached for the network, as after the first dispatch
    times, rendered = [], None
    for _ in range(REPEATS):
        start = time.perf_counter()
        rendered = render_dispatch(world, SIZE, PX_PER_M, 1.4)
        encode_png(rendered.image)
        times.append(1e3 * (time.perf_counter() - start))
    return {"scene": name, "median_ms": float(np.median(times)), "p95_ms": float(np.quantile(times, 0.95)),
            "labels": len(rendered.labels), "with_leader": sum(p.leader for p in rendered.labels),
            "min_gap_px": gap(rendered.labels)}


def main() -> None:
    rng = np.random.default_rng(0)
    network = load_network("builtin:default", interp_step_m=1.0)
    rows = [bench("default town, 10 vehicles + 30 requests", scattered(network, 10, 30, 400.0, rng)),
            bench("dense: 20 vehicles + 20 requests in 40 m", scattered(network, 20, 20, 40.0, rng))]
    print(f"{'scene':44s} {'median ms':>10s} {'p95 ms':>8s} {'labels':>7s} {'leader':>7s} {'min gap px':>11s}")
    for r in rows:
        print(f"{r['scene']:44s} {r['median_ms']:10.1f} {r['p95_ms']:8.1f} {r['labels']:7d} {r['with_leader']:7d} "
              f"{r['min_gap_px']:11.0f}")


if __name__ == "__main__":
    main()
