"""Compute time of one pooled dispatch batch: road travel table + RTV/ILP (and cheapest insertion) at city scale.

Batch: N vehicles at random lane nodes of the map; first 0.8 N earlier riders are placed (cheapest insertion,
each rider starting at a random vehicle's position, so most vehicles carry or are heading to 1-3 riders); then
M new requests (origins and destinations 300-3000 m apart, requested in the last 30 s) are assigned by `rtv`
at capacity 4. Speed 10 m/s, max wait 300 s, detour at most x1.5 and +600 s.

Columns: the batch's travel matrix (service.batch.batch_time_matrix: complete rows and columns for the new
riders' stops by forward and backward searches, the vehicles' first legs by pair searches, the schedules' other
legs from the previous batches' cache), the RTV stages (RV edges, RR shareability, trips, ILP), the total, the
CPU seconds of the RTV call, and for comparison the greedy cheapest insertion of the same M requests.
Target: RTV batch (matrix included) <= 3 s for 1,000 vehicles and 500 requests on 2 cores.

    python benchmarks/bench_pooling.py [--map builtin:grid-10x10] [--sizes 250x125,1000x500]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))

import numpy as np  # noqa: E402
from tabulate import tabulate  # noqa: E402

from codrive_cli.pooling.insertion import insert_riders  # noqa: E402
from codrive_cli.pooling.rtv import RtvParams, assign_rtv  # noqa: E402
from codrive_cli.roads.loader import load_network  # noqa: E402
from codrive_cli.service.batch import batch_time_matrix, remember_legs, schedule_legs  # noqa: E402
from codrive_cli.service.model import FleetSchedules, Riders, ServiceConstraints, VehicleState  # noqa: E402
from codrive_cli.service.travel import RoadTravel  # noqa: E402

SPEED = 10.0
CONSTRAINTS = ServiceConstraints(capacity=4, max_wait_s=300.0, max_detour_ratio=1.5, max_delay_s=600.0)


def od_pairs(rng, xy, nodes, count, low=300.0, high=3000.0):
    origin, dest = [], []
    while len(origin) < count:
        o, d = rng.choice(nodes, 2)
        if low <= np.hypot(*(xy[o] - xy[d])) <= high:
            origin.append(o)
            dest.append(d)
    return np.array(origin), np.array(dest)


def batch(travel: RoadTravel, n_vehicles: int, n_new: int, seed: int = 0):
    """(riders, fleet schedules with earlier riders placed, new rider ids, travel time matrix, seconds for it)."""
    net = travel.network
    rng = np.random.default_rng(seed)
    nodes = net.spawn_nodes()
    now = 600.0
    veh_nodes = rng.choice(nodes, n_vehicles, replace=False)
    n_old = int(0.8 * n_vehicles)
    _, old_dest = od_pairs(rng, net.node_xy, nodes, n_old)
    old_origin = rng.choice(veh_nodes, n_old)
    new_origin, new_dest = od_pairs(rng, net.node_xy, nodes, n_new)
    # the earlier riders' schedules come from a complete table (setup, not timed)
    V, O, R = n_vehicles, n_old, n_old + n_new
    origin, dest = V + np.arange(R), V + R + np.arange(R)
    nodes = np.r_[veh_nodes, old_origin, new_origin, old_dest, new_dest]
    setup = np.r_[veh_nodes, old_origin, old_dest]
    T_setup = travel.node_times(setup, setup)
    t_req = np.r_[np.full(O, now), now - rng.uniform(0, 30, n_new)]
    setup_riders = Riders.build(V + np.arange(O), V + O + np.arange(O), t_req[:O], T_setup, CONSTRAINTS)
    vehicles = [VehicleState(v, now, 0) for v in range(V)]
    empty = FleetSchedules.build(vehicles, [[] for _ in range(V)], 8)
    placed = insert_riders(empty, setup_riders, np.arange(O), T_setup, CONSTRAINTS).schedules
    # stop codes name riders, and vehicle v is location v in both layouts: the schedules carry over
    new = O + np.arange(n_new)
    # steady state: the schedules' legs are known from the batches that made them; the vehicles' first legs are not
    cache = remember_legs(setup, T_setup, SPEED, placed, V + np.arange(O), V + O + np.arange(O))
    t0 = time.perf_counter()
    T = batch_time_matrix(travel, nodes, np.r_[origin[new], dest[new]],
                          schedule_legs(placed.stops, placed.length, placed.location, origin, dest), cache,
                          n_starts=V)
    t_table = time.perf_counter() - t0
    riders = Riders.build(origin, dest, t_req, T, CONSTRAINTS)
    return riders, placed, new, T, t_table, now


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", default="builtin:grid-10x10")
    parser.add_argument("--sizes", default="250x125,1000x500")
    parser.add_argument("--param", action="append", default=[], help="RtvParams field=value (repeatable)")
    args = parser.parse_args()
    params = RtvParams(**{k: type(getattr(RtvParams(), k))(v) for k, v in (p.split("=") for p in args.param)})
    print(params)
    net = load_network(args.map)
    t0 = time.perf_counter()
    travel = RoadTravel(net, SPEED, lane_change_every=10)   # as service.lane_change_every
    t_contract = time.perf_counter() - t0
    print(f"{net}  contraction {t_contract * 1e3:.0f} ms: {travel.contraction.hub_graph.shape[0]} hubs")
    # warm-up: compile the kernels on a tiny batch
    r, f, new, T, _, now = batch(travel, 20, 10, seed=1)
    assign_rtv(f, r, new, T, CONSTRAINTS, now)
    rows = []
    for size in args.sizes.split(","):
        n_veh, n_new = (int(x) for x in size.split("x"))
        riders, fleet, new, T, t_table, now = batch(travel, n_veh, n_new)
        cpu = time.process_time()
        res = assign_rtv(fleet, riders, new, T, CONSTRAINTS, now, params)
        cpu = time.process_time() - cpu
        s = res.stats["seconds"]
        t1 = time.perf_counter()
        ins = insert_riders(fleet, riders, new, T, CONSTRAINTS)
        t_ins = time.perf_counter() - t1
        rows.append([n_veh, n_new, T.shape[0], f"{t_table:.2f}", f"{s['rv']:.2f}", f"{s['rr']:.2f}",
                     f"{s['trips']:.2f}", f"{s['ilp']:.2f}", f"{t_table + s['total']:.2f}", f"{cpu:.2f}",
                     res.stats["rv_edges"], res.stats.get("rr_edges", 0), res.stats["trips"],
                     res.stats["assigned"], f"{t_ins:.2f}", int((ins.vehicle >= 0).sum())])
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; 'rtv cpu s': CPU seconds of the RTV call "
          "over all threads (table excluded)")
    print(tabulate(rows, headers=["vehicles", "new", "locations", "table s", "rv s", "rr s", "trips s", "ilp s",
                                  "rtv total s", "rtv cpu s", "rv edges", "rr edges", "trips", "rtv assigned",
                                  "insertion s", "ins. assigned"]))


if __name__ == "__main__":
    main()
