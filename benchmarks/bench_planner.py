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

Dense queues (`queue` column set): the same grid where the first vehicle of every road stands parked 20 m
before a junction, so everything behind it runs into a standing queue over the cycles, the traffic in which the
planner used to hit every iteration cap (it now holds standing blocked vehicles as obstacles).

Quality (second table): ADMM's cost against the centralized IPOPT optimum of the nonlinear OCP on components
sampled from real episodes (Town10HD, 100 vehicles, the issue's dense setting): the components `admm` itself
solves in those cycles (AdmmPlanner.prepare), with 2-8 moving vehicles plus their obstacle copies, each solved by
both from the same warm start. "gap %" is (admm - ipopt) / ipopt of the tracking cost over the moving members;
the min-row columns are the worst collision-row value (margin 0) of each solution.

    python benchmarks/bench_planner.py            (about 5 minutes on 2 cores)
    python benchmarks/bench_planner.py --quality  (the quality table only; --no-quality: the grid table only)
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
from codrive_cli.planning.admm.collision import make_geometry  # noqa: E402
from codrive_cli.planning.traffic.safety import candidate_pairs, close_mask, pair_min_rows  # noqa: E402

VEHICLE = SimpleNamespace(wheelbase=2.8, length=4.7, width=1.8, steer_max=0.6, accel_min=-5.0, accel_max=3.0,
                          v_ref=10.0)
TIMING = SimpleNamespace(dt=0.1, horizon_s=2.0, replan_s=2.0)
H, DT, SPACING, LANE = 20, 0.1, 50.0, 1.75
PREDECESSOR = {8: 0.197, 16: 0.792, 32: 2.522}
SIZES = (8, 16, 32, 64, 128, 256, 512, 1000)


def queue_layout(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """grid_layout with the leading vehicle of every road and direction parked 20 m before a junction.

    Returns states (n, 4), directions (n, 2) and parked (n,) bool."""
    states, dirs = grid_layout(n)
    along = (states[:, :2] * dirs).sum(axis=1)
    road = np.round((states[:, :2] * dirs[:, ::-1]).sum(axis=1), 3)
    parked = np.zeros(n, dtype=bool)
    for key in set(zip(road.tolist(), dirs[:, 0].tolist())):
        members = np.flatnonzero((road == key[0]) & (dirs[:, 0] == key[1]))
        lead = members[np.argmax(along[members])]
        parked[lead] = True
        states[lead, :2] += dirs[lead] * (np.ceil(along[lead] / SPACING) * SPACING - 20.0 - along[lead])
        states[lead, 3] = 0.0
    return states, dirs, parked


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


def closed_loop(planner, n: int, cycles: int, queue: bool = False) -> dict:
    """Per-cycle plan times [s], the largest subgraph and component, the worst row value [m] of the plans."""
    if queue:
        states, dirs, parked = queue_layout(n)
    else:
        (states, dirs), parked = grid_layout(n), np.zeros(n, dtype=bool)
    anchors = states[:, :2].copy()
    geom = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.0)  # margin 0: actual clearance of the model
    times, largest, component, worst, pairs, fallbacks = [], 0, 0, np.inf, 0, 0
    for _ in range(cycles):
        refs = references(states, dirs, anchors)
        refs[parked] = states[parked, None]  # parked: the reference holds position at rest
        refs[parked, :, 3] = 0.0
        problem = PlanningProblem(states, refs, np.arange(n), DT)
        t0 = time.perf_counter()
        plan = planner.plan(problem)
        times.append(time.perf_counter() - t0)
        largest = max(largest, max(len(g) for g in plan.groups))
        component = max(component, plan.stats.get("max_component_size", 0))
        pairs = max(pairs, plan.stats.get("pairs", 0))
        close = candidate_pairs(plan.states, 15.0)
        close = close[close_mask(plan.states, close, 15.0)]
        worst = min(worst, float(pair_min_rows(plan.states, close, geom).min(initial=np.inf)))  # every pair, any group
        fallbacks += len(plan.traffic.safety_fallbacks)
        states = plan.states[:, -1].copy()
    return {"times": times, "group": largest, "component": component, "worst": float(worst),
            "arrays_mb": (15e3 * n + 12e3 * pairs) / 1e6, "fallbacks": fallbacks}


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def one(n: int) -> dict:
    """Run size n in this (fresh) process: admm, and IPOPT for n <= 32."""
    admm = make_planner("admm", {}, VEHICLE, TIMING)
    closed_loop(admm, 8, 2)  # load the cache, size the thread pool
    base = _rss_mb()
    out = closed_loop(admm, n, cycles=8 if n <= 256 else 4)
    out["mem_mb"] = _rss_mb() - base
    out["queue"] = closed_loop(admm, n, cycles=8 if n <= 256 else 4, queue=True)
    if n <= 32:
        out["ipopt"] = closed_loop(make_planner("centralized", {}, VEHICLE, TIMING), n, cycles=3)["times"]
    return out


def main() -> None:
    closed_loop(make_planner("admm", {}, VEHICLE, TIMING), 8, 2)  # compile once, into the cache
    print(f"{'N':>5} {'admm med ms':>12} {'admm p95 ms':>12} {'IPOPT med s':>12} {'predecessor s':>14} "
          f"{'x pred.':>8} {'x IPOPT':>8} {'group':>6} {'comp.':>6} {'min row m':>10} {'RSS MB':>7} {'arrays MB':>9}"
          f" | {'queue med ms':>12} {'queue p95 ms':>12} {'comp.':>6} {'min row m':>10} {'fallbacks':>9}")
    for n in SIZES:
        run = subprocess.run([sys.executable, __file__, "--one", str(n)], capture_output=True, text=True, check=True)
        r = json.loads(run.stdout.strip().splitlines()[-1])
        q = r["queue"]
        med, p95 = np.median(r["times"]), np.quantile(r["times"], 0.95)
        ip = np.median(r["ipopt"]) if "ipopt" in r else None
        pred = PREDECESSOR.get(n)
        print(f"{n:>5} {1e3 * med:>12.1f} {1e3 * p95:>12.1f} {(f'{ip:.2f}' if ip else '-'):>12} "
              f"{(pred or '-'):>14} {(f'{pred / med:.0f}' if pred else '-'):>8} {(f'{ip / med:.0f}' if ip else '-'):>8} "
              f"{r['group']:>6} {r['component']:>6} {r['worst']:>10.2f} {r['mem_mb']:>7.1f} {r['arrays_mb']:>9.1f}"
              f" | {1e3 * np.median(q['times']):>12.1f} {1e3 * np.quantile(q['times'], 0.95):>12.1f} "
              f"{q['component']:>6} {q['worst']:>10.2f} {q['fallbacks']:>9}", flush=True)
    print("targets on 2 cores: 32 vehicles <= 25 ms per cycle; 1000 vehicles <= 1 s per 2-s cycle")
    if "--no-quality" not in sys.argv:
        quality()


def real_problems(overrides: list[str], every: int = 3) -> list:
    """PlanningProblems of every `every`-th cycle of a real episode (paper 20x40 with `overrides`)."""
    import tempfile
    from pathlib import Path

    from codrive_cli.config import load_scenario
    from codrive_cli.planning.cooperative import AdmmPlanner
    from codrive_cli.sim.episode import run_episode

    captured, original = [], AdmmPlanner.plan

    def plan(self, problem):
        captured.append(problem)
        return original(self, problem)

    AdmmPlanner.plan = plan
    try:
        with tempfile.TemporaryDirectory() as out:
            scenario = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "20x40.yaml"
            run_episode(load_scenario(scenario, overrides), out_dir=Path(out), record=False)
    finally:
        AdmmPlanner.plan = original
    return captured[1::every]


def quality(samples: int = 16, seed: int = 0) -> None:
    """ADMM against IPOPT on components sampled from a dense Town10HD episode (module docstring)."""
    from codrive_cli.planning.centralized import solve_ocp
    from codrive_cli.planning.admm.ilqr import tracking_cost

    town = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "maps", "Town10HD.xodr")
    overrides = ["fleet.size=100", "requests.total=300", "requests.per_period=[10,20]", "timing.duration_s=60"]
    if os.path.exists(town):
        overrides.append(f"map={os.path.abspath(town)}")
    print(f"\nquality on components of a real episode ({'Town10HD' if len(overrides) > 4 else 'builtin:default'},"
          f" 100 vehicles, 60 s)")
    problems = real_problems(overrides)
    planner = make_planner("admm", {}, VEHICLE, TIMING)
    o, bnd = planner.options, planner.bounds
    Q, R = np.asarray(o.tracking.Q), np.asarray(o.tracking.R)
    candidates = []
    for p, problem in enumerate(problems):
        prep = planner.prepare(problem)
        candidates += [(p, b) for b in prep.blocks if 2 <= (~prep.held[b]).sum() <= 8 and len(b) <= 16]
    rng = np.random.default_rng(seed)
    picks = [candidates[k] for k in sorted(rng.choice(len(candidates), min(samples, len(candidates)), replace=False))]
    print(f"{'t s':>6} {'moving':>6} {'obst.':>5} {'admm cost':>10} {'ipopt cost':>10} {'gap %':>7} "
          f"{'admm ms':>8} {'ipopt s':>8} {'admm min row':>12} {'ipopt min row':>13}")
    gaps = []
    geom = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.0)
    for p, block in picks:
        problem = problems[p]
        prep = planner.prepare(problem)  # fresh warm start (solve_block works on copies of it)
        moving = ~prep.held[block]
        t0 = time.perf_counter()
        c_a, z_a, _, _ = planner.solve_block(problem, prep, block)
        t_admm = time.perf_counter() - t0
        c_i, z_i, t_ip, ok = solve_ocp(problem.states[block], prep.refs[block], prep.controls[block],
                                       prep.states[block], moving, Q, R, bnd.umin, bnd.umax, problem.dt,
                                       bnd.wheelbase, planner.geometry, pair_cutoff=o.admm.pair_cutoff, v_min=bnd.v_min,
                                       path_frame=o.tracking.path_frame)
        refs = prep.refs[block]
        cost = [sum(tracking_cost(z[m], c[m], refs[m], Q, R, o.tracking.path_frame) for m in np.flatnonzero(moving))
                for z, c in ((z_a, c_a), (z_i, c_i))]
        rows = []
        for z in (z_a, z_i):
            pairs = candidate_pairs(z, 15.0)
            pairs = pairs[close_mask(z, pairs, 15.0) & (moving[pairs[:, 0]] | moving[pairs[:, 1]])]
            rows.append(float(pair_min_rows(z, pairs, geom).min(initial=np.inf)))
        gap = 100 * (cost[0] - cost[1]) / max(cost[1], 1e-9)
        gaps.append(gap)
        print(f"{problem.t:>6.0f} {int(moving.sum()):>6} {int((~moving).sum()):>5} {cost[0]:>10.2f} {cost[1]:>10.2f} "
              f"{gap:>7.2f} {1e3 * t_admm:>8.1f} {t_ip:>8.2f}{'' if ok else '*'} {rows[0]:>12.2f} {rows[1]:>13.2f}",
              flush=True)
    if gaps:
        print(f"median gap {np.median(gaps):.2f} %, worst {max(gaps):.2f} % over {len(gaps)} components"
              " (* IPOPT stopped at its cap: its last iterate)")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--one":
        print(json.dumps(one(int(sys.argv[2]))))
    elif sys.argv[1:] == ["--quality"]:
        quality()
    else:
        main()
