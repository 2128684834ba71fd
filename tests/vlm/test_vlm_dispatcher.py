"""The VLM dispatcher on a hand-made situation: valid answers are used, every kind of bad answer or provider
failure falls back to Distance First with the reason recorded, and no record ever holds the key."""

import base64
import json
import re

import numpy as np
import pytest

from codrive_cli.render.bev import decode_png
from codrive_cli.vlm.dispatcher import make_vlm_dispatcher
from codrive_cli.vlm.stub_server import StubReply, image_urls, last_user_text
from vlm_situation import CANARY, DISTANCE_FIRST, KEY_ENV, make_context, vlm_scenario


def mocked(tmp_path, reply: str, **vlm):
    """A dispatcher whose model answers `reply` through litellm's mock_response (no HTTP)."""
    return make_vlm_dispatcher(vlm_scenario(extra={"mock_response": reply}, **vlm), tmp_path)


def test_a_valid_answer_becomes_the_decision_with_a_full_record(tmp_path):
    decision = mocked(tmp_path, "V1 is behind R5, V0 is closest to R9.\n####[[1, 5], [0, 9]]",
                      model="openai/gpt-4o").decide(make_context())
    assert decision.pairs == ((1, 5), (0, 9)) and decision.policy == "vlm" and decision.fallback_reason is None
    record = decision.record
    assert record["parsed"] == [[1, 5], [0, 9]] and record["answer"].endswith("####[[1, 5], [0, 9]]")
    assert [m["role"] for m in record["messages"]] == ["system", "user"]
    assert record["usage"]["prompt_tokens"] > 0 and record["usage"]["completion_tokens"] > 0
    assert record["latency_s"] >= 0 and record["cost_usd"] is not None and record["cost_usd"] > 0  # gpt-4o is priced
    assert record["hint"] == [list(p) for p in DISTANCE_FIRST]
    json.dumps(record)  # serialisable as is


BAD_ANSWERS = [
    ("", "empty"),
    ("I would send vehicle 1 to request 5 and vehicle 0 to request 9.", "delimiter"),
    ('Here is the JSON: {"assignments": [[1, 5], [0, 9]]} hope it helps', "delimiter"),
    ("[[1, 5], [0, 9]]", "delimiter"),
    ("Answer: ####", "no list"),
    ('#### {"pairs": [[1, 5]]}', "no list"),
    ("####[[1, 5], [0, 9]", "unbalanced"),
    ("####[[1.0, 5.0]]", "integer"),
    ("####[[1, 5, 9]]", "pair"),
    ("x" * 1_000_000, "delimiter"),
    ("#" * 1_000_000, "no list"),
    ("####" + "[" * 100_000 + "]" * 100_000, "nested"),
    ("####[[8, 5]]", "vehicle 8 is unknown or busy"),
    ("####[[3, 5]]", "vehicle 3 is unknown or busy"),        # vehicle 3 is driving to a pickup
    ("####[[-1, 5]]", "vehicle -1 is unknown or busy"),
    ("####[[5, 1]]", "vehicle 5 is unknown or busy"),       # ids swapped
    ("####[[0, 6]]", "request 6 is unknown or already assigned"),
    ("####[[0, 4]]", "request 4 is unknown or already assigned"),
    ("####[[1, 5], [1, 7]]", "duplicate"),
    ("####[[1, 5], [2, 5]]", "duplicate"),
    ("####[[V1, R5], [V1, R9]]", "duplicate"),
]


@pytest.mark.parametrize("reply, why", BAD_ANSWERS, ids=[f"{i}-{w[:12]}" for i, (_, w) in enumerate(BAD_ANSWERS)])
def test_bad_answers_fall_back_to_distance_first_with_the_reason(tmp_path, reply, why):
    decision = mocked(tmp_path, reply).decide(make_context())
    assert decision.pairs == DISTANCE_FIRST and decision.policy == "distance_first"
    assert why in decision.fallback_reason and decision.record["fallback_reason"] == decision.fallback_reason
    assert len(decision.record["answer"]) <= 20_100  # a 1 MB answer is cut in the record


def test_unreachable_pairs_are_rejected(tmp_path):
    distance = make_context().distance.copy()
    distance[0, 2] = np.inf  # V0 cannot reach R9
    decision = mocked(tmp_path, "####[[0, 9]]").decide(make_context(distance=distance))
    assert "request 9 is unreachable from vehicle 0" in decision.fallback_reason
    assert decision.pairs == ((1, 5), (2, 7))  # Distance First never uses an unreachable pair


def test_an_empty_assignment_is_a_valid_answer(tmp_path):
    decision = mocked(tmp_path, "Nothing to do.\n####[]").decide(make_context())
    assert decision.pairs == () and decision.fallback_reason is None and decision.policy == "vlm"


