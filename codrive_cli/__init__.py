"""CoDrive: closed-loop autonomous mobility-on-demand experiments (CoDriveVLM, Liu et al. 2025)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__version__ = "0.1.0"


def _default_numba_cache() -> None:
    """Cache jitted kernels in a writable folder keyed by this package's source.

    numba's own cache only checks the file that defines a kernel, so a kernel that inlines one from another module
    would keep stale machine code after an edit; keying the folder by every source file rules that out.
    NUMBA_CACHE_DIR set by the user wins.
    """
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    digest = hashlib.sha1()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "codrive" / "numba"
    os.environ["NUMBA_CACHE_DIR"] = str(root / digest.hexdigest()[:16])


_default_numba_cache()
