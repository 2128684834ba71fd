"""Pooled service and idle rebalancing settings (`service:` and `rebalancing:` sections).

The defaults keep the paper's behaviour: `fleet.capacity` is 1 and rebalancing is off; the service limits only
bind the pooled dispatchers (`insertion`, `rtv`).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Rtv(_Frozen):
    """Alonso-Mora RTV pruning and ILP settings (codrive_cli/pooling/rtv.py)."""

    max_trip_size: int = Field(4, ge=1, le=10, description="riders added to one vehicle per batch, at most")
    max_candidates: int = Field(8, ge=1, le=60, description="new riders considered per vehicle")
    max_vehicles_per_rider: int = Field(20, ge=1, description="vehicles considered per new rider")
    max_pickup_candidates: int = Field(60, ge=1, description="per rider, insertions tried only in the vehicles "
                                                             "that can reach its origin first")
    max_trips_per_vehicle: int = Field(32, ge=1, description="per-vehicle budget of feasible trips (counted, not "
                                                             "timed, so a seed gives the same result anywhere)")
    unassigned_penalty_s: float = Field(1e4, gt=0, description="ILP cost of leaving a request unassigned [s]")
    ilp_time_limit_s: float = Field(30.0, gt=0, description="HiGHS time limit [s]")


class Service(_Frozen):
    """Limits every schedule change respects, for everyone on board (pooled dispatchers)."""

    max_wait_s: float = Field(300.0, gt=0, description="latest pickup after the request appears [s]")
    max_detour_ratio: float = Field(2.0, ge=1, description="ride time at most this many times the direct ride [-]")
    max_delay_s: float = Field(600.0, ge=0, description="ride time at most the direct ride plus this [s]")
    dwell_s: float = Field(0.0, ge=0, description="time planned at each stop [s]")
    speed_mps: float | None = Field(None, gt=0, description="planning speed for travel times [m/s]; "
                                                            "default vehicle.v_ref")
    lane_change_every: int | None = Field(10, ge=1, description="travel-time searches keep a lane change every "
                                          "n lane nodes (exact within a few blocks of each start): about 4x fewer "
                                          "branch points on multi-lane roads; 1 or null: every lane change")
    rtv: Rtv = Field(Rtv(), description="the rtv dispatcher's pruning and ILP settings")


class Rebalancing(_Frozen):
    """Idle vehicles sent toward cells where predicted demand exceeds supply (min-cost transport LP)."""

    name: Literal["none", "lp"] = Field("none", description="none: idle vehicles stay where they are; lp: "
                                                            "the transport LP every period_s")
    period_s: float = Field(60.0, gt=0, description="how often idle vehicles are rebalanced [s]")
    cell_m: float = Field(500.0, gt=0, description="side of the square demand cells [m]")
    window_s: float = Field(600.0, gt=0, description="arrival rates are counted over this past window [s]")
    horizon_s: float = Field(300.0, gt=0, description="predicted demand = arrival rate x this [s]")
