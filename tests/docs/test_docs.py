"""The documentation: the site builds strictly, and the README stays a short description of the present."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys

import pytest

from support import REPO

README = REPO / "README.md"
HEX_TOKEN = re.compile(r"\b[0-9a-f]{7,40}\b")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _commit_like(token: str) -> bool:
    """A hex token with both digits and letters reads as an abbreviated commit hash (plain numbers do not)."""
    return any(c.isdigit() for c in token) and any(c.isalpha() for c in token)


@pytest.mark.slow
@pytest.mark.skipif(any(importlib.util.find_spec(m) is None for m in ("mkdocs", "material", "mkdocstrings")),
                    reason="the docs extra (mkdocs-material, mkdocstrings) is not installed")
def test_site_builds_strictly(tmp_path):
    """`mkdocs build --strict` (what `make docs` runs): any broken link, missing page or docstring the API
    reference cannot read fails the build."""
    site = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                          cwd=REPO, capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stdout + done.stderr
    for page in ("index.html", "planner/index.html", "architecture/index.html", "results/index.html",
                 "reference/scenario/index.html", "notes/index.html", "api/planning/index.html"):
        assert (site / page).is_file(), page


def test_readme_is_short_and_names_no_commit():
    text = README.read_text()
    assert len(text.splitlines()) <= 350
    hashes = [t for t in HEX_TOKEN.findall(text) if _commit_like(t)]
    assert not hashes, f"README names commits: {hashes}"


def test_readme_links_resolve():
    """Every relative link of the README names a file or folder of the repository."""
    targets = [t.split("#")[0] for t in LINK.findall(README.read_text()) if "://" not in t and not t.startswith("#")]
    assert targets
    missing = [t for t in targets if not (REPO / t).exists()]
    assert not missing, missing


def test_commit_like_tokens():
    assert _commit_like("3e98d01") and not _commit_like("2026121") and not _commit_like("deadbee")
