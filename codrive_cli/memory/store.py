"""The persistent memory: a Chroma collection per embedding space under `<path>/chroma`, BEV PNGs in
`<path>/images/<item id>.png`.

Each item's vector is the concatenation [e_img, e_txt] of its unit image and unit text embeddings. A query
vector [omega q_img, (1 - omega) q_txt] under Chroma's inner-product space therefore ranks items by exactly
omega cos(img) + (1 - omega) cos(txt), for any omega chosen at query time. The candidates Chroma returns are
re-scored exactly from their stored vectors, so the approximate index only has to find them.

Embeddings are always ours: the collections have no embedding function, so Chroma can never fall back to its
default ONNX model (which would download from the internet); adding an item without vectors is an error.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from codrive_cli.memory.items import MemoryItem, Retrieved

COLLECTION_PREFIX = "codrive-"
HNSW = {"space": "ip", "ef_construction": 128, "ef_search": 128, "max_neighbors": 16}
_MIN_CANDIDATES = 32


def _collection_name(space: str) -> str:
    return COLLECTION_PREFIX + space


def _metadata(item: MemoryItem) -> dict:
    return {"kind": item.kind, "ai": item.ai, "parsed": json.dumps([list(p) for p in item.parsed]),
            "outcome": json.dumps(item.outcome), "source": item.source, "t": float(item.t), "created": item.created}


def _item(item_id: str, document: str, meta: dict) -> MemoryItem:
    return MemoryItem(id=item_id, human=document, ai=meta["ai"], kind=meta["kind"],
                      parsed=tuple(tuple(p) for p in json.loads(meta["parsed"])), outcome=json.loads(meta["outcome"]),
                      source=meta.get("source", ""), t=float(meta.get("t", 0.0)), created=meta.get("created", ""))


class MemoryStore:
    def __init__(self, path: Path):
        import chromadb
        from chromadb.config import Settings

        self.path = Path(path)
        self.images_dir = self.path / "images"
        self.client = chromadb.PersistentClient(path=str(self.path / "chroma"),
                                                settings=Settings(anonymized_telemetry=False))
        self._open: dict[str, object] = {}  # collection handles by space

    # --- collections ----------------------------------------------------------------------------------------
    def spaces(self) -> list[str]:
        names = [c if isinstance(c, str) else c.name for c in self.client.list_collections()]
        return sorted(n[len(COLLECTION_PREFIX):] for n in names if n.startswith(COLLECTION_PREFIX))

    def _collection(self, space: str, image_dim: int | None = None):
        """The space's collection; created (with the image/text split recorded) when image_dim is given."""
        name = _collection_name(space)
        collection = self._open.get(space)
        if collection is None and image_dim is None:
            collection = self.client.get_collection(name, embedding_function=None)
        elif collection is None:
            collection = self.client.get_or_create_collection(
                name, embedding_function=None, configuration={"hnsw": HNSW},
                metadata={"image_dim": int(image_dim), "embedder": space})
        self._open[space] = collection
        if image_dim is not None and int(collection.metadata["image_dim"]) != int(image_dim):
            raise ValueError(f"memory space {space!r} holds image vectors of size {collection.metadata['image_dim']}, "
                             f"got {image_dim}")
        return collection

    def _has(self, space: str) -> bool:
        return space in self._open or space in self.spaces()

    def count(self, space: str) -> int:
        return self._collection(space).count() if self._has(space) else 0

    # --- writing --------------------------------------------------------------------------------------------
    def add(self, space: str, items: Sequence[MemoryItem], image_vectors: np.ndarray, text_vectors: np.ndarray,
            pngs: Sequence[bytes | None]) -> None:
        """image_vectors: (n, Di), text_vectors: (n, Dt), unit rows; pngs: each item's BEV (or None)."""
        image_vectors, text_vectors = np.atleast_2d(image_vectors), np.atleast_2d(text_vectors)
        if not (len(items) == len(image_vectors) == len(text_vectors) == len(pngs)):
            raise ValueError("items, vectors and images must have the same length")
        if not items:
            return
        collection = self._collection(space, image_vectors.shape[1])
        self.images_dir.mkdir(parents=True, exist_ok=True)
        for item, png in zip(items, pngs):
            if png is not None:
                (self.images_dir / f"{item.id}.png").write_bytes(png)
        vectors = np.hstack([image_vectors, text_vectors]).astype(np.float32)
        batch = max(1, min(5000, self.client.get_max_batch_size()))
        for start in range(0, len(items), batch):
            chunk = items[start:start + batch]
            collection.add(ids=[i.id for i in chunk], embeddings=vectors[start:start + batch],
                           documents=[i.human for i in chunk], metadatas=[_metadata(i) for i in chunk])

    def delete_space(self, space: str) -> int:
        """Remove a space and its images; returns the number of items removed."""
        if not self._has(space):
            return 0
        ids = self._collection(space).get(include=[])["ids"]
        for item_id in ids:
            (self.images_dir / f"{item_id}.png").unlink(missing_ok=True)
        self.client.delete_collection(_collection_name(space))
        self._open.pop(space, None)
        return len(ids)

    def clear(self) -> int:
        removed = sum(self.delete_space(space) for space in self.spaces())
        shutil.rmtree(self.images_dir, ignore_errors=True)
        return removed

    # --- reading --------------------------------------------------------------------------------------------
    def image(self, item_id: str) -> bytes | None:
        path = self.images_dir / f"{item_id}.png"
        return path.read_bytes() if path.is_file() else None

    def items(self, space: str, limit: int | None = None, offset: int = 0) -> Iterator[MemoryItem]:
        collection = self._collection(space)
        page = 500
        remaining = collection.count() - offset if limit is None else limit
        while remaining > 0:
            got = collection.get(limit=min(page, remaining), offset=offset, include=["documents", "metadatas"])
            if not got["ids"]:
                return
            for item_id, doc, meta in zip(got["ids"], got["documents"], got["metadatas"]):
                yield _item(item_id, doc, meta)
            offset += len(got["ids"])
            remaining -= len(got["ids"])

    def dump(self, space: str) -> tuple[list[MemoryItem], np.ndarray, np.ndarray]:
        """Every item of a space with its vectors: (items, image (n, Di), text (n, Dt)), sorted by item id."""
        collection = self._collection(space)
        image_dim = int(collection.metadata["image_dim"])
        items, vectors, page, offset = [], [], 500, 0
        while True:
            got = collection.get(limit=page, offset=offset, include=["embeddings", "documents", "metadatas"])
            if not len(got["ids"]):
                break
            items += [_item(i, d, m) for i, d, m in zip(got["ids"], got["documents"], got["metadatas"])]
            vectors.append(np.asarray(got["embeddings"], dtype=np.float32))
            offset += len(got["ids"])
        order = sorted(range(len(items)), key=lambda i: items[i].id)
        matrix = np.concatenate(vectors)[order] if vectors else np.zeros((0, image_dim), np.float32)
        return [items[i] for i in order], matrix[:, :image_dim], matrix[:, image_dim:]

    def known_ids(self, space: str, ids: Sequence[str]) -> set[str]:
        """Those of `ids` already stored in the space."""
        if not ids or not self._has(space):
            return set()
        return set(self._collection(space).get(ids=list(ids), include=[])["ids"])

    def close(self) -> None:
        self.client.close()

    def query(self, space: str, image_vector: np.ndarray, text_vector: np.ndarray, k: int,
              omega: float) -> list[Retrieved]:
        """The k items of highest omega cos(image) + (1 - omega) cos(text), best first."""
        if k <= 0 or not self._has(space):
            return []
        collection = self._collection(space)
        total = collection.count()
        if total == 0:
            return []
        q_img = np.asarray(image_vector, dtype=np.float32).ravel()
        q_txt = np.asarray(text_vector, dtype=np.float32).ravel()
        image_dim = int(collection.metadata["image_dim"])
        query = np.concatenate([omega * q_img, (1.0 - omega) * q_txt])
        found = collection.query(query_embeddings=query[None, :], n_results=min(total, max(4 * k, _MIN_CANDIDATES)),
                                 include=["embeddings", "documents", "metadatas"])
        vectors = np.asarray(found["embeddings"][0], dtype=np.float32)
        image_sim, text_sim = vectors[:, :image_dim] @ q_img, vectors[:, image_dim:] @ q_txt
        score = omega * image_sim + (1.0 - omega) * text_sim
        order = np.argsort(-score, kind="stable")[:k]
        ids, docs, metas = found["ids"][0], found["documents"][0], found["metadatas"][0]
        return [Retrieved(item=_item(ids[i], docs[i], metas[i]), image_png=self.image(ids[i]), score=float(score[i]),
                          image_similarity=float(image_sim[i]), text_similarity=float(text_sim[i])) for i in order]
