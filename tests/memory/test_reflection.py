"""Reflection: poor decisions are judged against the optimal assignment and stored corrected."""

import pytest

from codrive_cli.config.schema import Memory
from codrive_cli.memory.bank import MemoryBank
from codrive_cli.vlm.reflection import PendingDecision, Reflector, judge
from codrive_cli.render import dispatch_view, encode_png
from codrive_cli.vlm.client import VLMClient
from codrive_cli.vlm.prompts import Templates
from vlm_situation import make_context, vlm_scenario

# In the hand-made situation the optimal total pickup distance is 75 m (e.g. (1,5) 5 m + (2,7) 10 m + (0,9) 60 m).
POOR = ((0, 7), (1, 5), (2, 9))   # 20 + 5 + 90 = 115 m
GOOD = ((1, 5), (2, 7), (0, 9))   # 75 m


def pending(bank, pairs, rejected=None, t=12.0):
    ctx = make_context(t)
    image, _ = dispatch_view(ctx.world, (320, 240), 4.0, 1.4)
    png, human = encode_png(image), f"situation at {t} s"
    return PendingDecision(t, ctx, png, human, f"####{[list(p) for p in pairs]}", pairs, bank.embed(png, human),
                           rejected)


@pytest.fixture
def bank(tmp_path, offline_embedder):
    return MemoryBank(Memory(path=tmp_path / "memory"), embedder=offline_embedder)


def test_judgement_waits_for_the_pickups_and_compares_with_the_optimal(bank):
    good, poor = pending(bank, GOOD), pending(bank, POOR)
    assert judge(good, {5: 14.0, 7: 15.0}, final=False, regret=0.1) is None  # request 9 still waiting
    verdict = judge(good, {5: 14.0, 7: 15.0, 9: 20.0}, final=False, regret=0.1)
    assert not verdict.poor and verdict.outcome["optimal_distance_m"] == 75.0
    assert verdict.outcome["pickup_delay_s"] == {"5": 2.0, "7": 3.0, "9": 8.0}
    verdict = judge(poor, {5: 14.0, 7: 15.0, 9: 30.0}, final=False, regret=0.1)
    assert verdict.poor and "115 m against 75 m" in verdict.why
    assert judge(poor, {5: 14.0, 7: 15.0, 9: 30.0}, final=False, regret=0.6).poor is False  # within tolerance
    few = judge(pending(bank, ((1, 5),)), {5: 14.0}, final=False, regret=0.1)
    assert few.poor and "served 1 requests where 3 were possible" in few.why
    unserved = judge(good, {5: 14.0}, final=True, regret=0.1)
    assert unserved.poor and unserved.outcome["unserved"] == [7, 9]
    rejected = judge(pending(bank, (), rejected="invalid answer: vehicle 3 is unknown or busy"), {}, False, 0.1)
    assert rejected.poor and "vehicle 3" in rejected.why


def test_a_poor_decision_becomes_a_corrected_memory_item(bank):
    cfg = Memory(path=bank.cfg.path, reflect_with="rule")
    reflector = Reflector(bank, cfg, Templates(), client=None, source="run-1")
    reflector.track(pending(bank, GOOD, t=10.0))
    reflector.track(pending(bank, POOR, t=12.0))
    records = reflector.on_outcome(30.0, {5: 14.0, 7: 15.0, 9: 30.0})
    assert reflector.pending == [] and reflector.reflections == 1 and len(records) == 1
    (item,) = list(bank.store.items(bank.space))
    assert item.kind == "reflection" and item.source == "run-1" and item.t == 12.0
    total = sum(make_context().distance[list(make_context().free_ids).index(v), [5, 7, 9].index(r)]
                for v, r in item.parsed)
    assert total == 75.0 and len(item.parsed) == 3
    assert item.ai.endswith("####" + str([list(p) for p in item.parsed]))
    assert item.outcome["poor"] and records[0]["memory_item"] == item.id and records[0]["kind"] == "reflection"
    # the corrected item is what a similar situation now retrieves
    hit = bank.search(pending(bank, POOR).query, k=1)[0]
    assert hit.item.id == item.id and hit.score == pytest.approx(1.0, abs=1e-5)


def test_the_model_writes_the_reflection_when_its_answer_matches_the_better_assignment(bank, stub, tmp_path):
    decision = pending(bank, POOR)
    from codrive_cli.dispatch.rules import OptimalAssignment

    better = [list(p) for p in OptimalAssignment().decide(decision.ctx).pairs]
    server = stub([f"V1 is 5 m from R5, so ...\n####{better}", "####[[0, 5]]"])
    client = VLMClient(vlm_scenario(api_base=server.api_base, api_key_env=None, model="hosted_vllm/stub").vlm)
    reflector = Reflector(bank, Memory(path=bank.cfg.path), Templates(), client=client)
    reflector.track(decision)
    (record,) = reflector.on_outcome(30.0, {5: 14.0, 7: 15.0, 9: 30.0})
    assert record["fallback_reason"] is None and record["model"] == "hosted_vllm/stub"
    assert "What went wrong: total pickup distance 115 m" in server.requests[0]["messages"][1]["content"][0]["text"]
    reflector.track(pending(bank, POOR))
    (second,) = reflector.on_outcome(31.0, {5: 14.0, 7: 15.0, 9: 30.0})
    assert "differs from the better assignment" in second["fallback_reason"]
    stored = {i.id: i.ai for i in bank.store.items(bank.space)}
    assert stored[record["memory_item"]].startswith("V1 is 5 m from R5")
    assert stored[second["memory_item"]].startswith("Free vehicles: V0, V1, V2.")  # the rule's text


def test_good_decisions_are_stored_only_when_asked(bank):
    reflector = Reflector(bank, Memory(path=bank.cfg.path, store_decisions=True), Templates())
    reflector.track(pending(bank, GOOD))
    assert reflector.on_outcome(30.0, {5: 14.0, 7: 15.0, 9: 20.0}) == []
    (item,) = list(bank.store.items(bank.space))
    assert item.kind == "decision" and item.parsed == GOOD and not item.outcome["poor"]
    assert item.outcome["mean_pickup_delay_s"] == pytest.approx((2.0 + 3.0 + 8.0) / 3, abs=1e-3)
