"""Per-run memory: a run reads a frozen snapshot of the shared store and writes what it learns to its own folder.

The shared store (`memory.path`) is written only by explicit commands (`codrive memory seed | merge | clear`), never
by a run, so parallel runs cannot see each other and a result does not depend on the order runs happen to finish:

1. `load_snapshot(path)`: the store is copied to a temporary folder and opened there (Chroma rewrites its files even
   when it only reads, so runs never open the shared store itself), read whole into memory, and the copy removed.
2. `RunMemory` answers the run's queries from the snapshot plus the run's own new items, exactly (every item is
   scored, in numpy), and appends the new items (reflections, stored decisions) with their vectors to
   `<run>/memory/items.jsonl`, their BEVs to `<run>/memory/images/<id>.png`.
3. `merge_runs(results_dir, path)` folds the finished runs' items into the store, in run-id order, once each.

The fingerprint names the snapshot's logical content: a SHA-256 over the items sorted by space and id (text, answer,
pairs, kind, outcome, source, time, stored vectors, image bytes; not the insertion timestamp). File bytes are not
hashed: two opens of the same store leave different bytes. It is part of the run id and of summary.json.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from codrive_cli.memory.items import MemoryItem, Retrieved

RUN_FOLDER = "memory"          # <run>/memory/: the run's own items
RUN_ITEMS = "items.jsonl"


@dataclass(frozen=True)
class SpaceItems:
    """One embedding space: items sorted by id, with their unit vectors image (n, Di) and text (n, Dt)."""

    items: tuple[MemoryItem, ...]
    image: np.ndarray
    text: np.ndarray


@dataclass(frozen=True)
class Snapshot:
    spaces: dict[str, SpaceItems]
    pngs: dict[str, bytes]        # item id -> BEV
    fingerprint: str | None       # None for an empty or absent store

    def count(self) -> int:
        return sum(len(s.items) for s in self.spaces.values())


EMPTY = Snapshot({}, {}, None)
_CACHE: dict[str, tuple[tuple, Snapshot]] = {}   # resolved path -> (file signature, snapshot)


def _signature(path: Path) -> tuple:
    """(relative path, size, mtime) of every file: unchanged files mean an unchanged snapshot (no reopening)."""
    files = sorted(p for p in path.rglob("*") if p.is_file())
    return tuple((str(p.relative_to(path)), p.stat().st_size, p.stat().st_mtime_ns) for p in files)


def _item_record(item: MemoryItem) -> dict:
    return {"id": item.id, "kind": item.kind, "human": item.human, "ai": item.ai,
            "parsed": [list(p) for p in item.parsed], "outcome": item.outcome, "source": item.source, "t": item.t}


def fingerprint(spaces: dict[str, SpaceItems], pngs: dict[str, bytes]) -> str | None:
    if not any(len(s.items) for s in spaces.values()):
        return None
    digest = hashlib.sha256()
    for name in sorted(spaces):
        space = spaces[name]
        for item, image, text in zip(space.items, space.image, space.text):
            digest.update(json.dumps([name, _item_record(item)], sort_keys=True).encode())
            digest.update(np.ascontiguousarray(image, np.float32).tobytes())
            digest.update(np.ascontiguousarray(text, np.float32).tobytes())
            digest.update(hashlib.sha256(pngs.get(item.id, b"")).digest())
    return digest.hexdigest()


def _read(path: Path) -> Snapshot:
    from codrive_cli.memory.store import MemoryStore

    with tempfile.TemporaryDirectory(prefix="codrive-memory-") as tmp:
        copy = Path(tmp) / "store"
        shutil.copytree(path / "chroma", copy / "chroma")
        store = MemoryStore(copy)
        try:
            spaces = {}
            for name in store.spaces():
                items, image, text = store.dump(name)
                image.setflags(write=False)
                text.setflags(write=False)
                spaces[name] = SpaceItems(tuple(items), image, text)
        finally:
            store.close()
    images = path / "images"
    pngs = {item.id: (images / f"{item.id}.png").read_bytes() for space in spaces.values() for item in space.items
            if (images / f"{item.id}.png").is_file()}
    return Snapshot(spaces, pngs, fingerprint(spaces, pngs))


def load_snapshot(path: Path) -> Snapshot:
    """The store's content now (cached per process while its files are untouched); EMPTY when there is none."""
    path = Path(path)
    if not (path / "chroma").is_dir():
        return EMPTY
    key, signature = str(path.resolve()), _signature(path)
    cached = _CACHE.get(key)
    if cached is None or cached[0] != signature:
        cached = _CACHE[key] = (signature, _read(path))
    return cached[1]


def uses_memory(scenario) -> bool:
    """Only the VLM dispatcher reads the memory."""
    return bool(scenario.memory.enabled) and scenario.dispatcher.name == "vlm"


def memory_fingerprint(scenario) -> str | None:
    """The content hash of the memory a run of `scenario` reads; None when it reads none (or an empty one)."""
    return load_snapshot(scenario.memory.path).fingerprint if uses_memory(scenario) else None


