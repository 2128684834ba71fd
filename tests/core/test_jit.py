"""core/jit.py: a run's kernels recorded in a manifest, loaded from numba's cache by the next process of that kind."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

STEP = "codrive_cli.core.bicycle._step_fleet"


def _python(code: str, cache: Path) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "NUMBA_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


CALL = ("import numpy as np; from codrive_cli.core.bicycle import step_fleet, _step_fleet, rollout; "
        "from codrive_cli.core import jit; ")
RUN = ("rollout(np.zeros(4), np.zeros((3, 2)), 0.1, 2.5); before = jit.loaded_kernels(); "   # loaded before the run
       "step_fleet(np.zeros((2, 4)), np.zeros((2, 2)), 0.1, 2.5); jit.record_kernels('p', before); ")


def test_the_next_process_loads_what_a_run_loaded_before_calling_it(tmp_path):
    cache = tmp_path / "cache"
    manifest = cache / "kernels" / "p.json"
    _python(CALL + RUN, cache)   # compiles: it loaded nothing from the cache, so it records nothing
    assert not manifest.exists()
    _python(CALL + RUN, cache)   # loads the step from the cache on its call, rollout before the run
    assert list(json.loads(manifest.read_text())) == [STEP]   # what the run loaded, only
    # a fresh process: nothing loaded until load_kernels, then the recorded overload, before any call
    out = _python(CALL + "before = len(_step_fleet.overloads); n = jit.load_kernels('p'); "
                         "print(before, n, len(_step_fleet.overloads), jit.load_kernels('p'), jit.load_kernels('q'))",
                  cache)
    before, loaded, after, again, other = map(int, out.split())
    assert before == 0 and loaded == 1 and after == 1
    assert again == 0 and other == 0   # loaded once; a kind of run without a manifest loads nothing


def test_a_stale_cache_leaves_the_kernel_to_its_first_call(tmp_path):
    cache = tmp_path / "cache"
    _python(CALL + RUN, cache)
    _python(CALL + RUN, cache)
    for entry in cache.rglob("*.nbi"):   # numba's index files: the cached code is gone
        entry.unlink()
    out = _python(CALL + "n = jit.load_kernels('p'); "
                         "s = step_fleet(np.zeros((1, 4)), np.array([[0.0, 1.0]]), 0.1, 2.5); "
                         "print(n, len(_step_fleet.overloads), s[0, 3])", cache)
    loaded, overloads, speed = out.split()
    assert int(loaded) == 0 and int(overloads) == 1 and abs(float(speed) - 0.1) < 1e-12   # compiled on the call


def test_an_episode_leaves_the_manifest_of_its_kind(tmp_path):
    """In fresh processes on the package's cache: the kernels a tiny run loaded are its kind's manifest."""
    from codrive_cli.config import validate
    from codrive_cli.sim.episode import Episode, prepare_run_dir
    from support import tiny_scenario

    sc = validate(tiny_scenario())
    profile = Episode(sc, prepare_run_dir(sc, tmp_path / "a"), None).kernel_profile
    manifest = Path(os.environ["NUMBA_CACHE_DIR"]) / "kernels" / f"{profile}.json"
    manifest.unlink(missing_ok=True)
    code = ("import sys; sys.path.insert(0, 'tests'); from pathlib import Path; from support import tiny_scenario; "
            "from codrive_cli.config import validate; from codrive_cli.sim.episode import run_episode; "
            f"run_episode(validate(tiny_scenario()), out_dir=Path({str(tmp_path / 'b')!r}))")
    for _ in range(2):   # (the first compiles what the cache lacks; the second loads it)
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                              cwd=Path(__file__).resolve().parents[2])
        assert done.returncode == 0, done.stderr
    kernels = json.loads(manifest.read_text())
    assert "codrive_cli.planning.admm.ilqr.ilqr_serial" in kernels   # the independent planner's iLQR
    assert not any(name.startswith("codrive_cli.pooling") for name in kernels)   # no pooled dispatcher ran
    # another planner is another kind of run
    other = validate(tiny_scenario(planner={"name": "admm"}))
    assert Episode(other, prepare_run_dir(other, tmp_path / "c"), None).kernel_profile != profile


def test_the_threaded_planning_cycle_loads_every_kernel_from_the_cache():
    """A kernel numba cannot cache (a dynamic global such as numba.get_num_threads called inside) compiles again in
    every process: 20-40 s of a run's loop. The warm-up's threaded `admm` cycle (PARALLEL_FROM vehicles) calls
    the planner's kernels, parallel ones included: a second process loads every one of them from the cache."""
    code = ("from codrive_cli import warmup; from codrive_cli.core import jit; warmup._plan_in_parallel(); "
            "print(sorted(name for name, d in jit._dispatchers().items() if d._cache_misses))")
    for _ in range(2):   # (the first compiles what the cache lacks)
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
