"""Whole episodes with the `vlm` dispatcher against the local stub server (the real litellm HTTP path)."""

import base64
import itertools
import json

import pandas as pd

from codrive_cli.sim.episode import run_episode
from codrive_cli.vlm.answer import parse_pairs
from codrive_cli.vlm.stub_server import image_urls, last_user_text, reverse_order_reply
from vlm_situation import CANARY, vlm_scenario


def lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_episode_follows_the_stubs_answers(tmp_path, stub, canary_key):
    server = stub(reverse_order_reply)
    result = run_episode(vlm_scenario(tmp_path, api_base=server.api_base))
    run_dir = result.run_dir
    assert (run_dir / "summary.json").is_file() and result.summary["fallbacks"] == 0
    decisions = lines(run_dir / "decisions.jsonl")
    assert len(decisions) == len(server.requests) >= 1
    for body, decision in zip(server.requests, decisions):
        (url,) = image_urls(body)
        assert base64.b64decode(url.split(",", 1)[1])[:4] == b"\x89PNG"
        assert "Distance matrix [m] (euclidean distance" in last_user_text(body)
        assert decision["policy"] == "vlm" and decision["pairs"] == parse_pairs(reverse_order_reply(body))
    requests = pd.read_parquet(run_dir / "requests.parquet")
    assigned = {r: v for d in decisions for v, r in d["pairs"]}
    assert {int(r): int(v) for r, v in zip(requests["request_id"], requests["vehicle"]) if r in assigned} == assigned
    dialogues = lines(run_dir / "dialogues.jsonl")
    assert [d["kind"] for d in dialogues] == ["dispatch"] * len(decisions)
    assert all((run_dir / d["images"][0]).is_file() for d in dialogues)


BAD = ["no delimiter at all", "####[[99, 0]]", "####[[0, 0], [0, 1]]", "", "#" * 300_000, "####[[0.5, 1]]"]


def test_episode_completes_through_a_stream_of_bad_answers(tmp_path, stub, canary_key):
    replies = itertools.cycle(BAD)
    server = stub(lambda body: next(replies))
    scenario = vlm_scenario(tmp_path, api_base=server.api_base, fallback="fcfs")
    summary = run_episode(scenario).summary
    decisions = lines(tmp_path / summary["run_id"] / "decisions.jsonl")
    assert summary["fallbacks"] == len(decisions) == len(server.requests) >= 1
    assert all(d["policy"] == "fcfs" and d["fallback_reason"] for d in decisions)
    assert summary["response_rate"] > 0  # the fallback kept serving


def test_the_canary_key_appears_in_no_result_file(tmp_path, stub, canary_key):
    server = stub(reverse_order_reply)
    scenario = vlm_scenario(tmp_path, api_base=server.api_base)
    scenario = scenario.model_copy(update={
        "output": scenario.output.model_copy(update={"record": True}),
        "planner": scenario.planner.model_copy(update={"name": "admm", "grouping": "vlm"})})
    result = run_episode(scenario)
    assert all(h.get("authorization") == f"Bearer {CANARY}" for h in server.headers)  # the key was used
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert any(p.suffix == ".rrd" for p in files) and any(p.suffix == ".png" for p in files)
    kinds = {d["kind"] for d in lines(result.run_dir / "dialogues.jsonl")}
    assert kinds == {"dispatch", "grouping"}
    for path in files:
        assert CANARY.encode() not in path.read_bytes(), path
