"""The `traffic` options model, composed by the scenario schema: background vehicles beside the taxis (null, the
paper's setting, means the roads hold only the fleet).

A background vehicle makes one trip: it enters at its origin when there is room, follows an A* lane route and
leaves at its destination. It is human-driven (the Intelligent Driver Model along its lane, pure pursuit steering,
gap acceptance at junctions: traffic/idm.py, traffic/pursuit.py, docs/guide/traffic-model.md), or, with
probability `cav_share`, cooperative: planned by the cooperative planner with the taxis, never dispatched.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from codrive_cli.demand.options import GeneratedDemand


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class GeneratedFlow(GeneratedDemand):
    """Generated background flow: the gravity model of `requests.model: generated` over the map's lanes, where
    trips_per_hour counts the vehicles entering per hour."""

    trips_per_hour: float = Field(1000.0, gt=0, description="background vehicles entering per hour, whole map "
                                  "[vehicles/h]")
    profile: Literal["weekday", "flat"] | tuple[float, ...] = Field(
        "flat", description="relative flow per hour of day: a name or 24 weights (normalised to mean 1)")


class Drivers(_Frozen):
    """The human drivers: IDM parameters (Treiber, Hennecke and Helbing 2000), each drawn per driver around its
    value with the coefficient of variation `variation` (log-normal, seeded), pure pursuit and gap acceptance."""

    speed_factor: float = Field(1.0, gt=0, description="desired speed as a share of the route's speed cap there "
                                "(cruise speed, curves, junction boxes) [-]")
    time_headway_s: float = Field(1.5, gt=0, description="IDM safe time headway T [s]")
    min_gap_m: float = Field(2.5, ge=0, description="IDM minimum bumper gap s0 [m] (SUMO's minGap)")
    accel: float = Field(2.0, gt=0, description="IDM maximum acceleration a [m/s^2]; with b and T string-stable at "
                         "every density (docs/guide/traffic-model.md)")
    decel: float = Field(2.0, gt=0, description="IDM comfortable deceleration b [m/s^2]")
    delta: float = Field(4.0, gt=0, description="IDM acceleration exponent [-]")
    variation: float = Field(0.1, ge=0, le=0.5, description="per-driver coefficient of variation of the speed "
                             "factor, headway, acceleration and deceleration [-]; 0 = identical drivers")
    critical_gap_s: float = Field(1.0, ge=0, description="junction gap acceptance: a driver enters when it reaches "
                                  "every conflict this long after the vehicle there has cleared it [s] (SUMO's "
                                  "jmTimegapMinor)")
    reaction_s: float = Field(1.0, ge=0, description="how late a driver may start to brake, as the cooperative "
                              "planner allows for it: its braking envelope lets a driver that a taxi crosses or "
                              "pulls in front of drive on this long, then brake at its comfortable deceleration "
                              "(planning/admm/collision.py) [s]")
    lookahead_m: float = Field(4.0, gt=0, description="pure pursuit: shortest look-ahead distance [m]")
    lookahead_s: float = Field(0.8, ge=0, description="pure pursuit: look-ahead time (distance = max(lookahead_m, "
                               "lookahead_s x speed)) [s]")


class OdFlow(_Frozen):
    """An origin-destination table: rows origin zone, destination zone, vehicles per hour; the zones (id, then
    lon,lat or x,y) from a zone table. A vehicle starts and ends at a lane node of its zone (the nodes nearest each
    zone's centroid, `zone_radius_m` around it)."""

    table: Path = Field(description="CSV: origin, destination, vehicles_per_hour")
    zones: Path = Field(description="CSV: zone id, then lon,lat or x,y (the map frame)")
    zone_radius_m: float = Field(300.0, gt=0, description="a zone's lane nodes lie this close to its centroid [m]")


class SumoRoutes(_Frozen):
    """SUMO route files for the map's SUMO network (traffic/sumo_routes.py): each passenger car's vehicle, trip or
    flow starts at the lane node nearest its first edge at departPos and ends at the one nearest its last edge at
    arrivalPos; our A* drives it between them (the file's intermediate edges are not followed)."""

    routes: Path | tuple[Path, ...] = Field(description="SUMO route file(s) (.rou.xml): their vehicles, trips and "
                                            "flows, with the routes and vehicle types they name")
    net: Path = Field(description="the SUMO network (.net.xml) the routes refer to, e.g. from codrive map export")
    snap_radius_m: float = Field(10.0, gt=0, description="a trip's end lies this close to a lane node of ours "
                                 "heading its way [m]")

    @property
    def files(self) -> tuple[Path, ...]:
        return self.routes if isinstance(self.routes, tuple) else (self.routes,)


class Insertion(_Frozen):
    """Where a vehicle enters: at its origin's lane node, once no vehicle is within room_m of it."""

    room_m: float = Field(15.0, gt=0, description="free space round the origin a vehicle needs to enter [m]")
    max_wait_s: float = Field(600.0, gt=0, description="a vehicle that found no room this long gives up its trip "
                              "(counted: background_not_inserted) [s]")


class Traffic(_Frozen):
    """Background vehicles: a flow over the map, human-driven or (cav_share) cooperative."""

    model: Literal["generated", "od", "sumo"] = Field(
        "generated", description="where trips come from: generated over the map like requests.model: generated, an "
        "origin-destination table, or SUMO route files")
    generated: GeneratedFlow = Field(GeneratedFlow(), description="the generated flow (model: generated)")
    od: OdFlow | None = Field(None, description="the origin-destination table (model: od)")
    sumo: SumoRoutes | None = Field(None, description="the SUMO route files (model: sumo)")
    drivers: Drivers = Field(Drivers(), description="the human drivers")
    prediction: Literal["idm", "constant_speed"] = Field(
        "idm", description="how the cooperative planner predicts a human-driven vehicle over its horizon: IDM "
        "along its route (behind its leader's reference), or at constant speed along its route")
    cav_share: float = Field(0.0, ge=0, le=1, description="share of background vehicles that are cooperative: "
                             "planned with the taxis by the cooperative planner, never dispatched [-]")
    insertion: Insertion = Field(Insertion(), description="how vehicles enter")
    max_vehicles: int | None = Field(None, ge=1, description="most background vehicles on the map at once "
                                     "[vehicles]; default three times the flow's expected number in the network")

    @model_validator(mode="after")
    def _source(self):
        if self.model == "od" and self.od is None:
            raise ValueError("traffic.model: od needs traffic.od (table and zones)")
        if self.model == "sumo" and self.sumo is None:
            raise ValueError("traffic.model: sumo needs traffic.sumo (routes and net)")
        return self
