"""Request hashes, the replay store over a sweep's results, the answer cache and the sweep's cost ledger."""

import json

from codrive_cli.vlm.exchanges import (AnswerCache, AnswerLog, ReplayStore, SweepLedger, image_hashes,
                                       request_hash, without_images)
from codrive_cli.vlm.prompts import user_message
from vlm_situation import vlm_scenario

MESSAGES = [{"role": "system", "content": "You dispatch."}, user_message("Time: 0 s.", b"\x89PNG-one")]


def test_the_hash_covers_what_shapes_the_answer_and_nothing_else():
    cfg = vlm_scenario().vlm
    base = request_hash(cfg, MESSAGES)
    same = [cfg.model_copy(update=u) for u in ({"api_base": "http://elsewhere/v1"}, {"timeout_s": 5.0},
                                               {"retries": 7}, {"max_cost_usd": 1.0}, {"input_cost_per_token": 1e-6},
                                               {"cache": "some/cache"}, {"replay_missing": "fallback"})]
    assert all(request_hash(c, MESSAGES) == base for c in same)
    changed = [cfg.model_copy(update=u) for u in ({"model": "openai/other"}, {"temperature": 0.5},
                                                  {"max_tokens": 10}, {"extra": {"top_p": 0.9}})]
    assert len({request_hash(c, MESSAGES) for c in changed} | {base}) == len(changed) + 1
    other_image = [MESSAGES[0], user_message("Time: 0 s.", b"\x89PNG-two")]
    assert request_hash(cfg, other_image) != base
    assert request_hash(cfg, without_images(MESSAGES)) != base


def test_images_are_named_by_their_hash_and_can_be_stripped():
    (digest,) = image_hashes(MESSAGES)
    assert len(digest) == 64 and image_hashes(without_images(MESSAGES)) == []
    assert without_images(MESSAGES)[1]["content"] == [{"type": "text", "text": "Time: 0 s."}]


def test_replay_over_a_sweep_gives_identical_requests_their_answers_in_order(tmp_path):
    for run, texts in (("run-a", ["first", "second"]), ("run-b", ["third"])):
        log = AnswerLog(tmp_path / "sweep" / run, "dispatch")
        for text in texts:
            log.append({"hash": "h1", "text": text, "source": "provider"})
    AnswerLog(tmp_path / "sweep" / "run-b", "grouping").append({"hash": "h2", "text": "####[]"})
    with (tmp_path / "sweep" / "run-b" / "answers" / "grouping.jsonl").open("a") as cut:
        cut.write('{"hash": "h3", "te')  # a line cut by a crash is skipped
    store = ReplayStore(tmp_path / "sweep")
    assert len(store) == 4
    assert [store.take("h1")["text"] for _ in range(4)] == ["first", "second", "third", "third"]  # the last repeats
    assert store.take("h2")["text"] == "####[]" and store.take("h3") is None


def test_the_cache_round_trips_and_the_ledger_sums_what_every_run_paid(tmp_path):
    cache = AnswerCache(tmp_path / "cache")
    assert cache.get("ab" * 32) is None
    cache.put("ab" * 32, {"text": "####[]", "cost_usd": 0.01})
    assert cache.get("ab" * 32) == {"text": "####[]", "cost_usd": 0.01}
    assert (tmp_path / "cache" / "ab" / f"{'ab' * 32}.json").is_file()
    ledger = SweepLedger(tmp_path / "ledger.txt", 1.0)
    assert ledger.spent() == 0.0
    for usd in (0.25, 0.5, 0.0):
        ledger.add(usd)
    assert ledger.spent() == 0.75 and json.loads("[" + ",".join(ledger.path.read_text().split()) + "]") == [0.25, 0.5]
