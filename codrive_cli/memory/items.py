"""A memory item: one past dispatch situation and the answer to imitate."""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

KINDS = ("seed", "reflection", "decision")


@dataclass(frozen=True)
class MemoryItem:
    human: str                       # the human message of the situation
    ai: str                          # the AI message to imitate, ending with ####[[v, r], ...]
    parsed: tuple[tuple[int, int], ...]  # the pairs of that answer
    kind: str                        # seed (optimal teacher) | reflection (corrected) | decision (model's own)
    outcome: dict[str, Any] | None = None  # pickup delays, distances against optimal, ...
    source: str = ""                 # run id or scenario name it came from
    t: float = 0.0                   # simulation time of the situation [s]
    id: str = field(default_factory=lambda: uuid.uuid4().hex)
    created: str = field(default_factory=lambda: datetime.now(timezone.utc).isoformat(timespec="seconds"))

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown memory item kind {self.kind!r}; known: {', '.join(KINDS)}")


@dataclass(frozen=True)
class Retrieved:
    item: MemoryItem
    image_png: bytes | None     # the item's BEV
    score: float                # omega cos(image) + (1 - omega) cos(text)
    image_similarity: float
    text_similarity: float
