"""Step stage, every step: the fleet moves from t to t + dT under world.controls through the exact bicycle
(core/bicycle.py), no slower than world.speed_floor; the trajectory table gets the state and control of t, and the
odometers the distance driven (empty: nobody on board). Reports the fleet's kilometres."""

from __future__ import annotations

from codrive_cli.core.bicycle import step_fleet
from codrive_cli.sim.fleet_kernels import drive_odometers


class StepStage:
    name, clock, every, after_step = "step", "simulation", 1, False

    def __init__(self, world, log):
        self.world, self.log = world, log   # log: sim.outputs.StepLog, which writes the trajectory table

    def __call__(self, t: float) -> None:
        w = self.world
        fleet = w.fleet
        previous, controls = fleet.states, w.controls
        fleet.states = step_fleet(previous, controls, w.dt, w.scenario.vehicle.wheelbase, w.speed_floor)
        self.log.trajectory(w.k, previous, controls)
        drive_odometers(previous, fleet.states, fleet.n_onboard, fleet.odometer, fleet.empty_odometer)

    def metrics(self) -> dict:
        fleet = self.world.fleet
        taxis = slice(0, fleet.taxis)       # (background rows drive no passengers)
        vkt = float(fleet.odometer[taxis].sum())   # [m]
        return {"vkt_km": vkt / 1e3,
                "empty_km_share": float(fleet.empty_odometer[taxis].sum() / vkt) if vkt > 0 else 0.0}
