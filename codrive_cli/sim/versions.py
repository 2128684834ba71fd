"""Versions of the packages that shape an episode's results, recorded in every summary."""

from __future__ import annotations

from functools import lru_cache
from importlib import metadata

TRACKED = ("codrive", "numpy", "numba", "scipy", "rerun-sdk", "litellm", "chromadb", "open_clip_torch", "carla")


@lru_cache(maxsize=1)
def package_versions() -> dict[str, str]:
    found = {}
    for name in TRACKED:
        try:
            found[name.replace("-", "_")] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name.replace("-", "_")] = "absent"
    return found
