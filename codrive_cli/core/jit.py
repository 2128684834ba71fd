"""The compiled kernels a run needs, loaded from numba's on-disk cache before its clock starts.

numba loads a cached kernel lazily, on its first call: for a Helsinki run of 200 taxis, 40 loads of 2-65 ms each
in the loop's first cycles (0.36 s, a tenth of its 600-s loop on the 2-core machine), on top of the LLVM start-up
of the first one (0.65 s). Loading is start-up work, like importing the map. Loading every cached kernel ahead
would load twice as many as such a run calls (the pooled dispatchers', background traffic's, ...), for 70 MB more
peak RSS and half a second more in all; so each run of a kind leaves a manifest of the kernels it called in the
cache folder (`record_kernels`: <NUMBA_CACHE_DIR>/kernels/<profile>.json, a profile naming the run's stages and
solvers; the kernels it first loaded from the cache during its loop), and the next run of that kind loads those
ahead (`load_kernels`): the same loads, before the clock. A kernel missing from the manifest, or whose cache entry
is stale, loads (or compiles) on its first call as before.

It reads numba's cache index through the dispatcher's cache object (`_cache`, private API) and its statistics:
should they change shape, the kernels load lazily again, as they would without this module.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

from codrive_cli.io.atomic import write_text

PACKAGE = "codrive_cli"


def profile_key(*parts: str) -> str:
    """A short name for a kind of run: the stages and solvers that decide which kernels it calls."""
    return hashlib.sha1("|".join(parts).encode()).hexdigest()[:16]


def load_kernels(profile: str) -> int:
    """Load the kernels the profile's manifest lists, from numba's cache; returns how many overloads it loaded."""
    path = _manifest(profile)
    try:
        wanted = json.loads(path.read_text()) if path is not None else {}
    except (OSError, ValueError):
        return 0
    return sum(_load(dispatcher, set(wanted[name])) for name, dispatcher in _dispatchers().items()
               if name in wanted)


def loaded_kernels() -> dict[str, set[str]]:
    """The overloads this process has loaded from numba's cache so far: {qualified kernel name: signatures as
    str}. (Not those it compiled: compiling a kernel compiles the kernels it calls as overloads of their own, which
    a run that loads it from the cache never loads, since its cached code holds theirs.)"""
    try:
        return {name: {str(sig) for sig, hits in dispatcher.stats.cache_hits.items() if hits}
                for name, dispatcher in _dispatchers().items()}
    except Exception:   # numba's statistics changed shape: nothing recorded, kernels load lazily as before
        return {}


def record_kernels(profile: str, since: dict[str, set[str]]) -> None:
    """Add the overloads loaded since `since` (loaded_kernels() before the run: those the run called first) to the
    profile's manifest. (Only those: a process that ran other kinds of runs before holds their kernels too.) A run
    that compiled its kernels records none: the next one, loading them, does."""
    path = _manifest(profile)
    if path is None:
        return
    try:
        known = json.loads(path.read_text())
    except (OSError, ValueError):
        known = {}
    called = {name: signatures - since.get(name, set()) for name, signatures in loaded_kernels().items()}
    merged = {**known, **{name: sorted(set(known.get(name, ())) | new) for name, new in called.items() if new}}
    if merged != known:
        try:
            write_text(path, json.dumps(merged, indent=0, sort_keys=True))
        except OSError:   # a read-only cache: the next run loads lazily
            pass


def _manifest(profile: str) -> Path | None:
    cache = os.environ.get("NUMBA_CACHE_DIR")
    return Path(cache) / "kernels" / f"{profile}.json" if cache else None


def _dispatchers() -> dict:
    """The compiled kernels of the loaded package modules, by qualified name (module.function)."""
    from numba.core.registry import CPUDispatcher

    out = {}
    for name, module in list(sys.modules.items()):
        if module is None or not (name == PACKAGE or name.startswith(PACKAGE + ".")):
            continue
        for value in list(vars(module).values()):
            if isinstance(value, CPUDispatcher):
                out[f"{value.py_func.__module__}.{value.py_func.__qualname__}"] = value
    return out


def _load(dispatcher, wanted: set[str]) -> int:
    """The dispatcher's cached overloads among `wanted` (signatures as str), for its current source, loaded:
    compile() finds each in the cache."""
    try:
        cache = dispatcher._cache
        index = cache._cache_file._load_index()   # {} when the index is missing or its source stamp is stale
        codegen = dispatcher.targetctx.codegen()
        signatures = [key[0] for key in index if str(key[0]) in wanted and cache._index_key(key[0], codegen) == key]
    except Exception:   # no cache (cache=False: a NullCache), or numba's private API changed: lazily, as before
        return 0
    fresh = [sig for sig in signatures if sig not in dispatcher.overloads]
    for sig in fresh:
        dispatcher.compile(sig)
    return len(fresh)
