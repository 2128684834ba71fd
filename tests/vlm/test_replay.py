"""Recorded answers: every exchange is stored with its request hash; `vlm.replay` answers from the records with
the provider gone, reproducing the episode exactly; missing records stop or fall back; `vlm.cache` pays once."""

import itertools
import json

import pandas as pd
import pytest

from codrive_cli.sim.episode import run_episode
from codrive_cli.vlm.client import ReplayMissError
from codrive_cli.vlm.exchanges import read_records
from codrive_cli.vlm.stub_server import StubReply, reverse_order_reply
from vlm_situation import vlm_scenario

# wall-clock measurements and the run's own names differ between any two runs
VOLATILE = {"run_id", "scenario_hash", "wall_time_s", "realtime_factor", "dispatch_time_ms_mean",
            "plan_time_ms_median", "plan_time_ms_p95", "recording"}


def changing_answers():
    """A model whose answers depend on its history: wait, one pair, wait, a server error (the fallback assigns the
    rest), then unusable answers. A fresh run against another model would differ; a replay must not."""
    turn = itertools.count()

    def reply(body):
        k = next(turn)
        if k == 1:
            pairs = json.loads(reverse_order_reply(body).split("####")[1])
            return "Only the first.\n####" + json.dumps(pairs[:1])
        return ["Nobody yet.\n####[]", None, "Still waiting.\n####[]", StubReply(status=500)][k] if k < 4 \
            else "I am not sure."

    return reply


def lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def metrics(summary):
    """The summary without wall-clock measurements (names with time, wall_ or _ms), the run's own names and the
    provider accounting (vlm_*: a replay pays nothing and replays every answer, by design)."""
    return {k: v for k, v in summary.items()
            if k not in VOLATILE and "time" not in k and not k.startswith(("wall_", "vlm_")) and not k.endswith("_ms")}


def test_an_episode_replayed_from_its_records_with_the_stub_stopped_is_identical(tmp_path, stub, canary_key):
    server = stub(changing_answers())
    original = run_episode(vlm_scenario(tmp_path / "original", api_base=server.api_base))
    calls = len(server.requests)
    server.close()
    records = read_records(original.run_dir)
    assert len(records) == calls >= 4 and {r["source"] for r in records} == {"provider"}
    assert all(len(r["hash"]) == 64 and r["kind"] == "dispatch" and len(r["images"]) == 1 for r in records)
    assert sum(r["error"] is not None for r in records) >= 1  # the server errors are recorded too

    replay = vlm_scenario(tmp_path / "replay", api_base=server.api_base, replay=str(original.run_dir))
    replayed = run_episode(replay)
    assert replayed.run_dir != original.run_dir  # its own folder: the records it reads stay untouched
    assert metrics(replayed.summary) == metrics(original.summary)
    assert original.summary["fallbacks"] >= 1 and replayed.summary["fallbacks"] == original.summary["fallbacks"]
    keep = ("t", "policy", "pairs", "fallback_reason")
    assert [{k: d[k] for k in keep} for d in lines(replayed.run_dir / "decisions.jsonl")] == \
        [{k: d[k] for k in keep} for d in lines(original.run_dir / "decisions.jsonl")]
    pd.testing.assert_frame_equal(pd.read_parquet(replayed.run_dir / "requests.parquet"),
                                  pd.read_parquet(original.run_dir / "requests.parquet"))
    again = read_records(replayed.run_dir)
    assert [r["hash"] for r in again] == [r["hash"] for r in records] and {r["source"] for r in again} == {"replay"}
    dialogues = lines(replayed.run_dir / "dialogues.jsonl")
    assert {d["request_hash"] for d in dialogues if d.get("request_hash")} <= {r["hash"] for r in records}


def test_a_missing_record_stops_the_episode_or_falls_back_as_chosen(tmp_path, stub, canary_key):
    empty = tmp_path / "no_records"
    empty.mkdir()
    with pytest.raises(ReplayMissError, match="no recorded answer"):
        run_episode(vlm_scenario(tmp_path / "a", replay=str(empty)))
    result = run_episode(vlm_scenario(tmp_path / "b", replay=str(empty), replay_missing="fallback"))
    decisions = lines(result.run_dir / "decisions.jsonl")
    assert decisions and all("no recorded answer for request" in d["fallback_reason"] for d in decisions)
    assert result.summary["fallbacks"] == len(decisions) and result.summary["response_rate"] > 0


def test_the_cache_pays_each_identical_request_once_across_runs(tmp_path, stub, canary_key):
    server = stub(reverse_order_reply)
    cache = tmp_path / "cache"
    first = run_episode(vlm_scenario(tmp_path / "first", api_base=server.api_base, cache=str(cache)))
    paid = len(server.requests)
    second = run_episode(vlm_scenario(tmp_path / "second", api_base=server.api_base, cache=str(cache)))
    assert len(server.requests) == paid >= 1  # every answer of the identical second run came from the cache
    assert metrics(second.summary) == metrics(first.summary)
    assert {r["source"] for r in read_records(second.run_dir)} == {"cache"}
    assert len(list(cache.rglob("*.json"))) == len({r["hash"] for r in read_records(first.run_dir)})
