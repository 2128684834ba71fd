"""The cost guard: litellm prices each answer from the stub's token usage and a custom price; past
`vlm.max_cost_usd` (or the sweep's budget) dispatch falls back with the reason recorded and the summary fields say so."""

import json

import pytest

from codrive_cli.sim.episode import run_episode
from codrive_cli.vlm.dispatcher import make_vlm_dispatcher
from codrive_cli.vlm.exchanges import read_records, sweep_budget_env
from codrive_cli.vlm.stub_server import StubReply
from vlm_situation import DISTANCE_FIRST, make_context, vlm_scenario

PRICE_IN, PRICE_OUT = 1e-6, 2e-6             # USD per token
USAGE = dict(prompt_tokens=1000, completion_tokens=100)
COST = 1000 * PRICE_IN + 100 * PRICE_OUT     # 0.0012 USD per answer


def priced(**vlm):
    return dict(input_cost_per_token=PRICE_IN, output_cost_per_token=PRICE_OUT, **vlm)


def test_the_guard_engages_once_the_run_budget_is_spent(tmp_path, stub, canary_key):
    server = stub([StubReply("####[]", **USAGE)])
    dispatcher = make_vlm_dispatcher(vlm_scenario(tmp_path, api_base=server.api_base,
                                                  **priced(max_cost_usd=0.003)), tmp_path)
    decisions = [dispatcher.decide(make_context(t=2.0 * i)) for i in range(5)]
    # paid 0.0012, 0.0024 (< 0.003: one more call), 0.0036: the budget is spent; the rest fall back
    assert len(server.requests) == 3
    assert [d.policy for d in decisions] == ["vlm"] * 3 + ["distance_first"] * 2
    assert all(d.pairs == DISTANCE_FIRST and d.fallback_reason.startswith("cost budget reached: this run paid $0.0036")
               for d in decisions[3:])
    records = read_records(tmp_path)
    assert [r["source"] for r in records] == ["provider"] * 3 + ["budget"] * 2
    assert all(r["cost_usd"] == pytest.approx(COST) for r in records[:3])   # litellm's accounting, custom price
    fields = dispatcher.summary_fields()
    assert fields["vlm_paid_usd"] == pytest.approx(3 * COST) and fields["vlm_budget_refusals"] == 2
    assert fields["vlm_prompt_tokens"] == 3000 and fields["vlm_completion_tokens"] == 300
    assert fields["vlm_budget_note"].startswith("cost budget reached")


def test_an_unpriced_model_under_a_budget_stops_after_its_first_answer(tmp_path, stub, canary_key):
    server = stub([StubReply("####[]", **USAGE)])
    dispatcher = make_vlm_dispatcher(vlm_scenario(tmp_path, model="hosted_vllm/stub", api_base=server.api_base,
                                                  max_cost_usd=1.0), tmp_path)
    first, second = dispatcher.decide(make_context()), dispatcher.decide(make_context(t=14.0))
    assert first.policy == "vlm" and first.record["cost_usd"] is None
    assert "litellm knows no price for hosted_vllm/stub" in second.fallback_reason and len(server.requests) == 1


def test_the_sweep_budget_is_shared_by_all_runs(tmp_path, stub, canary_key, monkeypatch):
    for key, value in sweep_budget_env(tmp_path / "sweep", 0.002).items():
        monkeypatch.setenv(key, value)
    server = stub([StubReply("####[]", **USAGE)])
    runs = [make_vlm_dispatcher(vlm_scenario(tmp_path, api_base=server.api_base, **priced()), tmp_path / f"run{i}")
            for i in range(2)]
    assert runs[0].decide(make_context()).policy == "vlm"        # the sweep has paid 0.0012
    assert runs[1].decide(make_context()).policy == "vlm"        # 0.0024: past 0.002 now
    refused = runs[0].decide(make_context(t=14.0))
    assert refused.fallback_reason.startswith("sweep cost budget reached: the sweep paid $0.0024")
    assert len(server.requests) == 2
    assert (tmp_path / "sweep" / "cost_ledger.txt").read_text().split() == [repr(COST)] * 2


def test_an_episode_past_its_budget_falls_back_with_the_reason_in_its_decisions(tmp_path, stub, canary_key):
    server = stub([StubReply("Nobody yet.\n####[]", **USAGE)])   # assigns nobody: dispatch comes again
    result = run_episode(vlm_scenario(tmp_path, api_base=server.api_base, **priced(max_cost_usd=0.001)))
    decisions = [json.loads(line) for line in (result.run_dir / "decisions.jsonl").read_text().splitlines()]
    assert len(server.requests) == 1 and decisions[0]["policy"] == "vlm" and decisions[0]["pairs"] == []
    assert decisions[1]["policy"] == "distance_first" and decisions[1]["pairs"]  # the fallback serves
    assert all(d["fallback_reason"].startswith("cost budget reached") for d in decisions[1:])
    assert result.summary["fallbacks"] == len(decisions) - 1
