"""Memory end to end: seeding from optimal episodes, a memory-backed VLM episode against the local stub,
and the `codrive memory` commands. Nothing may connect beyond the loopback interface."""

import json

from typer.testing import CliRunner

from codrive_cli.config import validate
from codrive_cli.cli import memory_ops
from codrive_cli.cli.memory import memory_app
from codrive_cli.memory.snapshot import load_snapshot, memory_fingerprint, run_items
from codrive_cli.sim.episode import run_episode
from codrive_cli.vlm.stub_server import image_urls, reverse_order_reply
from support import tiny_scenario


def scenario(tmp_path, api_base="http://127.0.0.1:9/v1", **memory):
    return validate(tiny_scenario(
        dispatcher={"name": "vlm"},
        vlm={"model": "hosted_vllm/stub", "api_base": api_base, "api_key_env": None, "retries": 0,
             "image_px": [320, 240]},
        memory={"enabled": True, "path": str(tmp_path / "memory_db"), "k": 2, **memory},
        output={"record": False, "dir": str(tmp_path / "results")}))


def test_seeded_memory_reaches_the_prompts_without_leaving_the_machine(tmp_path, stub, no_internet):
    report = memory_ops.seed(scenario(tmp_path), episodes=2)
    assert report["added"] >= 2 and report["space"] == "offline-v1"
    seeded = memory_ops.list_items(tmp_path / "memory_db", limit=100)
    assert {row["kind"] for row in seeded} == {"seed"} and all(row["pairs"] for row in seeded)

    server = stub(reverse_order_reply)
    result = run_episode(scenario(tmp_path, server.api_base).model_copy(update={"seed": 7}))
    assert (result.run_dir / "summary.json").is_file() and result.summary["fallbacks"] == 0
    body = server.requests[0]
    roles = [m["role"] for m in body["messages"]]
    assert roles == ["system", "user", "assistant", "user", "assistant", "user"]  # two few-shot pairs, then now
    shots = [m["content"] for m in body["messages"][2:5:2]]
    assert all(s.rstrip().endswith("]]") and "####[[" in s for s in shots)  # annotated seed answers
    assert len(image_urls(body)) == 3  # each example brings its BEV
    assert "Past situation (similarity" in body["messages"][1]["content"][0]["text"]
    record = json.loads((result.run_dir / "dialogues.jsonl").read_text().splitlines()[0])
    seeded_ids = {row["id"] for row in seeded}
    assert len(record["retrieved"]) == 2 and {r["id"] for r in record["retrieved"]} <= seeded_ids
    assert [m["role"] for m in record["messages"]] == ["system", "memory", "memory", "user"]
    assert no_internet == []


def test_memory_commands(tmp_path, write_scenario, no_internet):
    data = tiny_scenario(memory={"path": str(tmp_path / "db")}, output={"record": False})
    path = write_scenario(data)
    runner = CliRunner()
    seeded = runner.invoke(memory_app, ["seed", str(path), "--episodes", "1"])
    assert seeded.exit_code == 0, seeded.output
    assert "added" in seeded.output and "offline-v1" in seeded.output
    db = str(tmp_path / "db")
    stats = memory_ops.stats(tmp_path / "db")
    n = stats["spaces"]["offline-v1"]["items"]
    assert n >= 1 and stats["images"] == n and stats["spaces"]["offline-v1"]["by_kind"] == {"seed": n}
    listed = runner.invoke(memory_app, ["list", "--path", db])
    assert listed.exit_code == 0 and "seed" in listed.output
    assert runner.invoke(memory_app, ["stats", "--path", db]).exit_code == 0
    exported = runner.invoke(memory_app, ["export", str(tmp_path / "out"), "--path", db])
    assert exported.exit_code == 0
    rows = [json.loads(line) for line in (tmp_path / "out" / "items.jsonl").read_text().splitlines()]
    assert len(rows) == n and all((tmp_path / "out" / row["image"]).is_file() for row in rows)
    assert all(row["ai"].endswith(json.dumps(row["parsed"])) for row in rows)
    refused = runner.invoke(memory_app, ["clear", "--path", db], input="n\n")
    assert refused.exit_code != 0 and memory_ops.stats(tmp_path / "db")["spaces"]["offline-v1"]["items"] == n
    cleared = runner.invoke(memory_app, ["clear", "--path", db, "--yes"])
    assert cleared.exit_code == 0 and f"removed {n} items" in cleared.output
    assert memory_ops.stats(tmp_path / "db")["spaces"] == {} and no_internet == []


def test_runs_learn_into_their_own_folder_and_merge_folds_it_in(tmp_path, stub, no_internet):
    # Reverse-order pairing is valid but far from optimal: the episode's outcomes must trigger reflections.
    memory_ops.seed(scenario(tmp_path), episodes=1)
    store = tmp_path / "memory_db"
    before = load_snapshot(store)
    server = stub(reverse_order_reply)
    sc = scenario(tmp_path, server.api_base, reflect_with="rule").model_copy(update={"seed": 3})
    first = run_episode(sc)
    assert first.summary["reflections"] > 0
    dialogues = [json.loads(line) for line in (first.run_dir / "dialogues.jsonl").read_text().splitlines()]
    assert sum(d["kind"] == "reflection" for d in dialogues) == first.summary["reflections"]

    # The shared store is untouched; the reflections sit in the run's folder, with their images.
    assert load_snapshot(store).fingerprint == before.fingerprint and before.fingerprint is not None
    assert {row["kind"] for row in memory_ops.list_items(store, limit=1000)} == {"seed"}
    learned = run_items(first.run_dir)
    assert [item.kind for _, item, *_ in learned] == ["reflection"] * first.summary["reflections"]
    assert all(png is not None for *_, png in learned)

    merged = CliRunner().invoke(memory_app, ["merge", str(tmp_path / "results"), "--path", str(store)])
    assert merged.exit_code == 0, merged.output
    assert f"merged {len(learned)} items from 1 runs" in merged.output
    stored = {row["id"]: row["kind"] for row in memory_ops.list_items(store, limit=1000)}
    assert {item.id for _, item, *_ in learned} <= {i for i, kind in stored.items() if kind == "reflection"}
    again = CliRunner().invoke(memory_app, ["merge", str(tmp_path / "results"), "--path", str(store)])
    assert f"merged 0 items from 1 runs" in again.output
    assert len(memory_ops.list_items(store, limit=1000)) == len(stored)

    # Another memory content, another run id: the same scenario does not reuse the first run's folder.
    assert load_snapshot(store).fingerprint != before.fingerprint
    assert memory_fingerprint(sc) == load_snapshot(store).fingerprint
    second = run_episode(sc)
    assert second.run_dir.name != first.run_dir.name and second.run_dir.parent == first.run_dir.parent
    retrieved = {r["id"] for line in (second.run_dir / "dialogues.jsonl").read_text().splitlines()
                 for r in json.loads(line).get("retrieved", [])}
    assert retrieved & {item.id for _, item, *_ in learned}  # the merged reflections are now recalled
    assert no_internet == []
