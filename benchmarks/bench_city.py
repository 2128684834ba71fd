"""City-scale closed loop: scenarios/city/city-1000.yaml at N = 100, 300 and 1,000 vehicles.

Each size runs in its own process (so peak RSS is its own) with the scenario's demand scaled to the fleet (its
trips_per_hour x N / 1,000),
and prints: simulated seconds per wall second, wall time by stage, plan time median and p95, peak RSS at 10 and
at 60 simulated minutes (and every 5 minutes, in a table of its own), .rrd MB per simulated minute, collisions and
the minimum gap. The kernels are compiled first (codrive_cli.warmup), so that no run compiles inside its
measurement.

Run: make bench, or python benchmarks/bench_city.py [--sizes 100,300,1000] [--duration 3600] [--planner admm]
     [--set KEY=VALUE ...]
Targets (issue 10, 2 cores): 1,000 vehicles >= 1x real time, 0 collisions, RSS <= 3 GB and the 60-min peak
within 10 % of the 10-min peak; 200 vehicles >= 5x.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from tabulate import tabulate

from codrive_cli.config import load_scenario
from codrive_cli.warmup import ensure_compiled

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / "scenarios" / "city" / "city-1000.yaml"
STAGES = ("dispatch", "routing", "planning", "simulation", "serving", "recording")
RSS_EVERY_S = 300   # simulated seconds between peak-RSS samples: when a late peak comes, not only that it does

# Runs inside the child process: one episode, RSS sampled when the simulated clock passes each mark.
_CHILD = r"""
import json, resource, sys
from codrive_cli.config import load_scenario
from codrive_cli.sim.episode import run_episode
args = json.loads(sys.argv[1])
sc = load_scenario(args["scenario"], args["overrides"])
marks, rss = sorted(args["marks_s"]), {}
def progress(t):
    for m in marks:
        if t >= m and m not in rss:
            rss[m] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # [MB]
