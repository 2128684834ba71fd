"""Seeding: run episodes dispatched by `optimal` and keep every situation with an annotated answer.

The teacher decides exactly like the optimal policy (Hungarian on the distance matrix the VLM would see, so the
annotated reasoning matches the numbers in the human message) and records, per decision, the BEV, the human
message the VLM would get and a rule-written AI message in the answer format. `seed_memory` embeds and stores
any iterable of such examples, so other sources of good decisions can be plugged in.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

from codrive_cli.memory.items import MemoryItem


@dataclass(frozen=True)
class SeedExample:
    png: bytes
    human: str
    ai: str
    pairs: tuple[tuple[int, int], ...]
    t: float
    source: str


class TeacherDispatcher:
    """The optimal policy, recording each situation as a few-shot example."""

    name = "optimal"

    def __init__(self, scenario, source: str, sink: list[SeedExample]):
        from codrive_cli.dispatch.rules import OptimalAssignment
        from codrive_cli.vlm.dispatcher import VLMDispatcher
        from codrive_cli.vlm.prompts import Templates

        self.inner = OptimalAssignment()
        self.default_distance = scenario.dispatcher.distance or VLMDispatcher.default_distance
        self.cfg, self.box_offset = scenario.vlm, 0.5 * scenario.vehicle.wheelbase
        self.templates = Templates(scenario.vlm.templates_dir)
        self.source, self.sink = source, sink

    def decide(self, ctx):
        from codrive_cli.vlm.dispatcher import situation
        from codrive_cli.vlm.prompts import annotated_answer

        decision = self.inner.decide(ctx)
        if decision.pairs:
            now = situation(ctx, self.cfg, self.templates, self.box_offset)
            self.sink.append(SeedExample(png=now.png, human=now.human, pairs=tuple(decision.pairs), t=float(ctx.t),
                                         ai=annotated_answer(self.templates, ctx, decision.pairs), source=self.source))
        return decision


def teacher_scenario(scenario, index: int):
    """The scenario of seeding episode `index`: seed + index, optimal dispatch, rule grouping, no memory or files."""
    planner = scenario.planner
    if planner.grouping == "vlm":
        planner = planner.model_copy(update={"grouping": "rule"})
    return scenario.model_copy(update={
        "seed": scenario.seed + index,
        "dispatcher": scenario.dispatcher.model_copy(update={"name": "optimal"}),
        "planner": planner,
        "memory": scenario.memory.model_copy(update={"enabled": False}),
        "output": scenario.output.model_copy(update={"record": False, "save_images": False,
                                                     "run_name": f"seed-{scenario.name}-{scenario.seed + index}"}),
    })


def teacher_examples(scenario, episodes: int) -> Iterator[SeedExample]:
    """Examples from `episodes` optimal-dispatched episodes (seeds scenario.seed, +1, ...), in order."""
    from codrive_cli.recording import NullRecorder
    from codrive_cli.sim.episode import Episode

    for index in range(episodes):
        sc = teacher_scenario(scenario, index)
        sink: list[SeedExample] = []
        with tempfile.TemporaryDirectory(prefix="codrive-seed-") as tmp:
            teacher = TeacherDispatcher(sc, f"{sc.name}/seed={sc.seed}", sink)
            Episode(sc, Path(tmp), NullRecorder(), dispatcher=teacher).run()
        yield from sink


def seed_memory(bank, examples: Iterable[SeedExample], batch: int = 64) -> int:
    """Embed and store examples as `seed` items; returns how many were added."""
    added, chunk = 0, []

    def flush() -> int:
        items = [MemoryItem(human=e.human, ai=e.ai, parsed=e.pairs, kind="seed", source=e.source, t=e.t)
                 for e in chunk]
        bank.add_many(items, [e.png for e in chunk])
        return len(items)

    for example in examples:
        chunk.append(example)
        if len(chunk) >= batch:
            added += flush()
            chunk = []
    if chunk:
        added += flush()
    return added
