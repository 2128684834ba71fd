"""Tiny planning fixtures: the paper's vehicle and timing, straight-line references."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

VEHICLE = SimpleNamespace(wheelbase=2.8, length=4.7, width=1.8, steer_max=0.6, accel_min=-5.0, accel_max=3.0,
                          v_ref=10.0)
TIMING = SimpleNamespace(dt=0.1, horizon_s=2.0, replan_s=2.0)


def straight_reference(x0, y0, heading, speed, H=20, dt=0.1):
    """(H+1, 4) reference along a straight line at constant speed."""
    t = np.arange(H + 1) * dt
    ref = np.empty((H + 1, 4))
    ref[:, 0] = x0 + speed * t * np.cos(heading)
    ref[:, 1] = y0 + speed * t * np.sin(heading)
    ref[:, 2] = heading
    ref[:, 3] = speed
    return ref


def junction8(distances=(18.0, 30.0), lane=1.75, speed=10.0):
    """Eight vehicles, two per approach of a 4-way junction on the right-hand lane, heading straight through.

    Returns (states (8, 4), references (8, 21, 4)); the leaders start distances[0] before the centre.
    """
    refs = []
    for heading in (0.0, np.pi / 2, np.pi, -np.pi / 2):
        c, s = np.cos(heading), np.sin(heading)
        for d in distances:
            refs.append(straight_reference(-d * c + lane * s, -d * s - lane * c, heading, speed))
    refs = np.stack(refs)
    return refs[:, 0].copy(), refs


@pytest.fixture
def junction():
    return junction8


@pytest.fixture
def line():
    """straight_reference(x0, y0, heading, speed, H=20, dt=0.1) -> (H+1, 4)."""
    return straight_reference


@pytest.fixture
def vehicle():
    return VEHICLE


@pytest.fixture
def timing():
    return TIMING
