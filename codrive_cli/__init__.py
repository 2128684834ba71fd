"""CoDrive: closed-loop autonomous mobility-on-demand experiments (CoDriveVLM, Liu et al. 2025)."""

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
