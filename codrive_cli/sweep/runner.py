"""Run a sweep: expand, skip what is finished, execute the rest, keep the index current.

Resuming is by construction: a run is finished exactly when `<out>/<run_id>/summary.json` exists (the episode
writes it last, atomically), so after Ctrl-C or kill -9 the next call redoes only the runs without one, each
from an empty folder. Failed runs are retried on the next call too.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from codrive_cli.sweep.executors import EXECUTORS, Outcome
from codrive_cli.sweep.index import DONE, FAILED, failure_reason, run_status, write_index
from codrive_cli.sweep.spec import PlannedRun, SweepError, SweepSpec, expand


@dataclass(frozen=True)
class SweepResult:
    out: Path
    total: int                    # runs in the sweep
    skipped: int                  # finished before this call
    done: int                     # finished by this call
    failed: dict[str, str] = field(default_factory=dict)   # run id -> error, failed in this call
    index: Path | None = None

    @property
    def complete(self) -> bool:
        return not self.failed and self.skipped + self.done == self.total


@contextmanager
def _progress(total: int, enabled: bool) -> Iterator:
    if not enabled or total == 0:
        yield lambda outcome: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
        TimeRemainingColumn

    columns = (TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[failed]} failed"),
               TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns) as bar:
        task = bar.add_task("sweep", total=total, failed=0)
        failures = 0

        def advance(outcome: Outcome) -> None:
            nonlocal failures
            failures += outcome.status == FAILED
            bar.update(task, advance=1, failed=failures)

        yield advance


def plan(spec: SweepSpec) -> tuple[list[PlannedRun], dict[str, str]]:
    """The sweep's runs and the status of each on disk."""
    runs = expand(spec)
    out = spec.out.resolve()
    return runs, {r.run_id: run_status(out / r.run_id) for r in runs}


def run_sweep(spec: SweepSpec, *, executor: str = "local", jobs: int | None = None, address: str | None = None,
              progress: bool = True) -> SweepResult:
    """Execute every unfinished run of `spec` with `executor` ("local" | "ray" | "inline")."""
    if executor not in EXECUTORS:
        raise SweepError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")
    runs, status = plan(spec)
    out = spec.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    todo = [r for r in runs if status[r.run_id] != DONE]
    errors = {rid: failure_reason(out / rid) for rid, state in status.items() if state == FAILED}
    failed_now: dict[str, str] = {}
    done_now = 0
    index = write_index(out, spec, runs, status, errors)
    with _progress(len(todo), progress) as advance:
        def on_done(run: PlannedRun, outcome: Outcome) -> None:
            nonlocal done_now
            status[run.run_id] = outcome.status
            if outcome.status == DONE:
                done_now += 1
                errors.pop(run.run_id, None)
            else:
                errors[run.run_id] = failed_now[run.run_id] = outcome.error or "failed"
            write_index(out, spec, runs, status, errors)
            advance(outcome)

        try:
            EXECUTORS[executor](todo, out, on_done, jobs=jobs, address=address)
        finally:
            write_index(out, spec, runs, status, errors)
    return SweepResult(out, len(runs), len(runs) - len(todo), done_now, failed_now, index)