result = run_episode(sc, out_dir=args["out"], progress=progress)
rrd = result.run_dir / "episode.rrd"
print(json.dumps({"summary": result.summary, "rss_mb": {str(k): v for k, v in rss.items()},
                  "rss_end_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                  "rrd_mb": rrd.stat().st_size / 1e6 if rrd.exists() else None}))
"""


def run_size(n: int, duration_s: float, planner: str, record: bool, out: Path, timeout_s: float,
             extra: list[str] = ()) -> dict:
    trips_per_hour = load_scenario(SCENARIO).requests.generated.trips_per_hour * n / 1000.0
    overrides = [f"fleet.size={n}", f"requests.generated.trips_per_hour={trips_per_hour:g}",
                 f"timing.duration_s={duration_s}", f"output.record={'true' if record else 'false'}"]
    if planner != "scenario":
        overrides.append(f"planner.name={planner}")
    overrides += list(extra)    # --set: last, so it wins
    marks = [float(m) for m in range(RSS_EVERY_S, int(duration_s) + 1, RSS_EVERY_S)]
    args = {"scenario": str(SCENARIO), "overrides": overrides, "out": str(out), "marks_s": marks}
    env = {**os.environ, "LITELLM_LOCAL_MODEL_COST_MAP": "True", "RERUN_ANALYTICS": "false"}
    try:
        done = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(args)], capture_output=True, text=True,
                              env=env, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"n": n, "error": f"> {timeout_s:.0f} s wall"}
    if done.returncode != 0:
        return {"n": n, "error": done.stderr.strip().splitlines()[-1] if done.stderr.strip() else "failed"}
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return {"n": n, **result}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100,300,1000")
    parser.add_argument("--duration", type=float, default=3600.0, help="simulated seconds per run")
    parser.add_argument("--planner", default="scenario", help="planner name, or `scenario`: the scenario's own "
                                                                 "planner and options")
    parser.add_argument("--no-record", action="store_true", help="skip the .rrd recording")
    parser.add_argument("--timeout", type=float, default=4 * 3600.0, help="wall seconds per size")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field for every size (repeatable), e.g. junctions.control=admission")
    args = parser.parse_args()
    ensure_compiled()   # compile here, not inside a measured run (where it lands on the run's time and peak RSS)
    rows, stage_rows, rss_rows, path_rows = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(s) for s in args.sizes.split(",")):
            r = run_size(n, args.duration, args.planner, not args.no_record, Path(tmp) / str(n), args.timeout,
                         args.set)
            if "error" in r:
                rows.append([n, r["error"]] + ["-"] * 8)
                continue
            s, minutes = r["summary"], r["summary"]["sim_time_s"] / 60.0
            rss10, rss60 = r["rss_mb"].get("600.0"), r["rss_mb"].get("3600.0")
            rows.append([n, f"{s['realtime_factor']:.2f}x", f"{s['plan_time_ms_median']:.0f}",
                         f"{s['plan_time_ms_p95']:.0f}", f"{rss10:.0f}" if rss10 else "-",
                         f"{rss60:.0f}" if rss60 else f"({r['rss_end_mb']:.0f} at end)",
                         f"{r['rrd_mb'] / minutes:.1f}" if r["rrd_mb"] else "-", s["collisions"],
                         f"{s['min_gap']:.2f}" if s["min_gap"] is not None else "-",
                         f"{s['completion_rate']:.0%}"])
            rss_rows.append([n] + [f"{v:.0f}" for _, v in sorted((float(k), v) for k, v in r["rss_mb"].items())])
            if "plan_cooperative_vehicle_cycles" in s:
                path_rows.append(planning_paths(n, s))
            wall = sum(s[f"wall_{k}_s"] for k in STAGES)
            stage_rows.append([n] + [f"{100 * s[f'wall_{k}_s'] / wall:.0f} %" for k in STAGES])
    print(f"\ncity closed loop ({args.planner}, {args.duration:.0f} s simulated, scenarios/city/city-1000.yaml "
          f"scaled to N{''.join(', ' + s for s in args.set)})")
    print(tabulate(rows, headers=["N", "sim/wall", "plan p50 [ms]", "plan p95 [ms]", "RSS@10min [MB]",
                                  "RSS@60min [MB]", ".rrd MB/sim-min", "collisions", "min gap [m]", "CR"]))
    print("\nwall time by stage")
    print(tabulate(stage_rows, headers=["N", *STAGES]))
    if path_rows:
        print("\nwhere the planning time goes: vehicle-cycles by path (share), and the cost model's constants: the "
              "iLQR warm start per tracked vehicle-cycle, the cooperative solve per ADMM iteration of one moving "
              "member, the rest of the planner (pairs, holds, grouping, the safety net) per vehicle-cycle")
        print(tabulate(path_rows, headers=["N", "cycles", "parked", "fixed (held, creep, back)", "free (iLQR only)",
                                           "cooperative", "ADMM its x members / cycle", "iLQR [us/veh]",
                                           "ADMM [us/veh-it]", "rest [us/veh]", "iLQR / ADMM / rest [s]"]))
    print(f"\npeak RSS [MB] by simulated minute (every {RSS_EVERY_S // 60} min)")
    width = max((len(r) - 1 for r in rss_rows), default=0)
    print(tabulate(rss_rows, headers=["N", *(f"{(k + 1) * RSS_EVERY_S // 60}" for k in range(width))]))


def planning_paths(n: int, s: dict) -> list:
    """One row of the planning-path table from a summary (planning/cooperative.py's per-cycle path statistics)."""
    parked, fixed = s["plan_parked_vehicle_cycles"], s["plan_fixed_vehicle_cycles"]
    free, coop = s["plan_free_vehicle_cycles"], s["plan_cooperative_vehicle_cycles"]
    total = fixed + free + coop
    cycles = total / n
    tracking, admm = s["wall_plan_tracking_s"], s["wall_plan_admm_s"]
    rest = s["wall_plan_prepare_s"] - tracking + s["wall_plan_net_s"]
    work = s["plan_admm_vehicle_iterations"]
    return [n, f"{cycles:.0f}", f"{parked / total:.0%}", f"{(fixed - parked) / total:.0%}", f"{free / total:.0%}",
            f"{coop / total:.0%}", f"{work / cycles:.0f}", f"{1e6 * tracking / max(total - parked, 1):.1f}",
            f"{1e6 * admm / work:.2f}" if work else "-", f"{1e6 * rest / total:.1f}", f"{tracking:.1f} / {admm:.1f} / {rest:.1f}"]


if __name__ == "__main__":
    main()
