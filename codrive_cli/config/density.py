"""How densely a long, large episode writes its recording and trajectories, and how dispatch prunes candidates."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class RecordingDensity(_Frozen):
    """What goes into episode.rrd."""

    period_s: float | None = Field(None, gt=0, description="vehicle poses every this many seconds [s]; "
                                                           "default every step")
    full_rate_vehicles: int | tuple[int, ...] | None = Field(
        None, description="vehicles logged every step anyway: the first n (an int) or a list of ids")
    bev_every: int = Field(1, ge=1, description="keep the BEV image of every n-th VLM exchange only")
    route_step_m: float = Field(5.0, gt=0, description="routes drawn with a point every this many metres [m]")
    plans: Literal["all", "full_rate"] = Field(
        "all", description="whose predicted trajectories are drawn each cycle: every vehicle's, or only those of "
                           "full_rate_vehicles")


class TrajectoryDensity(_Frozen):
    """What goes into trajectories.parquet."""

    period_s: float | None = Field(None, gt=0, description="every vehicle's state every this many seconds [s]; "
                                                           "default every step")
    full_rate_vehicles: int | tuple[int, ...] | None = Field(
        None, description="vehicles written every step anyway: the first n (an int) or a list of ids")
