"""The VLM grouping: answers merged by union-find with singletons kept; bad answers fall back to the rule."""

import json

import numpy as np
import pytest

from codrive_cli.planning.base import PlanningProblem
from codrive_cli.planning.grouping import RuleGrouping
from codrive_cli.vlm.grouping import VLMGrouping
from codrive_cli.vlm.stub_server import StubReply, image_urls, last_user_text
from vlm_situation import CANARY, make_context, vlm_scenario


def problem(H=20, dt=0.1, t_now=0.0):
    """Vehicles 10 and 11 nose to tail, 12 near 11, 13 far away; all at 8 m/s along +x."""
    xs = {10: 0.0, 11: 8.0, 12: 20.0, 13: 400.0}
    ids = np.array(sorted(xs))
    states = np.array([[xs[v], 0.0, 0.0, 8.0] for v in ids])
    t = np.arange(H + 1) * dt
    refs = np.stack([np.column_stack((s[0] + 8.0 * t, np.zeros(H + 1), np.zeros(H + 1), np.full(H + 1, 8.0)))
                     for s in states])
    return PlanningProblem(states=states, references=refs, vehicle_ids=ids, dt=dt, t=t_now)


def grouping(tmp_path, records, **vlm):
    network = make_context().world.network
    return VLMGrouping(vlm_scenario(tmp_path, **vlm), tmp_path, lambda t, r: records.append((t, r)), network=network)


def test_answers_are_merged_by_union_find_and_singletons_kept(tmp_path, stub, canary_key):
    server = stub(["10 and 11 are close, 11 and 12 too.\n####[[10, 11], [11, 12]]"])
    records = []
    groups = grouping(tmp_path, records, api_base=server.api_base).groups(problem())
    assert groups == [[10, 11, 12], [13]]
    (t, record), = records
    assert t == 0.0 and record["parsed"] == [[10, 11], [11, 12]] and record["groups"] == groups
    assert record["fallback_reason"] is None and (tmp_path / record["images"][0]).is_file()
    body = server.requests[0]
    assert len(image_urls(body)) == 1
    text = last_user_text(body)
    assert "- V11: (8.0, 0.0), heading 0, speed 8.0, reference speed 8.0, reference end (24.0, 0.0)" in text
    assert "- V10 - V11: 8.0" in text and "V13" not in text.split("Pairs closer")[1]
    assert CANARY not in json.dumps(record)


def test_an_empty_answer_leaves_everyone_alone(tmp_path):
    records = []
    groups = grouping(tmp_path, records, extra={"mock_response": "####[]"}).groups(problem())
    assert groups == [[10], [11], [12], [13]]


@pytest.mark.parametrize("reply, why", [
    ("They all look fine.", "delimiter"),
    ("####[[10, 99]]", "unknown vehicle ids [99]"),
    ("####[[10, 'x']]", "integer"),
    (StubReply(status=500), "HTTP 500"),
])
def test_bad_answers_fall_back_to_the_rule_grouping(tmp_path, stub, canary_key, reply, why):
    server = stub([reply])
    records = []
    groups = grouping(tmp_path, records, api_base=server.api_base).groups(problem())
    rule = RuleGrouping(horizon_s=2.0, dt=0.1).groups(problem())
    assert groups == rule == [[10, 11, 12], [13]]
    assert why in records[0][1]["fallback_reason"]


def test_calls_are_timed_by_the_problems_clock(tmp_path):
    records = []
    agent = grouping(tmp_path, records, extra={"mock_response": "####[]"})
    agent.groups(problem(t_now=4.0))
    agent.groups(problem(t_now=6.0))
    assert [t for t, _ in records] == [4.0, 6.0]
