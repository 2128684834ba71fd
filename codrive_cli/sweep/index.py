"""What a sweep folder holds: run status on disk, failure records, and the sweep index (sweep.json, runs.csv).

The truth is the run folders: `<run>/summary.json` (written last by the episode, atomically) means finished,
`<run>/failed.json` means the last attempt raised; anything else is pending and is redone from scratch.
"""

from __future__ import annotations

import datetime as dt
import json
import traceback
from pathlib import Path

import pandas as pd

from codrive_cli.config.loader import scenario_hash
from codrive_cli.io.atomic import write_json, write_text

DONE, FAILED, PENDING = "done", "failed", "pending"
INDEX_JSON, INDEX_CSV = "sweep.json", "runs.csv"


def run_status(run_dir: Path) -> str:
    if (run_dir / "summary.json").is_file():
        return DONE
    if (run_dir / "failed.json").is_file():
        return FAILED
    return PENDING


def failure_reason(run_dir: Path) -> str:
    try:
        return json.loads((run_dir / "failed.json").read_text())["error"]
    except (OSError, ValueError, KeyError):
        return "failed"


def record_failure(run_dir: Path, run_id: str, scenario, exc: BaseException) -> str:
    """Write <run>/failed.json (error, type, traceback); returns the one-line error."""
    error = f"{type(exc).__name__}: {exc}"
    write_json(run_dir / "failed.json", {
        "run_id": run_id,
        "error": error,
        "type": type(exc).__name__,
        "traceback": "".join(traceback.format_exception(exc)),
        "scenario_hash": scenario_hash(scenario),
        "failed_at": _now(),
    })
    return error


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def write_index(out: Path, spec, runs, status: dict[str, str], errors: dict[str, str]) -> Path:
    """sweep.json (the spec and one entry per run) and runs.csv (one row per run, a column per grid key)."""
    entries = [{"run_id": r.run_id, "status": status[r.run_id], "base": r.base, "method": r.method, "seed": r.seed,
                "params": r.params, "error": errors.get(r.run_id)} for r in runs]
    counts = {state: sum(1 for e in entries if e["status"] == state) for state in (DONE, FAILED, PENDING)}
    write_json(out / INDEX_JSON, {"name": spec.name, "updated": _now(), "counts": counts,
                                  "spec": spec.model_dump(mode="json"), "runs": entries})
    rows = [{k: v for k, v in e.items() if k != "params"} | e["params"] for e in entries]
    columns = ["run_id", "status", "base", "method", "seed", *spec.grid, "error"]
    write_text(out / INDEX_CSV, pd.DataFrame(rows, columns=columns).to_csv(index=False))
    return out / INDEX_JSON
