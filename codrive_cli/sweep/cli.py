"""`codrive sweep SWEEP.yaml`: run a grid of scenarios, resumably; the library does the work (runner.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from codrive_cli.config.loader import ScenarioError
from codrive_cli.io.paths import folder_problem, output_folder


def sweep_command(
    sweep_file: Path = typer.Argument(..., help="sweep YAML (base, methods, grid, seeds, set, out)"),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", help="parallel runs (local executor; default: cores)"),
    executor: str = typer.Option("local", "--executor", help="local (process pool) | ray | inline"),
    address: Optional[str] = typer.Option(None, "--address", help="Ray cluster address (default: start a local Ray)"),
    methods: Optional[str] = typer.Option(None, "--methods", help="only these methods, comma separated; a dispatcher "
                                          "name or preset (codrivevlm) not in the file is added"),
    seeds: Optional[str] = typer.Option(None, "--seeds", help="N (seeds 0..N-1) or a list: 0,7,9"),
    grid: list[str] = typer.Option([], "--grid", help="replace or add a grid axis: dotted.key=v1,v2 (repeatable)"),
    set_: list[str] = typer.Option([], "--set", help="override a field in every run: dotted.key=value (repeatable)"),
    out: Optional[Path] = typer.Option(None, "--out", help="results folder (default: the sweep's out)",
                                       callback=output_folder),
    dry_run: bool = typer.Option(False, "--dry-run", help="list the runs and their status; run nothing"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    max_cost_usd: Optional[float] = typer.Option(None, "--max-cost-usd", min=0.0, help="provider spend of the whole "
                                                 "sweep [USD] (ledger in OUT/cost_ledger.txt); past it, VLM calls "
                                                 "fall back with the reason recorded"),
) -> None:
    """Run every scenario of a sweep; finished runs are skipped, so rerunning resumes an interrupted sweep.

    Example: codrive sweep scenarios/sweeps/paper_table2.yaml --seeds 3 --methods distance_first,fcfs,optimal -j 2
    """
    from codrive_cli.sweep import SweepError, load_sweep, plan, restrict, run_sweep

    console = Console(stderr=True)
    try:
        spec = restrict(load_sweep(sweep_file), methods=methods, seeds=seeds, grid=grid, overrides=set_, out=out)
        if problem := folder_problem(spec.out):
            raise SweepError(f"{sweep_file}: out: {problem}")
        if dry_run:
            runs, status = plan(spec)
            table = Table("run", "status", "method", "seed", "grid",
                          title=f"{spec.name}: {len(runs)} runs -> {spec.out}")
            for r in runs:
                table.add_row(r.run_id, status[r.run_id], r.method or "-", str(r.seed), escape(str(r.params or "")))
            Console().print(table)
            return
        from codrive_cli.warmup import ensure_compiled

        ensure_compiled(console)   # once per installation, before the workers start (no bar frozen at 0)
        if max_cost_usd is not None:  # the runs (this process's children) inherit the budget
            import os

            from codrive_cli.vlm.exchanges import sweep_budget_env

            os.environ.update(sweep_budget_env(spec.out, max_cost_usd))
        result = run_sweep(spec, executor=executor, jobs=jobs, address=address, progress=not quiet)
    except (SweepError, ScenarioError) as exc:
        console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(2) from None
    except KeyboardInterrupt:
        console.print("interrupted: finished runs are kept; run the same command again to resume")
        raise typer.Exit(130) from None
    console.print(f"{result.total} runs: {result.skipped} already finished, {result.done} finished now, "
                  f"{len(result.failed)} failed  ->  {result.out} (index: {result.index.name})")
    for rid, error in result.failed.items():
        console.print(f"  [red]failed[/] {rid}: {escape(error)}  (see {result.out / rid / 'failed.json'})",
                      highlight=False)
    if result.failed:
        raise typer.Exit(1)
