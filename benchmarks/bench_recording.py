"""Recording overhead: the paper's 20 x 40 episode with and without the rerun recording (target: <= +20 %).

Run: make bench (or python benchmarks/bench_recording.py [scenario.yaml] [repeats]). After a warm-up of both
modes (numba compilation, lazy imports), the two modes alternate `repeats` times in this process, each a whole
`run_episode` (parquet files and summary included); the table gives the minimum and the median of each (the
minimum is the least disturbed by other load on the machine), their ratios, and the time spent inside the
recorder's own methods, measured directly (a timing wrapper around each call: it adds well under 1 ms an
episode, to both columns). Importing rerun-sdk is paid once per process that records, so it is measured apart,
in fresh interpreters, and shown as the ratio of a process that records a single episode (`codrive run`).
"""

from __future__ import annotations

import statistics
import subprocess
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
        for name in ("start", "log_step", "log_route", "log_plan", "log_dialogue", "log_event", "close"):
            setattr(self, name, self._timed(getattr(self.inner, name)))   # bound once: a few hundred ns a call

    def _timed(self, method):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        return timed


def import_seconds(tries: int = 3) -> float:
    """Importing the recorder (rerun-sdk and its dependencies) in a fresh interpreter that already holds the
    episode's own imports; the minimum of `tries`."""
    code = ("import time, codrive_cli.sim.episode; start = time.perf_counter(); "
            "import codrive_cli.recording.rerun_recorder; print(time.perf_counter() - start)")
    return min(float(subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                                    check=True).stdout) for _ in range(tries))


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
    imports = import_seconds()
    rows = [
        ["no recording", f"{base_min:.3f}", f"{base_med:.3f}", "1.00", "1.00", "-"],
        ["rerun recording", f"{rec_min:.3f}", f"{rec_med:.3f}", f"{rec_min / base_min:.2f}",
         f"{rec_med / base_med:.2f}", f"{statistics.median(inside):.3f}"],
        ["  + importing rerun-sdk (once a process)", f"{rec_min + imports:.3f}", f"{rec_med + imports:.3f}",
         f"{(rec_min + imports) / base_min:.2f}", f"{(rec_med + imports) / base_med:.2f}", f"{imports:.3f}"],
    ]
    steps = scenario.timing.steps(scenario.timing.duration_s)
    print(f"\n## Recording overhead: {scenario_path.name}, {scenario.fleet.size} vehicles, {steps} steps, "
          f"{repeats} alternating runs, .rrd {size_mb:.1f} MB")
    print(tabulate(rows, headers=["mode", "min [s]", "median [s]", "ratio (min)", "ratio (median)",
                                  "inside recorder, median [s]"], tablefmt="github"))
    share = statistics.median(inside) / base_med
    print(f"recorder's own time / episode without recording: {share:.1%}; target: recording adds <= 20 % to an "
          f"episode (the import is paid once by a process that records, e.g. once per sweep worker)")


if __name__ == "__main__":
    main()
