"""Speed of two or more checkouts on one scenario, measured side by side: their episodes alternate.

On a shared machine only ratios of runs made beside each other mean anything. Each checkout gets a long-lived
worker process (its own PYTHONPATH, so its own code and numba cache) that runs one warm-up episode, then the
workers take turns, one episode each, the order rotated every round; the table gives each checkout's median
`wall_time_s` (the loop's wall time) and its ratio to the first's.

Run: python benchmarks/side_by_side.py TREE [TREE ...] [--rounds 8] [--scenario scenarios/paper/20x40.yaml]
     [--set KEY=VALUE ...]   (default: the paper's 20 x 40 on Town10HD with the `admm` planner, unrecorded;
     MAP=Town10HD names the shared map beside the checkout, as benchmarks/bench_episode.py finds it)
e.g. python benchmarks/side_by_side.py ../base . --rounds 8
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from tabulate import tabulate

# Runs inside each worker: one episode per line of stdin (JSON list of overrides), one JSON summary line out.
_WORKER = r"""
import json, sys, tempfile
from pathlib import Path
import codrive_cli
from codrive_cli.config import load_scenario
from codrive_cli.sim.episode import run_episode
repo = Path(codrive_cli.__file__).resolve().parents[1]
town10 = repo.parent / "shared" / "maps" / "Town10HD.xodr"
out = Path(tempfile.mkdtemp())
for line in sys.stdin:
    scenario, overrides = json.loads(line)
    overrides = [o.replace("map=Town10HD", f"map={town10}") for o in overrides]
    s = run_episode(load_scenario(repo / scenario, overrides), out_dir=out).summary
    print(json.dumps({k: s.get(k) for k in ("wall_time_s", "collisions", "completion_rate")}), flush=True)
"""

PAPER = ["map=Town10HD", "planner.name=admm", "output.record=false"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trees", nargs="+", help="checkouts to compare (the first is the reference)")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--scenario", default="scenarios/paper/20x40.yaml", help="relative to each checkout")
    ap.add_argument("--set", dest="overrides", action="append", default=None, help="override (repeatable)")
    args = ap.parse_args()
    overrides = PAPER if args.overrides is None else args.overrides
    env = dict(os.environ, LITELLM_LOCAL_MODEL_COST_MAP="True", RERUN_ANALYTICS="false")
    env.setdefault("NUMBA_NUM_THREADS", "1")
    trees = [str(Path(t).resolve()) for t in args.trees]
    workers = {t: subprocess.Popen([sys.executable, "-c", _WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                   text=True, cwd="/", env=dict(env, PYTHONPATH=t)) for t in trees}

    def episode(tree: str, extra: list[str]) -> dict:
        workers[tree].stdin.write(json.dumps([args.scenario, overrides + extra]) + "\n")
        workers[tree].stdin.flush()
        return json.loads(workers[tree].stdout.readline())

    for tree in trees:   # warm-up: numba's cache loaded, the map built once
        episode(tree, ["timing.duration_s=10"])
    runs: dict[str, list[dict]] = {t: [] for t in trees}
    for r in range(args.rounds):
        for tree in trees[r % len(trees):] + trees[:r % len(trees)]:
            runs[tree].append(episode(tree, []))
    reference = statistics.median(s["wall_time_s"] for s in runs[trees[0]])
    rows = []
    for tree in trees:
        walls = [s["wall_time_s"] for s in runs[tree]]
        rows.append([tree, f"{statistics.median(walls):.3f}", " ".join(f"{w:.2f}" for w in walls),
                     f"{reference / statistics.median(walls):.2f}x",
                     sorted({s["collisions"] for s in runs[tree]}), sorted({s["completion_rate"] for s in runs[tree]})])
    print(tabulate(rows, headers=["checkout", "median wall [s]", "walls [s]", "speed vs first", "collisions", "CR"],
                   tablefmt="github"))
    for proc in workers.values():
        proc.stdin.close()
        proc.wait()


if __name__ == "__main__":
    main()
