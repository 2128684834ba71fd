"""Recorded model exchanges: request hashes, the per-run answer log, replay from records, the shared answer cache.

Every exchange a client makes (or refuses: cost budget) is one JSON line in <run>/answers/<log>.jsonl:

    {"hash": sha256 of the request, "kind": "dispatch", "model": ..., "images": [sha256 of each PNG],
     "source": "provider" | "cache" | "replay" | "budget", "text": the reply or null, "error": why none or null,
     "prompt_tokens", "completion_tokens", "latency_s", "cost_usd" (the provider's price of the answer),
     "paid_usd" (what this run paid for it: 0 for cache, replay and budget), "attempts"}

The request hash covers what the provider sees and what shapes its answer: the model, the messages (images
included, as their data URLs) and the sampling parameters (temperature, max_tokens, vlm.extra). It excludes
where the answer comes from (api_base, timeouts, retries, vlm.replay, vlm.cache, prices, budgets), so a
replayed or cached run asks exactly the same questions as the run that paid for the answers.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import defaultdict
from pathlib import Path

ANSWERS_DIR = "answers"


def request_payload(cfg, messages: list[dict]) -> dict:
    """The part of a request that determines the answer (cfg: scenario.vlm)."""
    return {"model": cfg.model, "messages": messages, "temperature": cfg.temperature, "max_tokens": cfg.max_tokens,
            "extra": dict(cfg.extra)}


def request_hash(cfg, messages: list[dict]) -> str:
    text = json.dumps(request_payload(cfg, messages), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def image_hashes(messages: list[dict]) -> list[str]:
    """sha256 of every image data URL in `messages`, in order (the records name images without holding them)."""
    out = []
    for message in messages:
        content = message.get("content")
        if isinstance(content, list):
            for part in content:
                if isinstance(part, dict) and part.get("type") == "image_url":
                    out.append(hashlib.sha256(part["image_url"]["url"].encode()).hexdigest())
    return out


def without_images(messages: list[dict]) -> list[dict]:
    """`messages` with every image part removed (text-only content lists)."""
    out = []
    for message in messages:
        content = message.get("content")
        if isinstance(content, list):
            message = {**message, "content": [p for p in content if not (isinstance(p, dict)
                                                                          and p.get("type") == "image_url")]}
        out.append(message)
    return out


class AnswerLog:
    """Appends exchange records to <run_dir>/answers/<name>.jsonl, one flushed line each (a crash loses nothing
    before it); the file is started afresh when the log opens."""

    def __init__(self, run_dir: Path, name: str):
        self.path = Path(run_dir) / ANSWERS_DIR / f"{name}.jsonl"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text("")

    def append(self, record: dict) -> None:
        with self.path.open("a") as handle:
            handle.write(json.dumps(record, default=str) + "\n")


def read_records(root: Path) -> list[dict]:
    """Every exchange record under `root` (a run folder or a sweep's results), files in path order."""
    records = []
    for path in sorted(Path(root).rglob(f"{ANSWERS_DIR}/*.jsonl")):
        for line in path.read_text().splitlines():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut by a crash
                continue
    return records


class ReplayStore:
    """Records by request hash. The n-th identical request gets the n-th record of that hash (the last one
    repeats), so a non-deterministic model's answers come back in the order they were given."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self._by_hash: dict[str, list[dict]] = defaultdict(list)
        for record in read_records(self.root):
            self._by_hash[record["hash"]].append(record)
        self._next: dict[str, int] = defaultdict(int)

    def __len__(self) -> int:
        return sum(len(v) for v in self._by_hash.values())

    def take(self, key: str) -> dict | None:
        found = self._by_hash.get(key)
        if not found:
            return None
        i = self._next[key]
        self._next[key] = i + 1
        return found[min(i, len(found) - 1)]


class AnswerCache:
    """Successful provider answers by request hash, one JSON file each (<cache>/<hash[:2]>/<hash>.json, written
    atomically), so parallel runs can share it."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    def _path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict | None:
        try:
            return json.loads(self._path(key).read_text())
        except (OSError, ValueError):
            return None

    def put(self, key: str, record: dict) -> None:
        from codrive_cli.io.atomic import write_json

        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, record)


# --- the sweep-wide cost budget ---------------------------------------------------------------------------
# `codrive sweep --max-cost-usd` sets these for its workers (processes inherit the environment): every paid
# answer appends its cost to the ledger file; a client refuses to call once the ledger's total reaches the budget.
SWEEP_BUDGET_ENV = "CODRIVE_SWEEP_MAX_COST_USD"
SWEEP_LEDGER_ENV = "CODRIVE_SWEEP_COST_LEDGER"


def sweep_budget_env(out_dir: Path, max_cost_usd: float) -> dict[str, str]:
    """The environment that puts every run of a sweep writing to `out_dir` under one budget [USD]."""
    return {SWEEP_BUDGET_ENV: repr(float(max_cost_usd)),
            SWEEP_LEDGER_ENV: str((Path(out_dir) / "cost_ledger.txt").resolve())}


class SweepLedger:
    """Costs paid by all runs of a sweep: one number per line, appended with O_APPEND (atomic for short lines)."""

    def __init__(self, path: Path, budget_usd: float):
        self.path, self.budget_usd = Path(path), float(budget_usd)

    @classmethod
    def from_env(cls) -> "SweepLedger | None":
        budget, path = os.environ.get(SWEEP_BUDGET_ENV), os.environ.get(SWEEP_LEDGER_ENV)
        return cls(Path(path), float(budget)) if budget and path else None

    def spent(self) -> float:
        try:
            lines = self.path.read_text().split()
        except OSError:
            return 0.0
        total = 0.0
        for text in lines:
            try:
                total += float(text)
            except ValueError:  # a line being written right now
                pass
        return total

    def add(self, usd: float) -> None:
        if usd <= 0:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{usd!r}\n".encode())
        finally:
            os.close(fd)
