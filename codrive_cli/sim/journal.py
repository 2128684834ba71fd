"""The episode's journals: events, dispatch decisions and model dialogues, streamed to JSON lines as they happen.

Each entry goes to its file at once (a killed run keeps every complete line) and to the recorder; only the
counts the summary needs stay in memory, so memory does not grow with episode length.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from codrive_cli.io.stream import JsonLines


class Journal:
    def __init__(self, run_dir: Path, recorder, bev_every: int = 1):
        self.recorder = recorder
        self.bev_every = bev_every   # the recording keeps the BEV images of every n-th exchange per kind
        self._events = JsonLines(run_dir / "events.jsonl")
        self._decisions = JsonLines(run_dir / "decisions.jsonl")
        self._dialogues = JsonLines(run_dir / "dialogues.jsonl")
        self.counts: Counter[str] = Counter()   # "events", "decisions", "fallbacks", dialogue kinds, event kinds

    def event(self, t: float, text: str, kind: str = "info") -> None:
        self._events.write({"t": round(t, 6), "event": text, "kind": kind})
        self.counts["events"] += 1
        self.counts[f"event:{kind}"] += 1
        self.recorder.log_event(t, text)

    def decision(self, entry: dict) -> None:
        self._decisions.write(entry)
        self.counts["decisions"] += 1
        self.counts["fallbacks"] += bool(entry.get("fallback_reason"))

    def dialogue(self, t: float, kind: str, record: dict) -> None:
        record = {"t": round(t, 6), "kind": kind, **record}
        self._dialogues.write(record)
        self.counts[f"dialogue:{kind}"] += 1
        if record.get("images") and (self.counts[f"dialogue:{kind}"] - 1) % self.bev_every:
            record = {**record, "images": []}
        self.recorder.log_dialogue(t, kind, record)

    def metrics(self) -> dict:
        counts = self.counts
        return {"dispatch_calls": counts["decisions"], "fallbacks": counts["fallbacks"],
                "vlm_calls": counts["dialogue:dispatch"] + counts["dialogue:grouping"],
                "reflections": counts["dialogue:reflection"]}

    def close(self) -> None:
        for stream in (self._events, self._decisions, self._dialogues):
            stream.close()
