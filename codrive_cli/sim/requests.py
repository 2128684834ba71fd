"""Passenger requests: the spawn schedule (paper phases or CSV replay) and the lifecycle table.

Lifecycle (paper): spawned -> assigned (vehicle id, t_assign) -> picked (t_pickup) -> arrived (t_arrival).
A request whose destination cannot be reached by road from its origin is marked unreachable at spawn, reported,
and never dispatched; it still counts in the totals, so rates stay honest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from codrive_cli.recording.base import ARRIVED, ASSIGNED, ONBOARD, UNREACHABLE, WAITING


class RequestFileError(ValueError):
    pass


@dataclass(frozen=True)
class RequestSpec:
    t_spawn: float           # [s]
    origin: tuple            # (x, y) [m], snapped to a driving-lane waypoint
    destination: tuple       # (x, y) [m]
    reachable: bool = True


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


def csv_schedule(path, places) -> list[RequestSpec]:
    """Replay a trip table with columns t, ox, oy, dx, dy [s, m]; points snap to the nearest stopping place."""
    try:
        table = pd.read_csv(path)
    except Exception as exc:  # noqa: BLE001 - any parse failure is a bad input file
        raise RequestFileError(f"cannot read request CSV {path}: {exc}") from None
    missing = {"t", "ox", "oy", "dx", "dy"} - set(table.columns)
    if missing:
        raise RequestFileError(f"request CSV {path} lacks columns {sorted(missing)}")
    table = table.sort_values("t", kind="stable")
    specs = []
    for row in table.itertuples(index=False):
        (o, o_xy), (d, d_xy) = places.snap((row.ox, row.oy)), places.snap((row.dx, row.dy))
        reachable = places.network.shortest_path(o, d) is not None
        specs.append(RequestSpec(float(row.t), tuple(o_xy), tuple(d_xy), reachable))
    return specs


@dataclass(frozen=True)
class StoppingPlaces:
    """Where vehicles stop and passengers wait: kerb spots beside the rightmost lane, or lane nodes.

    nodes: (n,) graph nodes; xy: (n, 2) [m] the stopping points level with them.
    """

    network: object
    nodes: np.ndarray
    xy: np.ndarray
    kerb_clearance_m: float | None   # None: stop on the lane centre

    @classmethod
    def for_fleet(cls, network, fleet_cfg, vehicle) -> "StoppingPlaces":
        if fleet_cfg.wait_at == "lane":
            nodes = network.spawn_nodes()
            return cls(network, nodes, network.node_xy[nodes], None)
        clearance = 0.5 * vehicle.width + fleet_cfg.kerb_clearance_m
        nodes = network.kerb_nodes()
        return cls(network, nodes, network.kerb_points(nodes, clearance), clearance)

    def snap(self, xy) -> tuple[int, np.ndarray]:
        """The node nearest to xy [m] and its stopping point."""
        node = self.network.nearest_node(xy)
        if self.kerb_clearance_m is None:
            return node, self.network.node_xy[node]
        return node, self.network.kerb_points([node], self.kerb_clearance_m)[0]


class RequestTable:
    """Columnar state of the requests spawned so far; ids are spawn order."""

    def __init__(self, specs: list[RequestSpec]):
        self.specs = specs
        n = len(specs)
        self.t_spawn = np.array([s.t_spawn for s in specs], float)
        self.party_size = np.array([getattr(s, "party_size", 1) for s in specs], np.int64)
        self.origin = np.array([s.origin for s in specs], float).reshape(n, 2)
        self.destination = np.array([s.destination for s in specs], float).reshape(n, 2)
        self.state = np.where([s.reachable for s in specs], WAITING, UNREACHABLE).astype(np.int8)
        self.vehicle = np.full(n, -1, np.int64)
        self.t_assign = np.full(n, np.nan)
        self.t_pickup = np.full(n, np.nan)
        self.t_arrival = np.full(n, np.nan)
        self.n_spawned = 0

    def __len__(self) -> int:
        return len(self.specs)

    def spawn_until(self, t: float) -> range:
        """Reveal every request with t_spawn <= t; returns the new ids."""
        start = self.n_spawned
        while self.n_spawned < len(self.specs) and self.t_spawn[self.n_spawned] <= t + 1e-9:
            self.n_spawned += 1
        return range(start, self.n_spawned)

    def waiting_ids(self) -> np.ndarray:
        return np.flatnonzero(self.state[: self.n_spawned] == WAITING)

    def assign(self, rid: int, vehicle: int, t: float) -> None:
        self.state[rid], self.vehicle[rid], self.t_assign[rid] = ASSIGNED, vehicle, t

    def unassign(self, rid: int) -> None:
        self.state[rid], self.vehicle[rid], self.t_assign[rid] = WAITING, -1, np.nan

    def pick(self, rid: int, t: float) -> None:
        self.state[rid], self.t_pickup[rid] = ONBOARD, t

    def arrive(self, rid: int, t: float) -> None:
        self.state[rid], self.t_arrival[rid] = ARRIVED, t

    def counts(self) -> dict[str, int]:
        s = self.state[: self.n_spawned]
        return {"spawned": self.n_spawned, "waiting": int((s == WAITING).sum()), "assigned": int((s == ASSIGNED).sum()),
                "onboard": int((s == ONBOARD).sum()), "arrived": int((s == ARRIVED).sum()),
                "picked": int(((s == ONBOARD) | (s == ARRIVED)).sum())}

    def frame(self) -> pd.DataFrame:
        """The per-request table written to requests.parquet (only spawned requests)."""
        n = self.n_spawned
        names = np.array(["waiting", "assigned", "onboard", "arrived", "unreachable"])
        return pd.DataFrame({
            "request_id": np.arange(n), "t_spawn": self.t_spawn[:n],
            "origin_x": self.origin[:n, 0], "origin_y": self.origin[:n, 1],
            "destination_x": self.destination[:n, 0], "destination_y": self.destination[:n, 1],
            "party_size": self.party_size[:n], "state": names[self.state[:n]], "vehicle": self.vehicle[:n],
            "t_assign": self.t_assign[:n], "t_pickup": self.t_pickup[:n], "t_arrival": self.t_arrival[:n],
        })
