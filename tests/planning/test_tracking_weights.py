"""The city scenarios' tracking weights (scenarios/city/*.yaml: Q, R) against the paper's, in closed loop.

With the authors' weights (Q = 1, 1, 0, 0.1 on x, y, theta, v; R = 10, 0.1 on steering, acceleration) a car at
rest barely steers within a 2-s plan (steering is dear, and at low speed it moves the car little), then catches
up with its reference at full lock and speed: on city-1000 taxis hopping 18 m along the kerb ended pointing off
the road, and 15-16 an hour stood off their routes for good. The city weights track heading (20) and speed (2)
too, and keep the paper's steering price: making steering cheaper instead (R = 1) turned cars onto the kerb hop
as well, but at 10 m/s answered half a metre of lateral error with twice the paper's steering, and on city-1000
4 % more of the samples above 7 m/s were at full lock. Here one vehicle drives routes of those episodes through the
planner it would get, the references and the exact bicycle: an 18 m kerb hop from a crooked standstill, a tight
right turn entered at 10 m/s, and a straight road at 10 m/s from 0.5 m beside it.
"""

from pathlib import Path

import numpy as np
import pytest

from codrive_cli.config import load_scenario
from codrive_cli.core.bicycle import step_fleet
from codrive_cli.planning import make_planner
from codrive_cli.planning.base import PlanningProblem
from codrive_cli.sim.reference import sample_reference, speed_caps

CITY = Path(__file__).resolve().parents[2] / "scenarios" / "city" / "city-1000.yaml"


def _resampled(xy):
    """(M, 2) polyline -> points every metre, their unwrapped headings and arc lengths."""
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    s = np.r_[np.arange(0.0, d[-1], 1.0), d[-1]]
    xy = np.column_stack((np.interp(s, d, xy[:, 0]), np.interp(s, d, xy[:, 1])))
    g = np.gradient(xy, axis=0)
    return xy, np.unwrap(np.arctan2(g[:, 1], g[:, 0])), s


def kerb_hop():
    """From the kerb into the lane and back to the kerb 18 m on (city-1000, seed 1, 576 s), from rest 23 deg off."""
    x = np.arange(0.0, 19.0)
    y = [0.0, 0.1, 0.5, 1.0, 1.6, 2.2, 2.8, 3.3, 3.6, 3.7, 3.6, 3.4, 3.0, 2.5, 2.0, 1.5, 1.1, 0.8, 0.7]
    return np.column_stack((x, y)), np.array([0.3, 0.0, -0.3, 0.0])


def right_turn():
    """60 m straight at 10 m/s, a quarter circle of 9.7 m to the right, 50 m on."""
    a = np.linspace(0.0, np.pi / 2, 40)
    straight = np.column_stack((np.zeros(60), np.linspace(60.0, 0.5, 60)))
    arc = np.column_stack((-9.7 + 9.7 * np.cos(a), -9.7 * np.sin(a)))
    out = np.column_stack((np.linspace(-9.7, -60.0, 50), np.full(50, -9.7)))
    return np.vstack((straight, arc[1:], out[1:])), np.array([0.0, 60.0, -np.pi / 2, 10.0])


def closed_loop(route, start, options, scenario, seconds=14.0):
    """Worst distance [m] from the route, worst speed above its cap [m/s] and largest |steering| [rad] above
    7 m/s over the drive."""
    vehicle, timing = scenario.vehicle, scenario.timing
    xy, heading, s = _resampled(route)
    cap = speed_caps(s, heading, vehicle.v_ref, vehicle.lateral_accel_max, vehicle.decel_comfort,
                     np.full(len(s), np.inf))
    planner = make_planner("admm", options, vehicle, timing)
    dt, H = timing.dt, timing.horizon_steps
    every = int(round(timing.replan_s / dt))
    state, off, over, steer = start.astype(float), 0.0, 0.0, 0.0
    for k in range(int(seconds / dt)):
        i = int(np.argmin(np.hypot(*(xy - state[:2]).T)))
        off = max(off, float(np.hypot(*(xy[i] - state[:2]))))
        over = max(over, state[3] - cap[i])
        if k % every == 0:
            ref = sample_reference(xy, heading, s, cap, float(s[i]), float(state[3]), H, dt,
                                   0.7 * vehicle.accel_max, float(state[2]))
            plan = planner.plan(PlanningProblem(states=state[None].copy(), references=ref[None],
                                                vehicle_ids=np.array([0]), dt=dt, t=k * dt))
            j0 = k
        j = min(k - j0, plan.controls.shape[1] - 1)
        error = state - plan.states[0, j]
        error[2] = (error[2] + np.pi) % (2 * np.pi) - np.pi
        u = plan.controls[0, j] + plan.gains[0, j] @ error
        u = np.clip(u, [-vehicle.steer_max, vehicle.accel_min], [vehicle.steer_max, vehicle.accel_max])
        if state[3] > 7.0:
            steer = max(steer, abs(float(u[0])))
        state = step_fleet(state[None], u[None], dt, vehicle.wheelbase)[0]
    return off, over, steer


@pytest.fixture(scope="module")
def city():
    return load_scenario(CITY, [])


def test_the_city_weights_keep_a_kerb_hop_and_a_fast_turn_on_their_paths_where_the_papers_do_not(city):
    paper = {k: v for k, v in city.planner.options.items() if k != "tracking"}
    ours = dict(city.planner.options)
    for route, start in (kerb_hop(), right_turn()):
        off_city, over_city, _ = closed_loop(route, start, ours, city)
        off_paper, over_paper, _ = closed_loop(route, start, paper, city)
        assert off_city < 0.6 * off_paper and over_city < 0.6 * over_paper
    off, over, _ = closed_loop(*kerb_hop(), ours, city)
    assert off < 1.7 and over < 1.0          # within the lane's slack of the hop, near its curve speeds
    off, over, _ = closed_loop(*right_turn(), ours, city)
    assert off < 0.7 and over < 0.6


def test_the_city_weights_steer_no_harder_than_the_papers_at_speed(city):
    straight = np.column_stack((np.linspace(0.0, 200.0, 201), np.zeros(201)))
    beside = np.array([0.0, 0.5, 0.0, 10.0])
    paper = {k: v for k, v in city.planner.options.items() if k != "tracking"}
    *_, steer_city = closed_loop(straight, beside, dict(city.planner.options), city, seconds=6.0)
    *_, steer_paper = closed_loop(straight, beside, paper, city, seconds=6.0)
    cheap_steering = {**dict(city.planner.options), "tracking": {**city.planner.options["tracking"], "R": (1.0, 0.1)}}
    *_, steer_cheap = closed_loop(straight, beside, cheap_steering, city, seconds=6.0)
    assert steer_city <= steer_paper + 1e-3 and steer_paper < 0.7 * steer_cheap
