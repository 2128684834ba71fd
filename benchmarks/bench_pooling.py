"""Compute time of one pooled dispatch batch: road travel table + RTV/ILP (and cheapest insertion) at city scale.

Batch (`batch`): on builtin:city by default, N vehicles start idle at random lane nodes; four 30-s rounds of
M requests each (origins and destinations 300-3000 m apart) are inserted greedily while the fleet drives its
schedules, so at the batch (t = 150 s) riders are on board, waiting on schedules or delivered, as in the closed
loop; then M new requests of the last 30 s are assigned by `rtv` at capacity 4. Speed 10 m/s, max wait 300 s,
detour at most x1.5 and +600 s.

Columns: the batch's travel matrix (service.batch.batch_time_matrix: complete rows and columns for the new
riders' stops by forward and backward searches bounded by the service limits (new_stop_reach), the vehicles'
first legs by pair searches, the schedules' other legs from the previous batches' cache), the RTV stages (RV
edges, RR shareability, trips, ILP), the batch (table + RTV) in wall and CPU seconds, and for comparison the
greedy cheapest insertion of the same M requests. Medians over --repeat timed repeats of the same batch.
Target: batch (matrix included) <= 3 s for 1,000 vehicles and 500 requests on 2 cores.

    python benchmarks/bench_pooling.py [--map builtin:city] [--sizes 250x125,1000x500] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))

import numpy as np  # noqa: E402
from tabulate import tabulate  # noqa: E402

from codrive_cli.pooling.insertion import insert_riders  # noqa: E402
from codrive_cli.pooling.rtv import RtvParams, assign_rtv  # noqa: E402
from codrive_cli.roads.loader import load_network  # noqa: E402
from codrive_cli.service.batch import batch_time_matrix, remember_legs, schedule_legs  # noqa: E402

try:   # the searches bounded by the service limits; without them (older trees, for before/after runs) unbounded
    from codrive_cli.service.batch import new_stop_reach  # noqa: E402
except ImportError:
    new_stop_reach = None
from codrive_cli.service.feasibility import evaluate_codes, rider_arrays  # noqa: E402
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


def advance(fleet: FleetSchedules, riders: Riders, T: np.ndarray, now: float) -> tuple[FleetSchedules, np.ndarray]:
    """The fleet driven along its schedules until now [s]: stops reached by then are served (pickups board,
    drop-offs leave). A vehicle with stops left stands at its last served stop, ready when it left it (the kernels
    then see it on its way to the next stop, as the closed loop's snapped position does); an idle one is ready at
    now. Returns (the fleet, picked_at (R,) with the new boardings)."""
    picked = riders.picked_at.copy()
    rider = rider_arrays(riders)
    V, S = fleet.stops.shape
    stops = np.full((V, S), -1, np.int64)
    length, loc, ready, load = np.zeros(V, np.int64), fleet.location.copy(), fleet.t_ready.copy(), fleet.load.copy()
    times = np.empty(S)
    for v in range(V):
        n = int(fleet.length[v])
        codes = fleet.stops[v, :n]
        evaluate_codes(codes, n, fleet.location[v], fleet.t_ready[v], fleet.load[v], CONSTRAINTS.capacity,
                       CONSTRAINTS.dwell_s, T, rider, times)
        done = int(np.searchsorted(times[:n], now, side="right"))
        for k in range(done):
            r, pickup = codes[k] // 2, codes[k] % 2 == 0
            loc[v], ready[v] = (riders.origin[r] if pickup else riders.destination[r]), times[k] + CONSTRAINTS.dwell_s
            if pickup:
                picked[r] = times[k]
            load[v] += riders.party[r] if pickup else -riders.party[r]
        stops[v, :n - done] = codes[done:]
        length[v] = n - done
        if length[v] == 0:
            ready[v] = now
    return FleetSchedules(stops, length, loc, ready, load), picked


def batch(travel: RoadTravel, n_vehicles: int, n_new: int, seed: int = 0):
    """A closed-loop-like batch on the map: (riders, fleet schedules, new rider ids, travel time matrix, seconds for
    it, batch time). N vehicles start idle at random lane nodes; for four 30-s rounds, N/3 requests per round (as
    many per second as the batch's new ones) are inserted greedily and the fleet drives on, so that at the batch
    (t = 150 s) riders are on board, waiting on schedules or delivered. Then M new requests of the last 30 s."""
    net = travel.network
    rng = np.random.default_rng(seed)
    nodes = net.spawn_nodes()
    V, per_round, rounds = n_vehicles, max(1, n_new), 4
    now = 30.0 * (rounds + 1)
    veh_nodes = rng.choice(nodes, V, replace=False)
    n_old = per_round * rounds
    old_origin, old_dest = od_pairs(rng, net.node_xy, nodes, n_old)
    # setup (not timed): earlier rounds on a complete table
    setup = np.r_[veh_nodes, old_origin, old_dest]
    T_setup = travel.node_times(setup, setup)
    t_old = np.concatenate([30.0 * k + rng.uniform(0, 30, per_round) for k in range(rounds)])
    sr = Riders.build(V + np.arange(n_old), V + n_old + np.arange(n_old), t_old, T_setup, CONSTRAINTS)
    fleet = FleetSchedules.build([VehicleState(v, 30.0, 0) for v in range(V)], [[] for _ in range(V)], 8)
    for k in range(rounds):
        t = 30.0 * (k + 1)
        fleet, picked = advance(fleet, sr, T_setup, t)
        sr = replace(sr, picked_at=picked)
        fleet = insert_riders(fleet, sr, np.arange(k * per_round, (k + 1) * per_round), T_setup, CONSTRAINTS).schedules
    fleet, picked = advance(fleet, sr, T_setup, now)
    # the batch at `now`: riders still on a schedule, then the new ones; locations vehicles, origins, destinations
    keep = np.unique(fleet.stops[fleet.stops >= 0] // 2)
    local = np.full(n_old, -1, np.int64)
    local[keep] = np.arange(len(keep))
    O = len(keep)
    R = O + n_new
    new_origin, new_dest = od_pairs(rng, net.node_xy, nodes, n_new)
    origin, dest = V + np.arange(R), V + R + np.arange(R)
    nodes = np.r_[setup[fleet.location], old_origin[keep], new_origin, old_dest[keep], new_dest]
    stops = np.where(fleet.stops >= 0, 2 * local[fleet.stops // 2] + fleet.stops % 2, -1)
    placed = FleetSchedules(stops, fleet.length, np.arange(V, dtype=np.int64), fleet.t_ready, fleet.load)
    t_req = np.r_[t_old[keep], now - rng.uniform(0, 30, n_new)]
    new = O + np.arange(n_new)
    # steady state: legs of the schedules are known from the batches that made them, the vehicles' first legs not
    K = len(nodes)
    T_known = np.full((K, K), np.inf)
    known = np.r_[np.arange(V + O), V + R + np.arange(O)]     # batch locations of the vehicles and earlier riders
    in_setup = np.r_[fleet.location, V + keep, V + n_old + keep]   # ... and in the setup table
    T_known[np.ix_(known, known)] = T_setup[np.ix_(in_setup, in_setup)]
    cache = remember_legs(nodes, T_known, SPEED, placed, origin, dest)

    def table():   # the timed part: what build_batch does with the world's travel oracle
        t0 = time.perf_counter()
        bounds = {}
        if new_stop_reach is not None:
            direct_new = travel.pair_distances(new_origin, new_dest) / SPEED
            bounds = dict(zip(("reach_in_s", "reach_out_s"), new_stop_reach(now, t_req[new], direct_new, CONSTRAINTS)))
        T = batch_time_matrix(travel, nodes, np.r_[origin[new], dest[new]],
                              schedule_legs(placed.stops, placed.length, placed.location, origin, dest), cache,
                              n_starts=V, **bounds)
        return T, time.perf_counter() - t0

    T, _ = table()
    riders = Riders.build(origin, dest, t_req, T, CONSTRAINTS, picked_at=np.r_[picked[keep], np.full(n_new, np.nan)])
    return riders, placed, new, T, table, now


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", default="builtin:city")
    parser.add_argument("--sizes", default="1000x500")
    parser.add_argument("--repeat", type=int, default=3, help="timed repeats of each batch; medians are shown")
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
        riders, fleet, new, T, table, now = batch(travel, n_veh, n_new)
        onboard = int(np.isfinite(riders.picked_at).sum())
        print(f"{n_veh} vehicles: {onboard} riders on board, {len(riders) - n_new - onboard} waiting on a schedule, "
              f"{int((fleet.length > 0).sum())} vehicles with stops, {n_new} new requests")
        times = []   # per repeat: table, rv, rr, trips, ilp, table + rtv, rtv cpu, insertion [s]
        for _ in range(args.repeat):
            cpu_table = time.process_time()
            _, t_table = table()
            cpu_table = time.process_time() - cpu_table
            cpu = time.process_time()
            res = assign_rtv(fleet, riders, new, T, CONSTRAINTS, now, params)
            cpu = time.process_time() - cpu
            s = res.stats["seconds"]
            t1 = time.perf_counter()
            ins = insert_riders(fleet, riders, new, T, CONSTRAINTS)
            times.append([t_table, s["rv"], s["rr"], s["trips"], s["ilp"], t_table + s["total"], cpu_table + cpu,
                          time.perf_counter() - t1])
        med = np.median(np.array(times), axis=0)
        rows.append([n_veh, n_new, T.shape[0], *(f"{x:.2f}" for x in med[:7]), res.stats["rv_edges"],
                     res.stats.get("rr_edges", 0), res.stats["trips"], res.stats["assigned"], f"{med[7]:.2f}",
                     int((ins.vehicle >= 0).sum())])
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; 'batch cpu s': CPU seconds of table + RTV "
          "over all threads; "
          f"medians of {args.repeat} repeats")
    print(tabulate(rows, headers=["vehicles", "new", "locations", "table s", "rv s", "rr s", "trips s", "ilp s",
                                  "batch s (table+rtv)", "batch cpu s", "rv edges", "rr edges", "trips", "rtv assigned",
                                  "insertion s", "ins. assigned"]))


if __name__ == "__main__":
    main()
