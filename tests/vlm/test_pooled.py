"""The VLM dispatcher for pooled service: `####[[vehicle, request, ...], ...]` answers become schedules checked
against capacity, max wait and detour; every bad answer falls back to `insertion` with the reason."""

import re

import pytest

from codrive_cli.config import validate
from codrive_cli.dispatch.registry import make_dispatcher
from codrive_cli.sim.episode import run_episode
from codrive_cli.sim.world import build_world
from codrive_cli.vlm.answer import AnswerError, parse_pooled
from codrive_cli.vlm.pooled import PooledVLMDispatcher
from codrive_cli.vlm.stub_server import image_urls, last_user_text
from support import tiny_scenario


def scenario(tmp_path, reply=None, capacity=2, **sections):
    vlm = {"model": "openai/stub", "api_key_env": None, "retries": 0, "image_px": [480, 360],
           **({"extra": {"mock_response": reply}} if reply is not None else {}), **sections.pop("vlm", {})}
    return validate(tiny_scenario(fleet={"size": 3, "capacity": capacity}, dispatcher={"name": "vlm"}, vlm=vlm,
                                  output={"record": False, "dir": str(tmp_path)}, **sections))


def world_at(sc, t=0.0):
    world = build_world(sc)
    world.requests.spawn_until(t)
    return world


@pytest.mark.parametrize("reply, parsed", [
    ("####[[0, 1, 2], [1, 3]]", [[0, 1, 2], [1, 3]]),
    ("####[[V0, R1]]", [[0, 1]]),
    ("####[2, 5, 6]", [[2, 5, 6]]),
    ("Nothing now.\n####[]", []),
])
def test_pooled_answers_parse(reply, parsed):
    assert parse_pooled(reply) == parsed


@pytest.mark.parametrize("reply", ["####[[3]]", "####[[0, [1]]]", "no answer"])
def test_malformed_pooled_answers_raise(reply):
    with pytest.raises(AnswerError):
        parse_pooled(reply)


def test_a_pooled_answer_becomes_the_vehicles_schedule_and_the_prompt_shows_seats(tmp_path):
    sc = scenario(tmp_path, "Both on V0.\n####[[0, 1, 2]]")
    dispatcher = make_dispatcher("vlm", sc, tmp_path)
    assert isinstance(dispatcher, PooledVLMDispatcher) and dispatcher.pooled
    decision = dispatcher.decide_pooled(world_at(sc), 0.0)
    assert decision.policy == "vlm" and decision.fallback_reason is None and decision.pairs == ((0, 1), (0, 2))
    stops = decision.schedules[0]
    assert sorted(stops) == [(1, 0), (1, 1), (2, 0), (2, 1)]   # both pickups and drop-offs, nobody else's
    assert stops.index((1, 0)) < stops.index((1, 1)) and stops.index((2, 0)) < stops.index((2, 1))
    human = decision.record["messages"][1]["content"]
    assert "onboard 0/2, next stops: none" in human and "- R3: (" in human and "1 passenger" in human
    assert "up to 2 passengers" in decision.record["messages"][0]["content"]


@pytest.mark.parametrize("reply, why", [
    ("####[[0, 1]]", "vehicle 0 cannot take request 1: capacity"),   # a party of three, two seats
    ("####[[0, 9]]", "request 9 is unknown, not waiting or listed twice"),
    ("####[[0, 1], [0, 2]]", "vehicle 0 is unknown, scripted or listed twice"),
    ("####[[7, 1]]", "vehicle 7 is unknown"),
    ("I would pool them.", "malformed answer"),
])
def test_infeasible_answers_fall_back_to_insertion_with_the_reason(tmp_path, reply, why):
    sc = scenario(tmp_path, reply)
    world = world_at(sc)
    world.requests.party_size[1] = 3   # as a trip table's passenger count would give
    decision = make_dispatcher("vlm", sc, tmp_path).decide_pooled(world, 0.0)
    assert decision.policy == "insertion" and why in decision.fallback_reason
    assert decision.record["fallback_reason"] == decision.fallback_reason and decision.schedules


def test_a_request_past_max_wait_is_rejected(tmp_path):
    sc = scenario(tmp_path, "####[[0, 0]]", requests={"model": "paper", "total": 8, "per_period": [1, 1],
                                                      "origin_distance": [15, 200]}, service={"max_wait_s": 5.0})
    world = world_at(sc, 12.0)           # R0..R3 appeared at t = 0, one more at t = 10
    decision = make_dispatcher("vlm", sc, tmp_path).decide_pooled(world, 12.0)
    assert "request 0 has waited longer than max_wait_s=5 s" in decision.fallback_reason
    assert "- R0:" not in decision.record["messages"][1]["content"]   # nor is it offered in the prompt


def first_vehicle_takes_first_request(body):
    text = last_user_text(body)
    vehicles, requests = re.findall(r"^- V(\d+):", text, re.M), re.findall(r"^- R(\d+):", text, re.M)
    return f"####[[{vehicles[0]}, {requests[0]}]]" if vehicles and requests else "####[]"


def test_a_pooled_vlm_episode_against_the_stub(tmp_path, stub):
    server = stub(first_vehicle_takes_first_request)
    result = run_episode(scenario(tmp_path, vlm={"api_base": server.api_base, "model": "hosted_vllm/stub"}))
    assert result.summary["status"] == "finished" and len(server.requests) >= 2
    body = server.requests[0]
    assert len(image_urls(body)) == 1 and "onboard 0/2" in last_user_text(body)
    lines = (result.run_dir / "decisions.jsonl").read_text().splitlines()
    assert any('"policy": "vlm"' in line and '"fallback_reason": null' in line for line in lines)
