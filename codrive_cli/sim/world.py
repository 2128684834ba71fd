"""The typed world state an episode's stages read and update: map, stopping places, fleet, requests, clock, and
what one stage hands the next within a step."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from codrive_cli.config import Scenario
from codrive_cli.roads import load_network
from codrive_cli.sim.fleet import Fleet, scripted_fleet, spawn_fleet
from codrive_cli.sim.junctions import LINK_M
from codrive_cli.sim.requests import RequestTable, StoppingPlaces


@dataclass
class World:
    scenario: Scenario
    network: object              # codrive_cli.roads.RoadNetwork (immutable)
    places: StoppingPlaces       # where vehicles stop and passengers wait
    fleet: Fleet
    requests: RequestTable
    dt: float                    # [s]
    k: int = 0                   # current step; t = k dt
    startup_events: list[tuple[float, str]] = field(default_factory=list)   # from building (skipped rows, ...)
    schedule_skipped: dict[str, int] = field(default_factory=dict)         # request rows skipped, by reason
    electric: object | None = None         # sim.electric.Electric with fleet.energy (fleet.soc then set), else None
    range_budget: object | None = None     # energy.budget.RangeBudget: electric.budget, what dispatchers read
    background: object | None = None       # sim.background.Background with `traffic` (fleet rows past the taxis)
    # handed from stage to stage within a step (sim/episode.py lists who writes and who reads them)
    stop_s: np.ndarray | None = None       # (N,) [m] along each route where the rear axle is to stop (inf: none);
                                           # None: no stop lines (stop_lines -> plan)
    speed_floor: np.ndarray | None = None  # (N,) [m/s] slowest speed the step lets each vehicle reach (plan -> step)
    controls: np.ndarray | None = None     # (N, 2) [delta rad, a m/s^2] held over [t, t + dT) (control -> step)
    plan_ahead: np.ndarray | None = None   # (N, K, 4) the plan's states from this step on, K >= 1 (control ->
                                           # drive: a cooperative vehicle's last resort, traffic/emergency.py)

    @property
    def t(self) -> float:
        return self.k * self.dt


def build_world(scenario: Scenario) -> World:
    """Load the map, place the fleet and draw the request schedule, all seeded from scenario.seed."""
    network = load_network(scenario.map, interp_step_m=scenario.route_step_m)
    rng_fleet, rng_requests, rng_energy, rng_traffic = (np.random.default_rng(s)
                                                        for s in np.random.SeedSequence(scenario.seed).spawn(4))
    places = StoppingPlaces.for_fleet(network, scenario.fleet, scenario.vehicle)
    if scenario.fleet.scripted is not None:
        fleet = scripted_fleet(scenario.fleet.scripted, scenario.vehicle, scenario.route_step_m)
    else:
        fleet = spawn_fleet(places, scenario.fleet.size, scenario.vehicle, rng_fleet, 2.0 * scenario.vehicle.length)
    if scenario.junctions.box_speed is not None:
        fleet.limit_box_speed(network.node_xy[network.node_in_junction], LINK_M, scenario.junctions.box_speed)
    electric = None
    if scenario.fleet.energy is not None:
        from codrive_cli.sim.electric import build_electric

        electric, fleet.soc = build_electric(scenario, network, places, rng_energy)
        electric.refresh_budget(fleet, scenario.fleet.energy.reserve_soc)
    schedule = _request_schedule(scenario, places, network, rng_requests)
    background = None
    if scenario.traffic is not None:
        from codrive_cli.sim.background import Background

        background = Background(scenario, network, fleet, rng_traffic)
    world = World(scenario, network, places, fleet, RequestTable(schedule.specs), scenario.timing.dt,
                  schedule_skipped=dict(schedule.skipped), electric=electric,
                  range_budget=None if electric is None else electric.budget, background=background)
    world.startup_events = [(float(e.get("t", 0.0)), str(e["event"])) for e in schedule.events]
    world.startup_events[:0] = _map_events(network)
    if background is not None:
        world.startup_events += [(0.0, text) for text in background.trips.events]
        world.startup_events.append((0.0, f"background traffic: {len(background.rows)} rows for background "
                                          "vehicles on the map at once"))
    if electric is not None:
        world.startup_events.append((0.0, f"{len(electric.stations)} chargers ({electric.stations.source}), "
                                          f"{int(electric.plugs.sum())} plugs"
                                          + (f"; fewer kerb places than asked: {electric.shortfall}"
                                             if electric.shortfall else "")))
    return world


def _map_events(network) -> list[tuple[float, str]]:
    """What loading the map did: the OSM import cache, and what was pruned as unroutable."""
    events = []
    source = getattr(network, "source", None) or {}
    if source.get("osm_cache"):
        events.append((0.0, f"map {source.get('spec')}: OSM import cache {source['osm_cache']} ({source.get('file')})"))
    pruned = getattr(network, "pruned", None)
    if pruned is not None and pruned.nodes:
        events.append((0.0, f"map pruned: {pruned.summary()}"))
    return events


def _request_schedule(scenario: Scenario, places, network, rng):
    from codrive_cli.demand import build_schedule

    return build_schedule(scenario.requests, scenario.timing, scenario.fleet.size, places, network, rng)
