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


CALL = ("import numpy as np; from codrive_cli.core.bicycle import step_fleet, _step_fleet; "
        "from codrive_cli.core import jit; ")


def test_the_next_process_loads_what_a_run_called_before_calling_it(tmp_path):
    cache = tmp_path / "cache"
    _python(CALL + "step_fleet(np.zeros((2, 4)), np.zeros((2, 2)), 0.1, 2.5); jit.record_kernels('p')", cache)
    manifest = json.loads((cache / "kernels" / "p.json").read_text())
    assert STEP in manifest and len(manifest[STEP]) == 1
    # a fresh process: nothing loaded until load_kernels, then the recorded overload, before any call
    out = _python(CALL + "before = len(_step_fleet.overloads); n = jit.load_kernels('p'); "
                         "print(before, n, len(_step_fleet.overloads), jit.load_kernels('p'), jit.load_kernels('q'))",
                  cache)
    before, loaded, after, again, other = map(int, out.split())
    assert before == 0 and loaded >= 1 and after == 1
    assert again == 0 and other == 0   # loaded once; a kind of run without a manifest loads nothing


def test_a_stale_cache_leaves_the_kernel_to_its_first_call(tmp_path):
    cache = tmp_path / "cache"
    _python(CALL + "step_fleet(np.zeros((2, 4)), np.zeros((2, 2)), 0.1, 2.5); jit.record_kernels('p')", cache)
    for entry in cache.rglob("*.nbi"):   # numba's index files: the cached code is gone
        entry.unlink()
    out = _python(CALL + "n = jit.load_kernels('p'); "
                         "s = step_fleet(np.zeros((1, 4)), np.array([[0.0, 1.0]]), 0.1, 2.5); "
                         "print(n, len(_step_fleet.overloads), s[0, 3])", cache)
    loaded, overloads, speed = out.split()
    assert int(loaded) == 0 and int(overloads) == 1 and abs(float(speed) - 0.1) < 1e-12   # compiled on the call, and right


def test_an_episode_leaves_the_manifest_of_its_kind(tmp_path):
    from codrive_cli.config import validate
    from codrive_cli.recording import make_recorder
    from codrive_cli.sim.episode import Episode, prepare_run_dir
    from support import tiny_scenario

    sc = validate(tiny_scenario())
    episode = Episode(sc, prepare_run_dir(sc, tmp_path), make_recorder(False))
    manifest = Path(os.environ["NUMBA_CACHE_DIR"]) / "kernels" / f"{episode.kernel_profile}.json"
    manifest.unlink(missing_ok=True)
    episode.run()
    kernels = json.loads(manifest.read_text())
    assert STEP in kernels and "codrive_cli.planning.admm.ilqr.ilqr_serial" in kernels
    # another planner is another kind of run
    other = validate(tiny_scenario(planner={"name": "admm"}))
    assert Episode(other, prepare_run_dir(other, tmp_path), make_recorder(False)).kernel_profile \
        != episode.kernel_profile
