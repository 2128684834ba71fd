"""`codrive memory ...`: a Typer sub-app over codrive_cli.cli.memory_ops (mounted by the main CLI)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from codrive_cli.io.paths import output_folder

memory_app = typer.Typer(help="The few-shot memory of the VLM dispatcher (a Chroma store on disk).",
                         no_args_is_help=True, add_completion=False)
_DEFAULT_PATH = Path("memory_db")
_PATH_HELP = "memory folder (Chroma store + images)"


@memory_app.command(epilog="Example: codrive memory seed scenarios/default.yaml --episodes 5 --path memory_db")
def seed(
    scenario: Path = typer.Argument(..., help="scenario YAML: map, fleet, requests, vlm and memory settings"),
    episodes: int = typer.Option(3, min=1, help="episodes dispatched by optimal (seeds seed, seed+1, ...)"),
    path: Optional[Path] = typer.Option(None, help=f"{_PATH_HELP} (default: the scenario's memory.path)",
                                        callback=output_folder),
    set_: list[str] = typer.Option([], "--set", help="override a scenario field: dotted.key=value (repeatable)"),
) -> None:
    """Build memory items from episodes dispatched by `optimal`, with annotated answers."""
    from codrive_cli.config import ScenarioError, load_scenario
    from codrive_cli.cli import memory_ops

    try:
        scenario_obj = load_scenario(scenario, set_)
    except ScenarioError as exc:
        Console(stderr=True).print(f"[bold red]error:[/] {exc}", highlight=False)
        raise typer.Exit(2)
    report = memory_ops.seed(scenario_obj, episodes, path)
    Console().print(f"added {report['added']} items from {episodes} episodes to space {report['space']!r} "
                    f"({report['items_in_space']} in total) under {report['path']}")


@memory_app.command(epilog="Example: codrive memory merge results/paper_fewshot --path memory_db")
def merge(
    results_dir: Path = typer.Argument(..., help="a results folder: runs whose <run>/memory/ holds new items"),
    path: Path = typer.Option(_DEFAULT_PATH, help=_PATH_HELP, callback=output_folder),
) -> None:
    """Fold the reflections (and stored decisions) of finished runs into the memory, in run-id order.

    Runs read a snapshot of the memory and write what they learn to their own folder; nothing reaches the shared
    memory until this command. Items merged before are skipped, so merging twice adds nothing.
    """
    from codrive_cli.cli import memory_ops

    if not Path(results_dir).is_dir():
        Console(stderr=True).print(f"[bold red]error:[/] results folder not found: {results_dir}", highlight=False)
        raise typer.Exit(2)
    report = memory_ops.merge(results_dir, path)
    Console().print(f"merged {report['added']} items from {report['runs']} runs into {report['path']} "
                    f"({report['skipped']} already there)")


@memory_app.command("list", epilog="Example: codrive memory list --kind reflection --limit 50")
def list_(
    path: Path = typer.Option(_DEFAULT_PATH, help=_PATH_HELP),
    space: Optional[str] = typer.Option(None, help="one embedding space (default: all)"),
    kind: Optional[str] = typer.Option(None, help="seed | reflection | decision"),
    limit: int = typer.Option(20, min=1),
) -> None:
    """List stored items."""
    from codrive_cli.cli import memory_ops

    table = Table("space", "id", "kind", "t [s]", "pairs", "source")
    for row in memory_ops.list_items(path, space, limit, kind):
        table.add_row(row["space"], row["id"][:12], row["kind"], f"{row['t']:.1f}", json.dumps(row["pairs"]),
                      row["source"])
    Console().print(table)


@memory_app.command(epilog="Example: codrive memory stats --path memory_db")
def stats(path: Path = typer.Option(_DEFAULT_PATH, help=_PATH_HELP)) -> None:
    """Items per embedding space and kind, images, size on disk."""
    from codrive_cli.cli import memory_ops

    report = memory_ops.stats(path)
    table = Table("space", "items", "by kind")
    for name, info in report["spaces"].items():
        table.add_row(name, str(info["items"]), ", ".join(f"{k} {v}" for k, v in info["by_kind"].items()))
    Console().print(table)
    Console().print(f"{report['images']} images, {report['disk_bytes'] / 1e6:.1f} MB under {report['path']}")


@memory_app.command(epilog="Example: codrive memory clear --path memory_db --yes")
def clear(
    path: Path = typer.Option(_DEFAULT_PATH, help=_PATH_HELP),
    space: Optional[str] = typer.Option(None, help="only this embedding space"),
    yes: bool = typer.Option(False, "--yes", help="do not ask for confirmation"),
) -> None:
    """Delete stored items and their images."""
    from codrive_cli.cli import memory_ops

    if not yes:
        typer.confirm(f"delete {'space ' + space if space else 'all items'} under {path}?", abort=True)
    Console().print(f"removed {memory_ops.clear(path, space)} items")


@memory_app.command(epilog="Example: codrive memory export exported/ --path memory_db")
def export(
    out: Path = typer.Argument(..., help="folder for items.jsonl and images/", callback=output_folder),
    path: Path = typer.Option(_DEFAULT_PATH, help=_PATH_HELP),
    space: Optional[str] = typer.Option(None, help="only this embedding space"),
) -> None:
    """Export items (JSON lines) and their images."""
    from codrive_cli.cli import memory_ops

    Console().print(f"exported {memory_ops.export(path, out, space)} items to {out}")
