"""`MemoryBank`: the store plus the scenario's embedder, the object the VLM dispatcher talks to."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codrive_cli.memory.embedders import Embedder, make_embedder
from codrive_cli.memory.items import MemoryItem, Retrieved
from codrive_cli.memory.store import MemoryStore


@dataclass(frozen=True)
class Query:
    """A situation's embeddings: image (Di,), text (Dt,), unit vectors."""

    image: np.ndarray
    text: np.ndarray


class MemoryBank:
    def __init__(self, memory_cfg, embedder: Embedder | None = None, store: MemoryStore | None = None):
        self.cfg = memory_cfg
        self.embedder = embedder or make_embedder(memory_cfg)
        self.store = store or MemoryStore(memory_cfg.path)

    @classmethod
    def for_run(cls, memory_cfg, run_dir, embedder: Embedder | None = None) -> "MemoryBank":
        """The bank of one run: a read-only snapshot of memory_cfg.path; new items go to <run_dir>/memory/."""
        from pathlib import Path

        from codrive_cli.memory.snapshot import RUN_FOLDER, RunMemory

        return cls(memory_cfg, embedder, RunMemory.open(memory_cfg.path, Path(run_dir) / RUN_FOLDER))

    @property
    def fingerprint(self) -> str | None:
        """Content hash of the snapshot a run reads (None for the shared store itself, or an empty snapshot)."""
        return getattr(self.store, "fingerprint", None)

    @property
    def space(self) -> str:
        return self.embedder.key

    def embed(self, png: bytes, human: str) -> Query:
        from codrive_cli.render.bev import decode_png

        image = self.embedder.embed_images([decode_png(png)])[0]
        text = self.embedder.embed_texts([human])[0]
        return Query(image, text)

    def search(self, query: Query, k: int | None = None, omega: float | None = None) -> list[Retrieved]:
        k = self.cfg.k if k is None else k
        omega = self.cfg.omega if omega is None else omega
        return self.store.query(self.space, query.image, query.text, k, omega)

    def add(self, item: MemoryItem, png: bytes | None, query: Query | None = None) -> None:
        """Store an item; its embeddings are computed from png and item.human unless given."""
        if query is None:
            if png is None:
                raise ValueError("an item without an image needs its embeddings")
            query = self.embed(png, item.human)
        self.store.add(self.space, [item], query.image[None, :], query.text[None, :], [png])

    def add_many(self, items: list[MemoryItem], pngs: list[bytes]) -> None:
        """Batch embedding and insertion (seeding)."""
        from codrive_cli.render.bev import decode_png

        if not items:
            return
        images = self.embedder.embed_images([decode_png(p) for p in pngs])
        texts = self.embedder.embed_texts([i.human for i in items])
        self.store.add(self.space, items, images, texts, pngs)

    def count(self) -> int:
        return self.store.count(self.space)
