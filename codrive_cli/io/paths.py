"""Checks of the paths a command will write to, made while its options are parsed: before any work.

`output_folder` and `output_file` are Typer callbacks: a path that cannot be written as asked (an output folder
that is a file, a file whose folder is a file) stops the command with Typer's usage error, which names the
option, and exit code 2. `folder_problem` is the check itself, for paths that come from a file (a scenario's
output.dir, a sweep's out).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def _file_above(path: Path) -> Path | None:
    """The nearest existing ancestor of `path` that is not a folder (None when they all are)."""
    for parent in path.absolute().parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def folder_problem(path: Path) -> str | None:
    """Why `path` cannot be (or become) a folder to write into; None when it can."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        return f"cannot write into {path}: it is a file, not a folder"
    blocking = _file_above(path)
    return None if blocking is None else f"cannot create {path}: {blocking} is a file, not a folder"


def file_problem(path: Path) -> str | None:
    """Why a file cannot be written at `path`; None when it can."""
    path = Path(path)
    if path.is_dir():
        return f"cannot write {path}: it is a folder, not a file"
    blocking = _file_above(path)
    return None if blocking is None else f"cannot write {path}: {blocking} is a file, not a folder"


def output_folder(value: Optional[Path]) -> Optional[Path]:
    """Typer callback of an output-folder option or argument."""
    problem = None if value is None else folder_problem(value)
    if problem:
        raise typer.BadParameter(problem)
    return value


def output_file(value: Optional[Path]) -> Optional[Path]:
    """Typer callback of an output-file option or argument."""
    problem = None if value is None else file_problem(value)
    if problem:
        raise typer.BadParameter(problem)
    return value
