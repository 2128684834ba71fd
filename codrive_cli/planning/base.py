"""The planner contract: a planning problem in, a planned trajectory with feedback gains out.

Conventions: states [x m, y m, theta rad, v m/s] (rear axle), controls [delta rad, a m/s^2], horizon H steps of dt.
A vehicle is free (parked) when its whole reference has v = 0 and it is (almost) standing: it must hold still, and
the cooperative planner treats it as an obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from codrive_cli.core.states import PARKED_SPEED


@dataclass(frozen=True)
class PlanningProblem:
    states: np.ndarray       # (N, 4) current states [x m, y m, theta rad, v m/s]
    references: np.ndarray   # (N, H+1, 4) reference states; row 0 ~ current; theta continuous along each row
    vehicle_ids: np.ndarray  # (N,) int ids, stable across cycles
    dt: float                # [s]
    t: float = 0.0           # simulation time of the current states [s]
    stood_s: np.ndarray | None = None   # (N,) [s] how long each has been below STANDING_SPEED (None: unknown)
    creeping: np.ndarray | None = None  # (N,) bool: crept in the previous cycle (planning/creep.py)
    reversed_m: np.ndarray | None = None       # (N,) [m] backed off so far in the present lock (planning/backoff.py)
    since_backoff_s: np.ndarray | None = None  # (N,) [s] since each last backed off (inf: never)
    # (the last four: traffic.state.TrafficState.inputs, which carries them from cycle to cycle)
    external: np.ndarray | None = None          # (N,) bool: not decision variables (human-driven vehicles) ...
    external_states: np.ndarray | None = None   # (N, H+1, 4) ... whose predicted states (rows of `external`) the
    external_controls: np.ndarray | None = None  # (N, H, 2) plan keeps, with these controls: fixed obstacles that
                                                 # the safety net never brakes (planning/cooperative.py)
    external_reach: np.ndarray | None = None   # (N, 2) [t_r s, d_r m/s^2] of external rows: how late and how gently
                                               # they may brake (admm/collision.py; None: as planned)

    def __post_init__(self) -> None:
        n = self.states.shape[0]
        if self.states.shape != (n, 4) or self.references.ndim != 3 or self.references.shape[0] != n \
                or self.references.shape[2] != 4 or self.references.shape[1] < 2 or self.vehicle_ids.shape != (n,):
            raise ValueError(f"inconsistent shapes: states {self.states.shape}, references {self.references.shape},"
                             f" vehicle_ids {self.vehicle_ids.shape}")
        if len(set(self.vehicle_ids.tolist())) != n:
            raise ValueError("vehicle_ids must be unique")
        if self.external is not None and (self.external.shape != (n,) or self.external_states is None
                                          or self.external_states.shape != self.references.shape
                                          or self.external_controls is None
                                          or self.external_controls.shape != (n, self.horizon, 2)):
            raise ValueError("external needs external_states (N, H+1, 4) and external_controls (N, H, 2)")

    def externals(self) -> np.ndarray:
        """(N,) bool: the rows whose plans are given (external), none if unset."""
        return np.zeros(self.size, dtype=bool) if self.external is None else self.external

    @property
    def size(self) -> int:
        return self.states.shape[0]

    @property
    def horizon(self) -> int:
        return self.references.shape[1] - 1

    def unwrapped_references(self) -> np.ndarray:
        """References shifted by multiples of 2 pi so each row starts within pi of the vehicle's heading."""
        refs = np.array(self.references, dtype=np.float64)
        turns = np.round((self.states[:, 2] - refs[:, 0, 2]) / (2 * np.pi))
        refs[:, :, 2] += 2 * np.pi * turns[:, None]
        return refs

    def parked(self) -> np.ndarray:
        """(N,) bool: zero-speed reference and standing (free vehicles waiting in place)."""
        return (np.abs(self.references[:, :, 3]).max(axis=1) == 0.0) & (np.abs(self.states[:, 3]) < PARKED_SPEED)


