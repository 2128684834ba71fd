"""`vlm.image: false` (the paper's w/o-BEV ablation): no image part in any message the model receives, for
dispatch, grouping, few-shot items and reflection alike, and the prompt says that there is no image."""

import numpy as np

from codrive_cli.config import validate
from codrive_cli.planning.base import PlanningProblem
from codrive_cli.sim.episode import run_episode
from codrive_cli.sim.identity import run_id
from codrive_cli.vlm.dispatcher import VLMDispatcher, make_vlm_dispatcher
from codrive_cli.vlm.grouping import VLMGrouping
from codrive_cli.vlm.stub_server import image_urls, reverse_order_reply
from support import tiny_scenario
from vlm_situation import make_context, vlm_scenario


def system_text(body) -> str:
    return body["messages"][0]["content"]


def test_the_dispatch_prompt_has_no_image_and_says_so(tmp_path, stub, canary_key):
    server = stub(reverse_order_reply)
    records = []
    for image in (True, False):
        dispatcher = make_vlm_dispatcher(vlm_scenario(tmp_path, api_base=server.api_base, image=image), tmp_path)
        decision = dispatcher.decide(make_context())
        assert decision.policy == "vlm"
        records.append(decision.record)
    with_image, without = server.requests
    assert len(image_urls(with_image)) == 1 and image_urls(without) == []
    assert len(records[0]["images"]) == 1 and records[1]["images"] == []  # no BEV saved for a text-only prompt
    assert "Image legend" in system_text(with_image) and "Image legend" not in system_text(without)
    assert "there is NO image" in system_text(without) and "from their headings" in system_text(without)
    assert with_image["messages"][-1]["content"][0] == without["messages"][-1]["content"][0]  # same situation text


def test_the_grouping_prompt_has_no_image_and_says_so(tmp_path, stub, canary_key):
    server = stub(["####[]"])
    states = np.array([[0.0, 0.0, 0.0, 8.0], [8.0, 0.0, 0.0, 8.0]])
    refs = np.repeat(states[:, None, :], 21, axis=1)
    problem = PlanningProblem(states=states, references=refs, vehicle_ids=np.array([0, 1]), dt=0.1, t=0.0)
    records = []
    grouping = VLMGrouping(vlm_scenario(tmp_path, api_base=server.api_base, image=False), tmp_path,
                           lambda t, r: records.append(r), network=make_context().world.network)
    assert grouping.groups(problem) == [[0], [1]]
    (body,) = server.requests
    assert image_urls(body) == [] and "There is NO image" in system_text(body)
    assert records[0]["images"] == [] and records[0]["fallback_reason"] is None


def seeded_bank(memory_cfg, embedder, n=2):
    """A memory with `n` items of the hand-made situation (BEV included), straight into the store."""
    from codrive_cli.memory.bank import MemoryBank
    from codrive_cli.memory.items import MemoryItem
    from codrive_cli.vlm import prompts
    from codrive_cli.vlm.dispatcher import situation

    bank = MemoryBank(memory_cfg, embedder=embedder)
    now = situation(make_context(), vlm_scenario().vlm, prompts.Templates(), 1.4)
    for i in range(n):
        bank.add(MemoryItem(human=now.human, ai="Closest first.\n####[[1, 5]]", parsed=((1, 5),), kind="seed",
                            t=float(i)), now.png)
    return bank


def test_no_image_reaches_the_model_in_a_whole_memory_episode(tmp_path, stub, offline_embedder):
    server = stub(reverse_order_reply)
    scenario = validate(tiny_scenario(
        dispatcher={"name": "vlm"},
        vlm={"model": "hosted_vllm/stub", "api_base": server.api_base, "api_key_env": None, "retries": 0,
             "image_px": [320, 240], "image": False},
        memory={"enabled": True, "path": str(tmp_path / "memory_db"), "k": 2, "few_shot_images": True},
        output={"record": False, "dir": str(tmp_path / "results")}))
    bank = seeded_bank(scenario.memory, offline_embedder)
    dispatcher = VLMDispatcher(scenario, tmp_path / "results" / run_id(scenario), bank=bank)
    result = run_episode(scenario, dispatcher=dispatcher)
    assert result.summary["fallbacks"] == 0
    dispatch = [b for b in server.requests if system_text(b).startswith("You are the dispatcher")]
    assert dispatch and len(dispatch) < len(server.requests)  # reflections were asked too
    for body in server.requests:
        assert image_urls(body) == []
        assert all(not isinstance(m["content"], list) or all(p["type"] == "text" for p in m["content"])
                   for m in body["messages"])
    for body in dispatch:
        assert "there is NO image" in system_text(body)
        assert [m["role"] for m in body["messages"]] == ["system", "user", "assistant", "user", "assistant", "user"]
    assert not (result.run_dir / "images").exists() or not list((result.run_dir / "images").iterdir())
