"""The Chroma store: exact omega-weighted ranking, persistence across processes, our embeddings only."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from codrive_cli.memory.items import MemoryItem
from codrive_cli.memory.store import MemoryStore

SPACE = "test-space"


def unit(rows):
    rows = np.asarray(rows, dtype=np.float32)
    return rows / np.linalg.norm(rows, axis=1, keepdims=True)


def items(n, prefix="item"):
    return [MemoryItem(id=f"{prefix}{i}", human=f"situation {i}", ai=f"####[[{i}, {i}]]", parsed=((i, i),),
                       kind="seed", t=float(i)) for i in range(n)]


def angles(a):
    return unit(np.column_stack((np.cos(a), np.sin(a))))


def test_a_planted_item_is_retrieved_first(tmp_path):
    rng = np.random.default_rng(0)
    store = MemoryStore(tmp_path)
    images, texts = unit(rng.normal(size=(200, 16))), unit(rng.normal(size=(200, 8)))
    store.add(SPACE, items(200), images, texts, [None] * 200)
    query_image = unit(images[137:138] + 0.05 * rng.normal(size=(1, 16)))[0]
    query_text = unit(texts[137:138] + 0.05 * rng.normal(size=(1, 8)))[0]
    best = store.query(SPACE, query_image, query_text, k=3, omega=0.5)
    assert best[0].item.id == "item137" and best[0].score > 0.95 > best[1].score
    assert best[0].item.parsed == ((137, 137),) and best[0].item.human == "situation 137"


def test_omega_one_and_zero_reduce_to_image_only_and_text_only_ranking(tmp_path):
    # image angles rank items 0 < 1 < 2 < 3 < 4 away from the query; text angles rank them the other way round
    image_angles = np.radians([0, 10, 20, 30, 40])
    text_angles = np.radians([80, 60, 40, 20, 0])
    store = MemoryStore(tmp_path)
    store.add(SPACE, items(5), angles(image_angles), angles(text_angles), [None] * 5)
    q = angles(np.array([0.0]))[0]
    by_image = store.query(SPACE, q, q, k=5, omega=1.0)
    by_text = store.query(SPACE, q, q, k=5, omega=0.0)
    assert [r.item.id for r in by_image] == [f"item{i}" for i in range(5)]
    assert [r.item.id for r in by_text] == [f"item{i}" for i in reversed(range(5))]
    assert [r.score for r in by_image] == pytest.approx(np.cos(image_angles), abs=1e-6)
    half = store.query(SPACE, q, q, k=5, omega=0.25)
    expected = 0.25 * np.cos(image_angles) + 0.75 * np.cos(text_angles)
    assert [r.item.id for r in half] == [f"item{i}" for i in np.argsort(-expected, kind="stable")]
    assert [r.score for r in half] == pytest.approx(np.sort(expected)[::-1], abs=1e-6)
    assert all(r.image_similarity == pytest.approx(np.cos(a), abs=1e-6)
               for r, a in zip(by_image, image_angles))


WRITER = """
import numpy as np
from codrive_cli.memory.items import MemoryItem
from codrive_cli.memory.store import MemoryStore
store = MemoryStore({path!r})
item = MemoryItem(id={item_id!r}, human="from another process", ai="####[[1, 2]]", parsed=((1, 2),), kind="seed")
store.add("test-space", [item], np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]), [b"png bytes"])
print(store.count("test-space"))
"""


def test_the_store_persists_across_processes(tmp_path):
    def write(item_id):
        code = textwrap.dedent(WRITER.format(path=str(tmp_path), item_id=item_id))
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert write("first").strip() == "1"
    store = MemoryStore(tmp_path)
    (found,) = store.query(SPACE, np.array([1.0, 0.0]), np.array([0.0, 1.0]), k=5, omega=0.5)
    assert found.item.id == "first" and found.image_png == b"png bytes" and found.score == pytest.approx(1.0)
    assert write("second").strip() == "2"
    assert sorted(i.id for i in MemoryStore(tmp_path).items(SPACE)) == ["first", "second"]


def test_spaces_are_separate_and_can_be_deleted_with_their_images(tmp_path):
    store = MemoryStore(tmp_path)
    store.add("a", items(2, "a"), angles([0.0, 1.0]), angles([0.0, 1.0]), [b"x", b"y"])
    store.add("b", items(1, "b"), unit([[1.0, 0.0, 0.0]]), unit([[1.0, 0.0]]), [b"z"])
    assert store.spaces() == ["a", "b"] and store.count("a") == 2 and store.count("b") == 1
    with pytest.raises(ValueError, match="size"):
        store.add("a", items(1, "c"), unit([[1.0, 0.0, 0.0]]), unit([[1.0, 0.0]]), [None])
    assert store.delete_space("a") == 2
    assert store.spaces() == ["b"] and sorted(p.name for p in store.images_dir.iterdir()) == ["b0.png"]
    assert store.clear() == 1 and store.spaces() == [] and not store.images_dir.exists()


@pytest.mark.filterwarnings("ignore:legacy embedding function config:DeprecationWarning")
def test_chroma_never_embeds_by_itself(tmp_path):
    store = MemoryStore(tmp_path)
    store.add(SPACE, items(1), angles([0.0]), angles([0.0]), [None])
    collection = store.client.get_collection("codrive-" + SPACE, embedding_function=None)
    with pytest.raises(ValueError, match="embedding function"):
        collection.add(ids=["raw"], documents=["text without vectors"])
    assert collection.count() == 1
