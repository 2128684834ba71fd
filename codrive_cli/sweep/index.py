"""What a sweep folder holds: run status on disk, failure records, and the sweep index (sweep.json, runs.csv).

The truth is the run folders: `<run>/summary.json` (written last by the episode, atomically) with a status other
than "failed" means finished; a summary with status "failed" (the episode raised and kept its partial results) or
`<run>/failed.json` (written here when a run raised) means the last attempt failed, and the next sweep retries
it; anything else is pending and is redone from scratch.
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


def _read(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def run_status(run_dir: Path) -> str:
    summary = _read(run_dir / "summary.json")
    if summary is not None and summary.get("status") != FAILED:
        return DONE
    if summary is not None or (run_dir / "failed.json").is_file():
        return FAILED
    return PENDING


def failure_reason(run_dir: Path) -> str:
    for name in ("failed.json", "summary.json"):
        error = (_read(run_dir / name) or {}).get("error")
        if error:
            return str(error)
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
