"""Memory retrieval latency: the Chroma store with 1,000 and 10,000 items (target: <= 20 ms per query).

    python benchmarks/bench_memory.py

Vectors have the offline embedder's sizes (BEV descriptor 425 + MiniLM 384), random unit rows (the hardest case
for the index). Baseline: exact brute-force scoring of all items with numpy in the same process; recall@3 is the
share of the exact top 3 that the store returns ("planted 1st": the item a query was made from comes first;
ranks 2 and 3 of random vectors are nearly tied, so recall@3 understates what matters). Embedding a query
(offline embedder) is timed separately.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from codrive_cli.memory.descriptor import DIMENSION as IMAGE_DIM
from codrive_cli.memory.items import MemoryItem
from codrive_cli.memory.store import MemoryStore

TEXT_DIM, K, OMEGA, QUERIES, TARGET_MS = 384, 3, 0.5, 200, 20.0
NOISE = 0.7  # query = a stored item plus noise of this norm (then normalised): a similar, not equal, situation


def unit(x: np.ndarray) -> np.ndarray:
    return (x / np.linalg.norm(x, axis=1, keepdims=True)).astype(np.float32)


def tiny_png() -> bytes:
    from codrive_cli.render import encode_png

    return encode_png(np.zeros((120, 160, 3), dtype=np.uint8))


def bench(n: int, root: Path, rng: np.random.Generator) -> dict:
    images, texts = unit(rng.normal(size=(n, IMAGE_DIM))), unit(rng.normal(size=(n, TEXT_DIM)))
    items = [MemoryItem(human=f"situation {i}", ai="####[[0, 1]]", parsed=((0, 1),), kind="seed", id=f"i{i}")
             for i in range(n)]
    store = MemoryStore(root / f"n{n}")
    start = time.perf_counter()
    store.add("bench", items, images, texts, [tiny_png()] * n)
    insert_s = time.perf_counter() - start
    picks = rng.integers(0, n, QUERIES)
    q_img = unit(images[picks] + NOISE * rng.normal(size=(QUERIES, IMAGE_DIM)) / np.sqrt(IMAGE_DIM))
    q_txt = unit(texts[picks] + NOISE * rng.normal(size=(QUERIES, TEXT_DIM)) / np.sqrt(TEXT_DIM))
    store.query("bench", q_img[0], q_txt[0], K, OMEGA)  # warm up
    times, hits, planted = [], 0, 0
    for qi, qt, pick in zip(q_img, q_txt, picks):
        t0 = time.perf_counter()
        found = store.query("bench", qi, qt, K, OMEGA)
        times.append((time.perf_counter() - t0) * 1e3)
        exact = np.argsort(-(OMEGA * images @ qi + (1 - OMEGA) * texts @ qt))[:K]
        hits += len({f"i{j}" for j in exact} & {r.item.id for r in found})
        planted += found[0].item.id == f"i{pick}"
    t0 = time.perf_counter()
    for qi, qt in zip(q_img, q_txt):
        np.argpartition(-(OMEGA * images @ qi + (1 - OMEGA) * texts @ qt), K)[:K]
    exact_ms = (time.perf_counter() - t0) * 1e3 / QUERIES
    times = np.array(times)
    return {"n": n, "insert_s": insert_s, "p50": np.median(times), "p95": np.quantile(times, 0.95),
            "mean": times.mean(), "exact": exact_ms, "recall": hits / (K * QUERIES),
            "planted": planted / QUERIES}


def embed_query_ms() -> tuple[float, float]:
    from codrive_cli.config.schema import Memory
    from codrive_cli.memory.embedders import make_embedder

    embedder = make_embedder(Memory())
    from codrive_cli.memory.descriptor import bev_descriptor

    image = np.full((1024, 1024, 3), 30, dtype=np.uint8)
    text = "Free vehicles (20): ... " * 40
    embedder.embed_texts([text])
    t0 = time.perf_counter()
    for _ in range(10):
        embedder.embed_texts([text])
    text_ms = (time.perf_counter() - t0) * 100
    t0 = time.perf_counter()
    for _ in range(10):
        bev_descriptor(image)
    return text_ms, (time.perf_counter() - t0) * 100


def main() -> None:
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(prefix="codrive-bench-memory-") as tmp:
        rows = [bench(n, Path(tmp), rng) for n in (1_000, 10_000)]
    print(f"{'items':>7} {'insert [s]':>10} {'query p50':>10} {'p95':>8} {'mean':>8} {'exact numpy':>12} "
          f"{'store/exact':>11} {'recall@3':>9} {'planted 1st':>11} {'p95 <= 20 ms':>12}")
    for r in rows:
        print(f"{r['n']:>7,} {r['insert_s']:>10.1f} {r['p50']:>8.2f}ms {r['p95']:>6.2f}ms {r['mean']:>6.2f}ms "
              f"{r['exact']:>10.2f}ms {r['mean'] / r['exact']:>10.1f}x {r['recall']:>9.3f} {r['planted']:>11.3f} "
              f"{'yes' if r['p95'] <= TARGET_MS else 'NO':>12}")
    text_ms, image_ms = embed_query_ms()
    print(f"\nembedding one query (offline embedder): text (MiniLM) {text_ms:.1f} ms, "
          f"BEV descriptor (1024x1024) {image_ms:.1f} ms")


if __name__ == "__main__":
    main()
