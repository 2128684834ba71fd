"""Demand: the request schedule of an episode, from the paper's generator, trip tables or generated city demand.

    from codrive_cli.demand import build_schedule
    schedule = build_schedule(scenario.requests, scenario.timing, scenario.fleet.size, places, network, rng)
"""

from codrive_cli.demand.errors import RequestFileError, TripTableError
from codrive_cli.demand.schedule import RequestSpec, Schedule, build_schedule

__all__ = ["RequestFileError", "RequestSpec", "Schedule", "TripTableError", "build_schedule"]
