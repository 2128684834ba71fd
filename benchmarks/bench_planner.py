"""Planning time per cycle of the cooperative planner in a dense grid, against centralized IPOPT and the predecessor.

Scene: R east-west and R south-north roads 50 m apart; on each road k vehicles 50 m apart drive straight at
v_ref = 10 m/s, placed so that an eastbound and a northbound vehicle reach every junction together (the layout of
scenarios/safety/grid50.yaml). Closed loop with T_e = T_p = 2 s: each cycle plans from the previous plan's end
state, so later cycles contain the braking and yielding that the conflicts cause. Columns: planning wall time per
cycle (median, p95) of `admm` (rule subgraphs, numba threads on all cores), of `centralized` (CasADi + IPOPT on the
same subgraphs, N <= 32), the predecessor's per-solve figures (Liu et al., T-IV 2024, Table V, 30 steps), the
largest subgraph, the worst collision-row value of the executed plans (>= 0: clear) and the peak resident memory.

    python benchmarks/bench_planner.py            (about 2-3 minutes on 2 cores)
"""

from __future__ import annotations

import os
import resource
import time
from types import SimpleNamespace

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))

import numpy as np  # noqa: E402

from codrive_cli.planning import PlanningProblem, make_planner  # noqa: E402
from codrive_cli.planning.collision import make_geometry, pair_values  # noqa: E402

VEHICLE = SimpleNamespace(wheelbase=2.8, length=4.7, width=1.8, steer_max=0.6, accel_min=-5.0, accel_max=3.0,
                          v_ref=10.0)
TIMING = SimpleNamespace(dt=0.1, horizon_s=2.0, replan_s=2.0)
H, DT, SPACING, LANE = 20, 0.1, 50.0, 1.75
PREDECESSOR = {8: 0.197, 16: 0.792, 32: 2.522}
SIZES = (8, 16, 32, 64, 128, 256, 512, 1000)


def grid_layout(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 4) start states and (n, 2) unit road directions of the dense grid with n = 2 R k vehicles."""
    roads = max(2, int(round(np.sqrt(n / 2.0 / 2.5))))  # about 2.5 vehicles per road and direction per road
    per_road = int(np.ceil(n / (2 * roads)))
    states, dirs = [], []
    for r in range(roads):
        for c in range(per_road):
            s0 = c * SPACING - 25.0 - SPACING
            states.append([s0, r * SPACING - LANE, 0.0, 10.0])      # eastbound on y = r S
            dirs.append([1.0, 0.0])
            states.append([r * SPACING + LANE, s0, np.pi / 2, 10.0])  # northbound on x = r S
            dirs.append([0.0, 1.0])
    return np.array(states[:n]), np.array(dirs[:n])


def references(states: np.ndarray, dirs: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Straight references from each vehicle's projection on its road, speeding up at 2.1 m/s^2 to 10 m/s."""
    n = len(states)
    along = ((states[:, :2] - anchors) * dirs).sum(axis=1)
    refs = np.empty((n, H + 1, 4))
    speed = np.clip(states[:, 3], 0.0, 10.0)
    pos = along.copy()
    for k in range(H + 1):
        if k:
            speed = np.minimum(speed + 2.1 * DT, 10.0)
            pos = pos + speed * DT
        refs[:, k, :2] = anchors + pos[:, None] * dirs
        refs[:, k, 2] = np.arctan2(dirs[:, 1], dirs[:, 0])
        refs[:, k, 3] = speed
    return refs


def closed_loop(planner, n: int, cycles: int) -> tuple[list[float], int, float]:
    """Per-cycle plan times [s], the largest subgraph and the worst row value [m] of the executed plans."""
    states, dirs = grid_layout(n)
    anchors = states[:, :2].copy()
    geom = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.0)  # margin 0: actual clearance of the model
    times, largest, worst = [], 0, np.inf
    for _ in range(cycles):
        problem = PlanningProblem(states, references(states, dirs, anchors), np.arange(n), DT)
        t0 = time.perf_counter()
        plan = planner.plan(problem)
        times.append(time.perf_counter() - t0)
        largest = max(largest, max(len(g) for g in plan.groups))
        for group in plan.groups:
            for a in range(len(group)):
                for b in range(a + 1, len(group)):
                    worst = min(worst, pair_values(plan.states[group[a]], plan.states[group[b]], geom)[0])
        states = plan.states[:, -1].copy()
    return times, largest, worst


def main() -> None:
    admm = make_planner("admm", {}, VEHICLE, TIMING)
    closed_loop(admm, 8, 2)  # compile (or load the cache) outside the timings
    ipopt = make_planner("centralized", {}, VEHICLE, TIMING)
    print(f"{'N':>5} {'admm med ms':>12} {'admm p95 ms':>12} {'IPOPT med s':>12} {'predecessor s':>14} "
          f"{'x pred.':>8} {'x IPOPT':>8} {'max group':>9} {'min row m':>10} {'peak RSS MB':>12}")
    for n in SIZES:
        times, largest, worst = closed_loop(admm, n, cycles=8 if n <= 256 else 4)
        med, p95 = np.median(times), np.quantile(times, 0.95)
        ip = "-"
        ratio_ip = "-"
        if n <= 32:
            ip_times, _, _ = closed_loop(ipopt, n, cycles=2)
            ip = f"{np.median(ip_times):.2f}"
            ratio_ip = f"{np.median(ip_times) / med:.0f}"
        pred = PREDECESSOR.get(n)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{n:>5} {1e3 * med:>12.1f} {1e3 * p95:>12.1f} {ip:>12} {pred if pred else '-':>14} "
              f"{(f'{pred / med:.0f}' if pred else '-'):>8} {ratio_ip:>8} {largest:>9} {worst:>10.2f} {rss:>12.0f}",
              flush=True)
    print("targets on 2 cores: 32 vehicles <= 25 ms per cycle; 1000 vehicles <= 1 s per 2-s cycle")


if __name__ == "__main__":
    main()
