"""CoDrive: closed-loop autonomous mobility-on-demand experiments (CoDriveVLM, Liu et al. 2025).

The subpackages form layers, top to bottom. A package imports only from its own layer or below, never in a
cycle, lazy imports included (tests/test_architecture.py holds every import to this map):

    cli                           the `codrive` command and its sub-commands (memory seeding runs episodes)
    sweep, report, warmup         many episodes, resumably; reports over finished runs; compiling the kernels
    sim                           the closed-loop episode: spawn, dispatch, route, plan, step, serve, record
    recording                     the rerun recording of an episode
    config                        the scenario schema, composing the options models of the packages below
    vlm                           the VLM dispatcher and collision-risk grouping, reflection on their decisions
    memory                        the few-shot memory store
    render                        bird's-eye views of the fleet
    pooling                       pooled dispatchers (insertion, RTV) and idle rebalancing
    service                       pooled service: schedules, travel times, feasibility
    dispatch                      which free vehicle serves which waiting request
    demand, planning, metrics, energy, traffic  schedules; planners; metrics; batteries; background traffic
    roads                         road networks, routes
    osm                           OpenStreetMap import
    io, core                      atomic writes; states and constants, the bicycle, vehicle boxes, numba's kernels
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__version__ = "0.1.0"


def _default_numba_cache() -> None:
    """Cache jitted kernels in a writable folder keyed by this package's source.

    numba's own cache only checks the file that defines a kernel, so a kernel that inlines one from another module
    would keep stale machine code after an edit; keying the folder by every source file rules that out. numba keys
    its entries by the source's folder too, so a clone elsewhere must not find this one's warm-up marker.
    NUMBA_CACHE_DIR set by the user wins.
    """
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    digest = hashlib.sha1(str(Path(__file__).parent.resolve()).encode())
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "codrive" / "numba"
    os.environ["NUMBA_CACHE_DIR"] = str(root / digest.hexdigest()[:16])


_default_numba_cache()