def test_the_stub_receives_image_and_distance_matrix_and_the_key_read_at_call_time(tmp_path, stub, monkeypatch):
    server = stub(["####[[2, 7]]"])
    dispatcher = make_vlm_dispatcher(vlm_scenario(tmp_path, api_base=server.api_base), tmp_path)
    monkeypatch.setenv(KEY_ENV, CANARY)  # set after construction: read at call time
    decision = dispatcher.decide(make_context())
    assert decision.pairs == ((2, 7),) and decision.policy == "vlm"
    body = server.requests[0]
    assert body["model"] == "stub" and body["temperature"] == 0.0 and body["max_tokens"] == 2048
    (url,) = image_urls(body)
    assert url.startswith("data:image/png;base64,")
    assert decode_png(base64.b64decode(url.split(",", 1)[1])).shape == (240, 320, 3)
    text = last_user_text(body)
    assert re.search(r"V0\s+25\s+20\s+60\n", text) and re.search(r"V1\s+5\s+40\s+40\n", text)
    assert "R7: (-20.0, 0.0), waiting 45 (overdue)" in text
    assert server.headers[0].get("authorization") == f"Bearer {CANARY}"
    assert CANARY not in json.dumps(decision.record)
    saved = tmp_path / decision.record["images"][0]
    assert decision.record["images"] == ["images/dispatch_0001_t00012.0.png"] and saved.is_file()
    assert base64.b64decode(url.split(",", 1)[1]) == saved.read_bytes()  # the image saved is the image sent


TRANSPORT_FAILURES = [
    ([StubReply(hold=True)], {"timeout_s": 0.5}, "Timeout"),
    ([StubReply(status=500)] * 3, {"retries": 2}, "HTTP 500"),
    ([StubReply(status=429)] * 3, {"retries": 2}, "HTTP 429"),
    ([StubReply(status=400, content="bad request")], {"retries": 2}, "HTTP 400"),
]


@pytest.mark.parametrize("script, vlm, why", TRANSPORT_FAILURES, ids=[f[2] for f in TRANSPORT_FAILURES])
def test_provider_failures_fall_back_after_the_retries(tmp_path, stub, canary_key, script, vlm, why):
    server = stub(script)
    decision = make_vlm_dispatcher(vlm_scenario(api_base=server.api_base, **vlm), tmp_path).decide(make_context())
    assert decision.pairs == DISTANCE_FIRST and why in decision.fallback_reason
    expected_attempts = 1 + vlm.get("retries", 0) if why != "HTTP 400" else 1  # a bad request is not retried
    assert len(server.requests) == expected_attempts


def test_a_retry_after_a_server_error_uses_the_second_answer(tmp_path, stub, canary_key):
    server = stub([StubReply(status=500), StubReply(status=429), "####[[0, 9]]"])
    decision = make_vlm_dispatcher(vlm_scenario(api_base=server.api_base, retries=2), tmp_path).decide(make_context())
    assert decision.pairs == ((0, 9),) and decision.record["attempts"] == 3 and decision.fallback_reason is None


def test_no_server_listening_falls_back(tmp_path, canary_key):
    decision = make_vlm_dispatcher(vlm_scenario(api_base="http://127.0.0.1:9/v1"), tmp_path).decide(make_context())
    assert decision.pairs == DISTANCE_FIRST and "model call failed" in decision.fallback_reason


def test_a_key_echoed_in_an_error_is_scrubbed(tmp_path, stub, canary_key):
    server = stub([StubReply(status=401, content=f"Incorrect API key provided: {CANARY}.")])
    decision = make_vlm_dispatcher(vlm_scenario(api_base=server.api_base), tmp_path).decide(make_context())
    assert "HTTP 401" in decision.fallback_reason and CANARY not in json.dumps(decision.record)


def test_images_are_not_saved_when_switched_off_and_templates_can_be_overridden(tmp_path):
    custom = tmp_path / "templates"
    custom.mkdir()
    (custom / "dispatch_system.md").write_text("You dispatch taxis. Wait limit $max_wait_s s.$memory_note\n")
    scenario = vlm_scenario(extra={"mock_response": "####[]"}, templates_dir=str(custom))
    scenario = scenario.model_copy(update={"output": scenario.output.model_copy(update={"save_images": False})})
    decision = make_vlm_dispatcher(scenario, tmp_path / "run").decide(make_context())
    assert decision.record["images"] == [] and not (tmp_path / "run" / "images").exists()
    assert decision.record["messages"][0]["content"] == "You dispatch taxis. Wait limit 40 s."


def test_the_hint_can_be_switched_off_and_stats_count_calls(tmp_path):
    dispatcher = mocked(tmp_path, "####[[1, 5]]", hint=False)
    decision = dispatcher.decide(make_context())
    assert decision.record["hint"] is None and "Distance-First" not in decision.record["messages"][1]["content"]
    dispatcher.client.cfg = dispatcher.cfg.model_copy(update={"extra": {"mock_response": "no answer"}})
    dispatcher.decide(make_context())
    assert dispatcher.stats() == {"vlm_calls": 2, "fallbacks": 1}
