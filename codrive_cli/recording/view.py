"""`codrive view RUN_DIR`: open an episode recording in the rerun viewer, or say how to where there is no display."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import typer


def find_recording(run: Path) -> Path:
    """A run folder (-> its episode.rrd) or an .rrd file itself."""
    path = Path(run)
    if path.is_dir():
        path = path / "episode.rrd"
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path} (was the run made with --no-record?)")
    return path


def rerun_executable() -> str:
    """The viewer installed beside this Python (the one matching the recording SDK), else the one on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.is_file() else (shutil.which("rerun") or "rerun")


def has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def recorded_version(rrd: Path) -> str | None:
    """The rerun-sdk version stored in the recording's properties, or None where it cannot be read."""
    try:
        from rerun.chunk import RrdReader

        for chunk in RrdReader(rrd).stream().collect().stream().to_chunks():
            if chunk.entity_path == "/__properties/codrive":
                return chunk.to_record_batch().column("rerun_sdk").to_pylist()[0][0]
    except Exception:   # an .rrd from another minor version may not be readable: the caller says so
        return None
    return None


def view_command(
    run_dir: Annotated[Path, typer.Argument(help="a run folder (results/<run>) or an .rrd file")],
) -> None:
    """Open a run's recording in the rerun viewer; without a display, print the command that would.

    Example: codrive view results/tiny-1a2b3c4d5e
    """
    try:
        rrd = find_recording(run_dir)
    except FileNotFoundError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(1) from None
    import rerun

    version = recorded_version(rrd)
    if version is None:
        typer.echo(f"note: could not read the recorded rerun version; recordings open only in a viewer of the "
                   f"same minor version (installed: {rerun.__version__})", err=True)
    elif version.split(".")[:2] != rerun.__version__.split(".")[:2]:
        typer.echo(f"note: recorded with rerun-sdk {version}, installed {rerun.__version__}; "
                   f"if the viewer refuses it: pip install rerun-sdk=={version}", err=True)
    command = [rerun_executable(), str(rrd)]
    if has_display():
        subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        typer.echo(f"opened {rrd} in the rerun viewer")
        return
    typer.echo("no display here; on a machine with one run:")
    typer.echo(f"  {' '.join(command)}")
    typer.echo("or serve it to a browser (forward port 9090):")
    typer.echo(f"  {command[0]} --web-viewer {rrd}")
