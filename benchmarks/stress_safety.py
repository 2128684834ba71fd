"""Safety stress: many closed-loop episodes with the cooperative planner on several maps (issue 13).

Grid: the paper settings (scenarios/paper/*.yaml) x the rule and optimal dispatchers x seeds, on Town10HD and
Town01 (../shared/maps, when present), builtin:default and a builtin grid, `admm` planner, recording off. Per map
it prints episodes, collisions, the smallest box gap [m], the share of vehicle-steps reversing faster than
0.05 m/s (target 0: vehicle.v_min = 0), the most negative speed, and the safety-net fallbacks (vehicles braked
by the net, over all cycles). Episodes run in a process pool (`-j`, default all cores).

    python benchmarks/stress_safety.py                       (5 x 4 x 7 x 4 = 560 episodes of 120 s)
    python benchmarks/stress_safety.py --seeds 1 --duration 30 -j 2    (a quick look: 80 episodes)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = sorted((ROOT / "scenarios" / "paper").glob("*.yaml"))
DISPATCHERS = ("distance_first", "idle_first", "mixed_first", "optimal")
REVERSING = 0.05  # [m/s]


def maps() -> list[str]:
    shared = ROOT.parent / "shared" / "maps"
    found = [str(shared / f) for f in ("Town10HD.xodr", "Town01.xodr") if (shared / f).exists()]
    return found + ["builtin:default", "builtin:grid-4x4"]


def episode(job: tuple) -> dict:
    """One episode: (scenario path, map, dispatcher, seed, duration s) -> its safety figures."""
    import pandas as pd

    from codrive_cli.config import load_scenario
    from codrive_cli.sim.episode import run_episode

    path, map_, dispatcher, seed, duration = job
    overrides = [f"map={map_}", f"dispatcher.name={dispatcher}", f"seed={seed}", "planner.name=admm"]
    if duration:
        overrides.append(f"timing.duration_s={duration}")
    with tempfile.TemporaryDirectory() as out:
        result = run_episode(load_scenario(Path(path), overrides), out_dir=Path(out), record=False)
        s = result.summary
        v = pd.read_parquet(result.run_dir / "trajectories.parquet", columns=["v"])["v"].to_numpy()
    return {"map": map_, "collisions": int(s["collisions"]), "min_gap": float(s.get("min_gap", np.inf)),
            "reversing": int((v < -REVERSING).sum()), "samples": int(v.size), "v_min": float(v.min(initial=0.0)),
            "fallbacks": int(s.get("safety_fallbacks", 0)), "job": f"{Path(path).stem} {dispatcher} seed {seed}"}


def jobs(seeds: int, duration: float | None, map_list: list[str]) -> list[tuple]:
    return [(str(p), m, d, s, duration) for m in map_list for p in PAPER for d in DISPATCHERS for s in range(seeds)]


def summarise(results: list[dict]) -> list[dict]:
    rows = []
    for m in dict.fromkeys(r["map"] for r in results):
        rs = [r for r in results if r["map"] == m]
        rows.append({"map": m, "episodes": len(rs), "collisions": sum(r["collisions"] for r in rs),
                     "min_gap": min(r["min_gap"] for r in rs),
                     "reversing": sum(r["reversing"] for r in rs) / max(sum(r["samples"] for r in rs), 1),
                     "v_min": min(r["v_min"] for r in rs), "fallbacks": sum(r["fallbacks"] for r in rs)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=7)
    ap.add_argument("--duration", type=float, default=None, help="override timing.duration_s [s]")
    ap.add_argument("-j", "--jobs", type=int, default=os.cpu_count())
    args = ap.parse_args()
    todo = jobs(args.seeds, args.duration, maps())
    print(f"{len(todo)} episodes on {len(maps())} maps, {args.jobs} processes", flush=True)
    results = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for r in pool.map(episode, todo, chunksize=1):
            results.append(r)
            if r["collisions"] or r["reversing"]:
                print(f"  {Path(r['map']).name} {r['job']}: {r['collisions']} collisions, {r['reversing']} reversing "
                      f"samples", flush=True)
    print(f"{'map':<18} {'episodes':>8} {'collisions':>10} {'min gap m':>9} {'reversing %':>11} {'min v m/s':>9} "
          f"{'fallbacks':>9}")
    for row in summarise(results) + summarise([{**r, "map": "all"} for r in results]):
        print(f"{Path(row['map']).name:<18} {row['episodes']:>8} {row['collisions']:>10} {row['min_gap']:>9.2f} "
              f"{100 * row['reversing']:>11.3f} {row['v_min']:>9.2f} {row['fallbacks']:>9}")


if __name__ == "__main__":
    sys.exit(main())
