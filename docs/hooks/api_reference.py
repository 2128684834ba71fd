"""MkDocs hook: one API reference page per top-level subpackage of codrive_cli, found when the site is built.

The pages are generated (never checked in), so the reference follows the package list as it changes. Each page is a
mkdocstrings `::: codrive_cli.<package>` block; griffe reads the source statically, so nothing is imported.
"""

from __future__ import annotations

import logging
from pathlib import Path

from mkdocs.structure.files import File

PACKAGE = Path(__file__).resolve().parents[2] / "codrive_cli"
API_DIR = "api"
NAV_TITLE = "API reference"


def _packages() -> list[str]:
    return sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())


def _page(name: str) -> str:
    return f"# `codrive_cli.{name}`\n\n::: codrive_cli.{name}\n    options:\n      show_root_heading: false\n"


def _fill(nav: list) -> bool:
    """Put the generated pages under the nav entry titled NAV_TITLE (wherever it is nested)."""
    for entry in nav:
        if not isinstance(entry, dict):
            continue
        for title, value in entry.items():
            if title == NAV_TITLE:
                entry[title] = [{"Overview": f"{API_DIR}/index.md"}] + \
                    [{name: f"{API_DIR}/{name}.md"} for name in _packages()]
                return True
            if isinstance(value, list) and _fill(value):
                return True
    return False


class _ProseBrackets(logging.Filter):
    """Docstrings are prose with units in brackets: `seconds[k] [s]` reads to Markdown as a reference link [k][s].
    Such unresolved "cross-references" on the generated API pages are not links anyone wrote; elsewhere they stay
    warnings (and fail the strict build)."""

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        return not (f" {API_DIR}/" in message and "Could not find cross-reference target" in message)


def on_config(config):
    logging.getLogger("mkdocs.plugins.mkdocs_autorefs._internal.plugin").addFilter(_ProseBrackets())
    _fill(config["nav"])
    return config


def on_files(files, config):
    index = ["# API reference", "",
             "Generated from the docstrings, one page per subpackage of `codrive_cli`:", ""]
    index += [f"- [`codrive_cli.{name}`]({name}.md)" for name in _packages()]
    files.append(File.generated(config, f"{API_DIR}/index.md", content="\n".join(index) + "\n"))
    for name in _packages():
        files.append(File.generated(config, f"{API_DIR}/{name}.md", content=_page(name)))
    return files
