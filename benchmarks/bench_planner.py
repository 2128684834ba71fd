"""Planning time per cycle of the cooperative planner in a dense grid, against centralized IPOPT and the predecessor.

Scene: R east-west and R south-north roads 50 m apart; on each road k vehicles 50 m apart drive straight at
v_ref = 10 m/s, placed so that an eastbound and a northbound vehicle reach every junction together (the layout of
scenarios/safety/grid50.yaml). Closed loop with T_e = T_p = 2 s: each cycle plans from the previous plan's end
state, so later cycles contain the braking and yielding that the conflicts cause. Columns: planning wall time per
cycle (median, p95) of `admm` (rule subgraphs, numba threads on all cores), of `centralized` (CasADi + IPOPT on the
same subgraphs, N <= 32), the predecessor's per-solve figures (Liu et al., T-IV 2024, Table V, 30 steps), the
largest rule subgraph and interaction component, the worst collision-row value of the plans (margin 0, >= 0: the
model's shapes do not touch), and memory. Each N runs in a fresh process (numba cache warmed by the parent);
"RSS MB" is its peak resident memory above its own level after a warm-up plan (0 when the planner fits in memory
the process already had), "arrays MB" the planner's arrays from their shapes: per vehicle ~15 kB (problem, plan,
linearisation, ADMM state) plus ~12 kB per pair with collision rows (H + M = 25 blocks of 4 rows), at the
largest pair count of the run. Both grow linearly with N as long as the pairs per vehicle stay bounded.

    python benchmarks/bench_planner.py            (about 2-3 minutes on 2 cores)
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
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


def closed_loop(planner, n: int, cycles: int) -> dict:
    """Per-cycle plan times [s], the largest subgraph and component, the worst row value [m] of the plans."""
    states, dirs = grid_layout(n)
    anchors = states[:, :2].copy()
    geom = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.0)  # margin 0: actual clearance of the model
    times, largest, component, worst, pairs = [], 0, 0, np.inf, 0
    for _ in range(cycles):
        problem = PlanningProblem(states, references(states, dirs, anchors), np.arange(n), DT)
        t0 = time.perf_counter()
        plan = planner.plan(problem)
        times.append(time.perf_counter() - t0)
        largest = max(largest, max(len(g) for g in plan.groups))
        component = max(component, plan.stats.get("max_component_size", 0))
        pairs = max(pairs, plan.stats.get("pairs", 0))
        for group in plan.groups:
            for a in range(len(group)):
                for b in range(a + 1, len(group)):
                    worst = min(worst, pair_values(plan.states[group[a]], plan.states[group[b]], geom)[0])
        states = plan.states[:, -1].copy()
    return {"times": times, "group": largest, "component": component, "worst": float(worst),
            "arrays_mb": (15e3 * n + 12e3 * pairs) / 1e6}


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def one(n: int) -> dict:
    """Run size n in this (fresh) process: admm, and IPOPT for n <= 32."""
    admm = make_planner("admm", {}, VEHICLE, TIMING)
    closed_loop(admm, 8, 2)  # load the cache, size the thread pool
    base = _rss_mb()
    out = closed_loop(admm, n, cycles=8 if n <= 256 else 4)
    out["mem_mb"] = _rss_mb() - base
    if n <= 32:
        out["ipopt"] = closed_loop(make_planner("centralized", {}, VEHICLE, TIMING), n, cycles=3)["times"]
    return out


def main() -> None:
    closed_loop(make_planner("admm", {}, VEHICLE, TIMING), 8, 2)  # compile once, into the cache
    print(f"{'N':>5} {'admm med ms':>12} {'admm p95 ms':>12} {'IPOPT med s':>12} {'predecessor s':>14} "
          f"{'x pred.':>8} {'x IPOPT':>8} {'group':>6} {'comp.':>6} {'min row m':>10} {'RSS MB':>7} {'arrays MB':>9}")
    for n in SIZES:
        run = subprocess.run([sys.executable, __file__, "--one", str(n)], capture_output=True, text=True, check=True)
        r = json.loads(run.stdout.strip().splitlines()[-1])
        med, p95 = np.median(r["times"]), np.quantile(r["times"], 0.95)
        ip = np.median(r["ipopt"]) if "ipopt" in r else None
        pred = PREDECESSOR.get(n)
        print(f"{n:>5} {1e3 * med:>12.1f} {1e3 * p95:>12.1f} {(f'{ip:.2f}' if ip else '-'):>12} "
              f"{(pred or '-'):>14} {(f'{pred / med:.0f}' if pred else '-'):>8} {(f'{ip / med:.0f}' if ip else '-'):>8} "
              f"{r['group']:>6} {r['component']:>6} {r['worst']:>10.2f} {r['mem_mb']:>7.1f} {r['arrays_mb']:>9.1f}",
              flush=True)
    print("targets on 2 cores: 32 vehicles <= 25 ms per cycle; 1000 vehicles <= 1 s per 2-s cycle")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--one":
        print(json.dumps(one(int(sys.argv[2]))))
    else:
        main()
