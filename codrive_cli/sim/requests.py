"""Passenger requests in an episode: where they stop (StoppingPlaces) and their lifecycle table.

The spawn schedule itself comes from codrive_cli.demand (paper generator, CSV, trip tables, generated demand).

Lifecycle (paper): spawned -> assigned (vehicle id, t_assign) -> picked (t_pickup) -> arrived (t_arrival).
A request whose destination cannot be reached by road from its origin is marked unreachable at spawn, reported,
and never dispatched; it still counts in the totals, so rates stay honest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from codrive_cli.core.states import ARRIVED, ASSIGNED, ONBOARD, UNREACHABLE, WAITING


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

    def __init__(self, specs: list):   # demand.RequestSpec, sorted by t_spawn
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
        return (self.state[: self.n_spawned] == WAITING).nonzero()[0]

    def assign(self, rid: int, vehicle: int, t: float) -> None:
        self.state[rid], self.vehicle[rid], self.t_assign[rid] = ASSIGNED, vehicle, t

    def unassign(self, rid: int) -> None:
        self.state[rid], self.vehicle[rid], self.t_assign[rid] = WAITING, -1, np.nan

    def pick(self, rid: int, t: float) -> None:
        self.state[rid], self.t_pickup[rid] = ONBOARD, t

    def arrive(self, rid: int, t: float) -> None:
        self.state[rid], self.t_arrival[rid] = ARRIVED, t

    def counts(self) -> dict[str, int]:
        n = np.bincount(self.state[: self.n_spawned], minlength=UNREACHABLE + 1)   # one pass, every step
        return {"spawned": self.n_spawned, "waiting": int(n[WAITING]), "assigned": int(n[ASSIGNED]),
                "onboard": int(n[ONBOARD]), "arrived": int(n[ARRIVED]), "picked": int(n[ONBOARD] + n[ARRIVED])}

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


class SpawnStage:
    """Stage, every step: reveal the requests spawned by t. Reports the schedule's skipped rows."""

    name, clock, every, after_step = "spawn", "dispatch", 1, False

    def __init__(self, world):
        self.world = world

    def __call__(self, t: float) -> None:
        self.world.requests.spawn_until(t)

    def metrics(self) -> dict:
        skipped = self.world.schedule_skipped
        return {"requests_skipped": sum(skipped.values()),
                **{f"requests_skipped_{reason}": n for reason, n in sorted(skipped.items())}}
