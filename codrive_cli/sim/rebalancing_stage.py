"""Pooling stage, run every step: time-weighted occupancy (sampled every second), and idle rebalancing every
rebalancing.period_s.

Rebalancing (rebalancing.name = lp): free vehicles without stops (with fleet.energy: with range for the move and
on to a charger) are supply at their cell (or at the cell they
are already heading to); predicted demand per cell is its arrival rate over the last window_s times horizon_s;
the moves (pooling.rebalancing, HiGHS transport LP) route each chosen vehicle to the stopping place nearest its
target cell's centre. A rebalancing vehicle stays free: any dispatch takes it over. Its kilometres are empty
kilometres (nobody on board).
"""

from __future__ import annotations

from itertools import chain

import numpy as np

from codrive_cli.core.states import FREE
from codrive_cli.pooling.rebalancing import CellGrid, arrival_rates, plan_rebalancing
from codrive_cli.service.metrics import OccupancyMeter, pooling_metrics


class PoolingStage:
    """Stage "pool", every step after the bicycle step. batch_ms: the dispatch stage's compute time per batch [ms]
    (a list it appends to), for the pooled-service metrics."""

    name, clock, every, after_step = "pool", "serving", 1, True

    def __init__(self, world, router, journal, recorder, batch_ms: list[float]):
        self.world, self.router, self.journal, self.recorder, self.batch_ms = world, router, journal, recorder, batch_ms
        sc = world.scenario
        self.cfg = sc.rebalancing
        self.meter = OccupancyMeter(sc.fleet.capacity)
        self.grid = CellGrid.covering(world.network.bounds, self.cfg.cell_m)
        self.next_t = self.cfg.period_s
        self.heading_to: dict[int, np.ndarray] = {}   # vehicle -> rebalancing target point [m]
        self.moves = 0
        self.start_odometer: dict[int, float] = {}
        self.rebalancing_m = 0.0
        self.sample_every = max(1, int(round(1.0 / world.dt)))   # occupancy: one sample per second of driving

    def __call__(self, t: float) -> None:
        w = self.world
        fleet, req = w.fleet, w.requests
        if w.k % self.sample_every == 0:
            self.meter.update(seats_taken(fleet, req.party_size), self.sample_every * w.dt)
        for vid in list(self.heading_to):
            if fleet.stops[vid] or fleet.status[vid] != FREE:  # taken over by dispatch
                self._end_move(vid)
        if self.cfg.name == "lp" and t >= self.next_t - 1e-9:
            self.next_t += self.cfg.period_s
            self.rebalance(t)

    def _end_move(self, vid: int) -> None:
        self.heading_to.pop(vid, None)
        self.rebalancing_m += self.world.fleet.odometer[vid] - self.start_odometer.pop(vid, 0.0)

    def rebalance(self, t: float) -> None:
        w, cfg = self.world, self.cfg
        fleet, req = w.fleet, w.requests
        idle = np.flatnonzero((fleet.status == FREE) & np.array([not s for s in fleet.stops]))
        budget = None if w.electric is None else w.electric.budget
        if budget is not None:   # only vehicles with range move (and below, only as far as it goes)
            idle = idle[budget.range_m[idle] > 0.0]
        if not idle.size:
            return
        where = np.array([self.heading_to.get(int(v), fleet.states[v, :2]) for v in idle]).reshape(-1, 2)
        n = req.n_spawned
        rates = arrival_rates(self.grid, req.origin[:n], req.t_spawn[:n], t, cfg.window_s)
        plan = plan_rebalancing(self.grid, where, rates * cfg.horizon_s, speed_mps=w.scenario.vehicle.v_ref)
        centres = self.grid.centres()
        for m, cell in plan.moves:
            vid = int(idle[m])
            node, target = w.places.snap(centres[cell])
            route = self.router.route(vid, target)
            if route is None or (budget is not None and budget.shortfall_m(vid, route.length, node) > 0.0):
                continue
            if vid in self.heading_to:
                self._end_move(vid)
            fleet.set_route(vid, route)
            self.heading_to[vid] = np.asarray(target, float)
            self.start_odometer[vid] = float(fleet.odometer[vid])
            self.moves += 1
            self.recorder.log_route(t, vid, route.xy, "rebalance")
        if len(plan.moves):
            self.journal.event(t, f"rebalancing: {len(plan.moves)} idle vehicles sent toward demand", kind="rebalance")

    def metrics(self) -> dict:
        """Pooled-service metrics for summary.json (service.metrics.pooling_metrics) at the episode's end."""
        w = self.world
        for vid in list(self.heading_to):
            self._end_move(vid)
        fleet, req, sc = w.fleet, w.requests, w.scenario
        frame = req.frame()
        return pooling_metrics(frame, direct_ride_s(w, frame), self.meter.seconds, float(fleet.odometer.sum()) / 1e3,
                               float(fleet.empty_odometer.sum()) / 1e3, np.array(self.batch_ms),
                               sc.service.max_wait_s, w.t, self.rebalancing_m / 1e3, self.moves)


def direct_ride_s(world, frame) -> np.ndarray:
    """(n,) direct road ride time [s] at vehicle.v_ref of each completed request in the table, NaN otherwise."""
    from codrive_cli.service.travel import shared_road_travel

    out = np.full(len(frame), np.nan)
    done = np.flatnonzero(frame["t_arrival"].notna().to_numpy())
    if not done.size:
        return out
    travel = shared_road_travel(world.network, float(world.scenario.vehicle.v_ref))
    net = world.network
    o = net.nearest_nodes(frame[["origin_x", "origin_y"]].to_numpy(float)[done])
    d = net.nearest_nodes(frame[["destination_x", "destination_y"]].to_numpy(float)[done])
    out[done] = travel.pair_distances(o, d) / travel.speed_mps   # node_times' diagonal, one search per origin hub
    return out


def seats_taken(fleet, party_size: np.ndarray) -> np.ndarray:
    """(N,) int64 seats in use per vehicle: the party sizes (R,) of the requests on board, summed over the occupied
    vehicles only (a Python sum per vehicle cost 0.2 ms a call at 200 vehicles)."""
    seats = np.zeros(len(fleet.onboard), np.int64)
    occupied = np.flatnonzero(fleet.n_onboard)
    if occupied.size:
        counts = fleet.n_onboard[occupied]
        riders = np.fromiter(chain.from_iterable(map(fleet.onboard.__getitem__, occupied.tolist())), np.int64,
                             int(counts.sum()))
        seats[occupied] = np.add.reduceat(party_size[riders], np.cumsum(counts) - counts)
    return seats