class RunMemory:
    """The store one run talks to (MemoryBank's store): the snapshot, read-only, plus the run's own items."""

    def __init__(self, snapshot: Snapshot, folder: Path):
        self.snapshot, self.folder = snapshot, Path(folder)
        self.fingerprint = snapshot.fingerprint
        self._new: dict[str, list[tuple[MemoryItem, np.ndarray, np.ndarray]]] = {}
        self._pngs: dict[str, bytes] = {}

    @classmethod
    def open(cls, path: Path, folder: Path) -> "RunMemory":
        return cls(load_snapshot(path), folder)

    def count(self, space: str) -> int:
        base = self.snapshot.spaces.get(space)
        return (len(base.items) if base else 0) + len(self._new.get(space, []))

    def image(self, item_id: str) -> bytes | None:
        return self._pngs.get(item_id) or self.snapshot.pngs.get(item_id)

    def add(self, space: str, items: Sequence[MemoryItem], image_vectors: np.ndarray, text_vectors: np.ndarray,
            pngs: Sequence[bytes | None]) -> None:
        """image_vectors: (n, Di), text_vectors: (n, Dt), unit rows; appended to <run>/memory/items.jsonl."""
        image_vectors, text_vectors = np.atleast_2d(image_vectors), np.atleast_2d(text_vectors)
        if not (len(items) == len(image_vectors) == len(text_vectors) == len(pngs)):
            raise ValueError("items, vectors and images must have the same length")
        (self.folder / "images").mkdir(parents=True, exist_ok=True)
        with open(self.folder / RUN_ITEMS, "a") as handle:
            for item, image, text, png in zip(items, image_vectors, text_vectors, pngs):
                image, text = np.asarray(image, np.float32), np.asarray(text, np.float32)
                self._new.setdefault(space, []).append((item, image, text))
                if png is not None:
                    self._pngs[item.id] = png
                    (self.folder / "images" / f"{item.id}.png").write_bytes(png)
                row = {"space": space, **_item_record(item), "created": item.created,
                       "image_vector": image.tolist(), "text_vector": text.tolist()}
                handle.write(json.dumps(row) + "\n")

    def query(self, space: str, image_vector: np.ndarray, text_vector: np.ndarray, k: int,
              omega: float) -> list[Retrieved]:
        """The k items of highest omega cos(image) + (1 - omega) cos(text), best first; ties: snapshot order
        (by id), then the run's items in the order they were added."""
        base = self.snapshot.spaces.get(space)
        new = self._new.get(space, [])
        items = list(base.items if base else ()) + [n[0] for n in new]
        if k <= 0 or not items:
            return []
        images = [base.image] if base else []
        texts = [base.text] if base else []
        if new:
            images.append(np.stack([n[1] for n in new]))
            texts.append(np.stack([n[2] for n in new]))
        image_sim = np.concatenate(images) @ np.asarray(image_vector, np.float32).ravel()
        text_sim = np.concatenate(texts) @ np.asarray(text_vector, np.float32).ravel()
        score = omega * image_sim + (1.0 - omega) * text_sim
        order = np.argsort(-score, kind="stable")[:k]
        return [Retrieved(item=items[i], image_png=self.image(items[i].id), score=float(score[i]),
                          image_similarity=float(image_sim[i]), text_similarity=float(text_sim[i])) for i in order]


def run_items(run_dir: Path) -> list[tuple[str, MemoryItem, np.ndarray, np.ndarray, bytes | None]]:
    """(space, item, image vector, text vector, png) of every item a run wrote, in the order it wrote them."""
    folder = Path(run_dir) / RUN_FOLDER
    path = folder / RUN_ITEMS
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        row = json.loads(line)
        item = MemoryItem(human=row["human"], ai=row["ai"], parsed=tuple(tuple(p) for p in row["parsed"]),
                          kind=row["kind"], outcome=row["outcome"], source=row["source"], t=float(row["t"]),
                          id=row["id"], created=row.get("created", ""))
        png = folder / "images" / f"{item.id}.png"
        out.append((row["space"], item, np.asarray(row["image_vector"], np.float32),
                    np.asarray(row["text_vector"], np.float32), png.read_bytes() if png.is_file() else None))
    return out


def finished_runs(results_dir: Path) -> list[Path]:
    """Run folders under results_dir whose episode finished (summary.json, not status failed), by run id."""
    runs = []
    for summary in Path(results_dir).rglob("summary.json"):
        try:
            status = json.loads(summary.read_text()).get("status", "done")
        except (OSError, ValueError):
            continue
        if status != "failed":
            runs.append(summary.parent)
    return sorted(runs, key=lambda p: (p.name, str(p)))


def merge_runs(results_dir: Path, path: Path) -> dict:
    """Add the items of every finished run under results_dir to the store at `path`, in run-id order.

    Items already in the store (by id) are skipped, so merging twice adds nothing. Returns counts.
    """
    from codrive_cli.memory.store import MemoryStore

    runs = [(run, run_items(run)) for run in finished_runs(results_dir)]
    runs = [(run, rows) for run, rows in runs if rows]
    added = skipped = 0
    if not runs:
        return {"runs": 0, "added": 0, "skipped": 0, "path": str(path)}
    store = MemoryStore(Path(path))
    try:
        for _, rows in runs:
            for space in dict.fromkeys(r[0] for r in rows):
                chosen = [r for r in rows if r[0] == space]
                known = store.known_ids(space, [r[1].id for r in chosen])
                fresh = [r for r in chosen if r[1].id not in known]
                skipped += len(chosen) - len(fresh)
                if fresh:
                    store.add(space, [r[1] for r in fresh], np.stack([r[2] for r in fresh]),
                              np.stack([r[3] for r in fresh]), [r[4] for r in fresh])
                    added += len(fresh)
    finally:
        store.close()
    return {"runs": len(runs), "added": added, "skipped": skipped, "path": str(path)}


def with_id(item: MemoryItem, *parts) -> MemoryItem:
    """The item with an id derived from `parts` (deterministic across runs and machines)."""
    key = json.dumps([str(p) for p in parts])
    return dataclasses.replace(item, id=hashlib.sha256(key.encode()).hexdigest()[:32])