@dataclass(frozen=True)
class TrafficReport:
    """What one cycle's traffic mechanisms did, by vehicle id (empty for planners without them); the episode's
    traffic state (traffic.state.TrafficState) is updated from it."""

    creeping: tuple[int, ...] = ()          # creeping past standing vehicles (creep.py)
    backing: tuple[int, ...] = ()           # backing off to let a locked partner through (backoff.py)
    backing_m: tuple[float, ...] = ()       # [m] how far each of `backing` backs off this cycle, to the mm
    safety_fallbacks: tuple[int, ...] = ()  # braked to rest by the safety net (safety.py)
    safety_fallback_reason: str = ""        # why, when there are any


@dataclass(frozen=True)
class PlanResult:
    controls: np.ndarray     # (N, H, 2) [delta rad, a m/s^2], within bounds
    states: np.ndarray       # (N, H+1, 4) predicted states under `controls` with the exact bicycle model
    gains: np.ndarray        # (N, H, 2, 4) u = controls[k] + gains[k] @ (x - states[k]) (theta difference wrapped)
    groups: tuple[tuple[int, ...], ...]  # subgraphs as tuples of vehicle ids (singletons included)
    stats: dict[str, Any] = field(default_factory=dict)  # iterations, residuals, solve_time_s, cost, ...
    traffic: TrafficReport = TrafficReport()             # the traffic mechanisms' decisions this cycle


class Planner(Protocol):
    name: str

    def plan(self, problem: PlanningProblem) -> PlanResult: ...


class Grouping(Protocol):
    """Collision-risk subgraphs: lists of vehicle ids; the planner merges overlaps by union-find, keeps singletons."""

    def groups(self, problem: PlanningProblem) -> list[list[int]]: ...


@dataclass(frozen=True)
class Bounds:
    """Input box, speed floor, grip and wheelbase, from the scenario's vehicle parameters.

    The speed floor makes the acceleration bound state-dependent: a_k >= (v_min - v_k) / dt (no reversing at 0);
    the grip the steering bound: |delta_k| <= atan(b grip / v_k^2) (dynamics.steer_limit; inf: steer_max).
    """

    wheelbase: float
    umin: np.ndarray  # (2,) [-steer_max rad, accel_min m/s^2]
    umax: np.ndarray  # (2,) [steer_max rad, accel_max m/s^2]
    v_min: float = 0.0  # [m/s]
    grip: float = np.inf  # [m/s^2] most lateral acceleration

    @classmethod
    def from_vehicle(cls, vehicle: Any) -> "Bounds":
        grip = getattr(vehicle, "lateral_grip", None)
        return cls(float(vehicle.wheelbase), np.array([-vehicle.steer_max, vehicle.accel_min], dtype=np.float64),
                   np.array([vehicle.steer_max, vehicle.accel_max], dtype=np.float64),
                   float(getattr(vehicle, "v_min", 0.0)), np.inf if grip is None else float(grip))


def make_planner(name: str, options: Any, vehicle: Any, timing: Any, grouping: Grouping | None = None) -> Planner:
    """Build a planner by name. `options` is a dict (validated here) or an options model instance.

    vehicle: has wheelbase, length, width, steer_max, accel_min, accel_max, v_ref (and v_min, default 0); timing: has dt, horizon_s,
    replan_s. grouping: the collision-risk subgraphs for `admm` / `centralized`; None means the authors' rule
    (grouping.RuleGrouping); grouping.make_grouping("none", timing) puts every vehicle in one subgraph.
    """
    from codrive_cli.planning.options import PLANNER_OPTIONS

    if name not in PLANNER_OPTIONS:
        raise ValueError(f"unknown planner {name!r}; known: {', '.join(sorted(PLANNER_OPTIONS))}")
    model = PLANNER_OPTIONS[name]
    opts = options if isinstance(options, model) else model.model_validate(dict(options or {}))
    bounds = Bounds.from_vehicle(vehicle)
    if name == "independent":
        from codrive_cli.planning.independent import IndependentPlanner

        return IndependentPlanner(opts, bounds)
    if name == "admm":
        from codrive_cli.planning.cooperative import AdmmPlanner

        return AdmmPlanner(opts, bounds, vehicle, timing, grouping)
    from codrive_cli.planning.centralized import CentralizedPlanner

    return CentralizedPlanner(opts, bounds, vehicle, timing, grouping)
