"""Closed-loop speed: simulated seconds per wall second for the paper's 20 x 40 setting.

Run: make bench (or python benchmarks/bench_episode.py). Target on a 2-core machine: >= 50x real time with the
`independent` planner and `distance_first`. Each configuration runs once after a warm-up run (numba compilation).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from tabulate import tabulate

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from codrive_cli.config import load_scenario  # noqa: E402
from codrive_cli.sim.episode import run_episode  # noqa: E402

TOWN10 = REPO.parent / "shared" / "maps" / "Town10HD.xodr"


def measure(overrides: list[str], out: Path) -> dict:
    sc = load_scenario(REPO / "scenarios" / "paper" / "20x40.yaml", overrides + ["output.record=false"])
    return run_episode(sc, out_dir=out).summary


def main() -> None:
    maps = ["builtin:default"] + ([str(TOWN10)] if TOWN10.is_file() else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        measure(["timing.duration_s=4"], Path(tmp))  # warm-up: numba compilation
        for map_spec in maps:
            for planner in ("independent", "admm"):
                try:
                    s = measure([f"map={map_spec}", f"planner.name={planner}"], Path(tmp))
                except Exception as exc:  # noqa: BLE001 - a planner still missing is reported, not fatal
                    rows.append([Path(map_spec).name, planner, "-", "-", "-", f"error: {exc}"])
                    continue
                rows.append([Path(map_spec).name, planner, f"{s['wall_time_s']:.2f}", f"{s['realtime_factor']:.0f}x",
                             f"{s['plan_time_ms_median']:.2f}", s["collisions"]])
    print("\n## Closed loop: paper 20x40, distance_first, 200 s simulated")
    print(tabulate(rows, headers=["map", "planner", "wall [s]", "sim s / wall s", "plan median [ms]", "collisions"],
                   tablefmt="github"))


if __name__ == "__main__":
    main()
