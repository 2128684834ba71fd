"""The recording interface the episode calls. `NullRecorder` is used with `--no-record`.

All rerun code lives in codrive_cli/recording/rerun_recorder.py; the episode only talks to this protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class StepFrame:
    """Everything visible at one simulation step."""

    t: float                      # [s]
    vehicle_ids: np.ndarray       # (N,) int
    states: np.ndarray            # (N, 4) [x m, y m, theta rad, v m/s]
    status: np.ndarray            # (N,) int, codrive_cli.core.states FREE / TO_PICKUP / TO_DROPOFF / SCRIPTED
    request_ids: np.ndarray       # (R,) int, spawned requests so far
    request_origin: np.ndarray    # (R, 2) [m]
    request_destination: np.ndarray  # (R, 2) [m]
    request_state: np.ndarray     # (R,) int, WAITING / ASSIGNED / ONBOARD / ARRIVED / UNREACHABLE (core.states)
    scalars: dict[str, float]     # e.g. response_rate, completion_rate, min_gap, mean_wait_s, plan_time_ms


class Recorder(Protocol):
    def start(self, scenario: Any, network: Any, run_dir: Path) -> None: ...
    def log_step(self, frame: StepFrame) -> None: ...
    def log_route(self, t: float, vehicle_id: int, route_xy: np.ndarray, purpose: str) -> None: ...
    def log_plan(self, t: float, vehicle_ids: np.ndarray, predicted: np.ndarray,
                 groups: tuple[tuple[int, ...], ...], stats: dict) -> None: ...
    def log_dialogue(self, t: float, kind: str, record: dict) -> None: ...
    def log_event(self, t: float, text: str) -> None: ...
    def close(self) -> Path | None: ...


class NullRecorder:
    def start(self, scenario, network, run_dir): pass
    def log_step(self, frame): pass
    def log_route(self, t, vehicle_id, route_xy, purpose): pass
    def log_plan(self, t, vehicle_ids, predicted, groups, stats): pass
    def log_dialogue(self, t, kind, record): pass
    def log_event(self, t, text): pass
    def close(self): return None
