"""What `codrive memory seed | list | stats | clear | export` do, as plain functions (the CLI only prints)."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path


def _store(path: Path):
    from codrive_cli.memory.store import MemoryStore

    return MemoryStore(Path(path))


def seed(scenario, episodes: int, path: Path | None = None) -> dict:
    """Run `episodes` optimal-dispatched episodes of `scenario` and store their situations in its memory.

    Uses the scenario's memory settings (embedder, path unless `path` is given). Returns a summary dict.
    """
    from codrive_cli.memory.bank import MemoryBank
    from codrive_cli.cli.memory_seed import seed_memory, teacher_examples

    cfg = scenario.memory if path is None else scenario.memory.model_copy(update={"path": Path(path)})
    bank = MemoryBank(cfg)
    added = seed_memory(bank, teacher_examples(scenario, episodes))
    return {"added": added, "episodes": episodes, "space": bank.space, "items_in_space": bank.count(),
            "path": str(cfg.path)}


def list_items(path: Path, space: str | None = None, limit: int = 20, kind: str | None = None) -> list[dict]:
    """Rows (space, id, kind, t, pairs, source, created) of stored items, oldest insertion first."""
    store = _store(path)
    rows = []
    for name in [space] if space else store.spaces():
        for item in store.items(name):
            if kind and item.kind != kind:
                continue
            rows.append({"space": name, "id": item.id, "kind": item.kind, "t": item.t,
                         "pairs": [list(p) for p in item.parsed], "source": item.source, "created": item.created})
            if len(rows) >= limit:
                return rows
    return rows


def stats(path: Path) -> dict:
    """Items per space and kind, reflections among them, images and bytes on disk."""
    store = _store(path)
    spaces = {}
    for name in store.spaces():
        kinds = Counter(item.kind for item in store.items(name))
        spaces[name] = {"items": sum(kinds.values()), "by_kind": dict(sorted(kinds.items()))}
    images = list(store.images_dir.glob("*.png")) if store.images_dir.is_dir() else []
    size = sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())
    return {"path": str(path), "spaces": spaces, "images": len(images), "disk_bytes": size}


def clear(path: Path, space: str | None = None) -> int:
    """Remove one space (or all) with its images; returns the number of items removed."""
    store = _store(path)
    return store.delete_space(space) if space else store.clear()


def export(path: Path, out: Path, space: str | None = None) -> int:
    """Write <out>/items.jsonl (one item per line, with its space) and <out>/images/<id>.png; returns the count."""
    store = _store(path)
    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    count = 0
    with open(out / "items.jsonl", "w") as handle:
        for name in [space] if space else store.spaces():
            for item in store.items(name):
                row = {"space": name, "id": item.id, "kind": item.kind, "t": item.t, "source": item.source,
                       "created": item.created, "human": item.human, "ai": item.ai,
                       "parsed": [list(p) for p in item.parsed], "outcome": item.outcome,
                       "image": f"images/{item.id}.png"}
                handle.write(json.dumps(row) + "\n")
                image = store.images_dir / f"{item.id}.png"
                if image.is_file():
                    shutil.copyfile(image, out / "images" / image.name)
                count += 1
    return count


def merge(results_dir: Path, path: Path) -> dict:
    """Fold the items the finished runs under results_dir learned (<run>/memory/) into the store, in run-id order."""
    from codrive_cli.memory.snapshot import merge_runs

    return merge_runs(Path(results_dir), Path(path))
