"""Recording overhead: the paper's 20 x 40 episode with and without the rerun recording (target: <= +20 %).

Run: make bench (or python benchmarks/bench_recording.py [scenario.yaml] [repeats]). After a warm-up of both
modes (numba compilation, lazy imports), the two modes alternate `repeats` times; the table gives the minimum and
the median of each (the minimum is the least disturbed by other load on the machine), their ratios, and the time
spent inside the recorder's own methods, measured directly (a little high: the timing wrapper costs a few us per
call). Not included: importing rerun-sdk, about 0.3 s once per process, paid only by processes that record.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from tabulate import tabulate

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import codrive_cli.sim.episode as episode_module  # noqa: E402
from codrive_cli.config import load_scenario  # noqa: E402
from codrive_cli.recording import NullRecorder  # noqa: E402
from codrive_cli.recording.rerun_recorder import RerunRecorder  # noqa: E402


class TimedRecorder:
    """Forwards every Recorder call to a RerunRecorder and adds up the time spent in it."""

    def __init__(self):
        self.inner = RerunRecorder()
        self.seconds = 0.0

    def __getattr__(self, name):
        method = getattr(self.inner, name)

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        return timed


def main() -> None:
    scenario_path = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "scenarios" / "paper" / "20x40.yaml"
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    scenario = load_scenario(scenario_path)
    recorders: list[TimedRecorder] = []

    def make_recorder(enabled: bool):
        if not enabled:
            return NullRecorder()
        recorders.append(TimedRecorder())
        return recorders[-1]

    episode_module.make_recorder = make_recorder
    wall = {False: [], True: []}
    inside = []
    with tempfile.TemporaryDirectory() as tmp:
        for record in (False, True):   # warm-up
            episode_module.run_episode(scenario, out_dir=Path(tmp), record=record)
        for _ in range(repeats):
            for record in (False, True):
                start = time.perf_counter()
                result = episode_module.run_episode(scenario, out_dir=Path(tmp), record=record)
                wall[record].append(time.perf_counter() - start)
                if record:
                    inside.append(recorders[-1].seconds)
                    size_mb = (result.run_dir / "episode.rrd").stat().st_size / 1e6
    base_min, base_med = min(wall[False]), statistics.median(wall[False])
    rec_min, rec_med = min(wall[True]), statistics.median(wall[True])
    rows = [
        ["no recording", f"{base_min:.3f}", f"{base_med:.3f}", "1.00", "1.00", "-"],
        ["rerun recording", f"{rec_min:.3f}", f"{rec_med:.3f}", f"{rec_min / base_min:.2f}",
         f"{rec_med / base_med:.2f}", f"{statistics.median(inside):.3f}"],
    ]
    steps = scenario.timing.steps(scenario.timing.duration_s)
    print(f"\n## Recording overhead: {scenario_path.name}, {scenario.fleet.size} vehicles, {steps} steps, "
          f"{repeats} alternating runs, .rrd {size_mb:.1f} MB")
    print(tabulate(rows, headers=["mode", "min [s]", "median [s]", "ratio (min)", "ratio (median)",
                                  "inside recorder, median [s]"], tablefmt="github"))
    share = statistics.median(inside) / base_med
    print(f"recorder's own time / episode without recording: {share:.1%} (target <= 20 %)")


if __name__ == "__main__":
    main()
