"""A codrivevlm sweep with reflection on is reproducible: runs read a snapshot of the memory and learn into their
own folders, so one process or two give the same results, and the shared memory is left as it was."""

import json
from pathlib import Path

import pytest
import yaml
from support import tiny_scenario

from codrive_cli.cli import memory_ops
from codrive_cli.memory.snapshot import load_snapshot, run_items
from codrive_cli.metrics.episode import without_timing   # wall-clock fields differ between any two runs
from codrive_cli.sweep import load_sweep, restrict, run_sweep
from codrive_cli.vlm.stub_server import reverse_order_reply



def metrics(out: Path) -> dict[str, dict]:
    runs = {}
    for path in sorted(out.glob("*/summary.json")):
        summary = json.loads(path.read_text())
        runs[path.parent.name] = without_timing(summary)
    return runs


def learned(out: Path) -> dict[str, list]:
    return {run.name: [(space, item.id, item.kind, item.ai, item.parsed, image.tolist(), text.tolist())
                       for space, item, image, text, _ in run_items(run)] for run in sorted(out.iterdir())}


@pytest.mark.slow   # two worker processes each load the text embedder
def test_one_or_two_processes_give_the_same_summaries_and_leave_the_memory_alone(tmp_path, stub, write_scenario):
    server = stub(reverse_order_reply)
    base = tiny_scenario(
        timing={"duration_s": 10.0},
        vlm={"model": "hosted_vllm/stub", "api_base": server.api_base, "api_key_env": None, "retries": 0,
             "image_px": [320, 240]},
        memory={"path": str(tmp_path / "memory_db"), "k": 2, "reflect_with": "rule"})
    path = write_scenario(base, "tiny.yaml")
    memory_ops.seed(load_sweep_scenario(path), episodes=1)
    before = load_snapshot(tmp_path / "memory_db").fingerprint
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(yaml.safe_dump({"base": "tiny.yaml", "methods": ["codrivevlm"], "seeds": [3, 4],
                                     "set": {"planner.name": "independent", "planner.grouping": "rule"}}))

    outs = {}
    for jobs, executor in ((1, "inline"), (2, "local")):   # one after the other in this process; two processes
        spec = restrict(load_sweep(sweep), out=tmp_path / f"j{jobs}")
        result = run_sweep(spec, executor=executor, jobs=jobs, progress=False)
        assert (result.done, result.failed) == (2, {})
        outs[jobs] = result.out

    one, two = metrics(outs[1]), metrics(outs[2])
    assert sorted(one) == sorted(two) and len(one) == 2   # the same run ids (folder names)
    for run in one:
        assert one[run] == two[run], {k: (v, two[run].get(k)) for k, v in one[run].items() if v != two[run].get(k)}
    assert sum(s["reflections"] for s in one.values()) > 0
    assert learned(outs[1]) == learned(outs[2])
    assert load_snapshot(tmp_path / "memory_db").fingerprint == before   # nobody wrote the shared store


def load_sweep_scenario(path: Path):
    from codrive_cli.config import load_scenario

    return load_scenario(path, ["dispatcher.name=vlm", "memory.enabled=true"])
