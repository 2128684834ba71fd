"""Dialogue records (CONTRACTS.md) and the PNGs they point to. A record never holds an API key."""

from __future__ import annotations

from pathlib import Path

MAX_ANSWER_CHARS = 20_000  # longer replies are cut in the record (the parser saw all of it)


class ImageLog:
    """Saves every image sent to a model as <run_dir>/images/<kind>_<n>_t<time>.png (when enabled)."""

    def __init__(self, run_dir: Path, enabled: bool):
        self.run_dir, self.enabled, self.count = Path(run_dir), enabled, 0

    def save(self, kind: str, t: float, png: bytes) -> list[str]:
        """Returns the saved paths relative to the run folder (empty when saving is off)."""
        if not self.enabled:
            return []
        from codrive_cli.io.atomic import write_bytes

        self.count += 1
        relative = Path("images") / f"{kind}_{self.count:04d}_t{t:07.1f}.png"
        write_bytes(self.run_dir / relative, png)
        return [str(relative)]


def new_record(model: str, messages: list[dict], images: list[str]) -> dict:
    return {"model": model, "messages": messages, "answer": "", "parsed": None, "fallback_reason": None,
            "images": images, "usage": {"prompt_tokens": 0, "completion_tokens": 0}, "latency_s": 0.0,
            "cost_usd": None}


def add_completion(record: dict, completion) -> None:
    text = completion.text
    if len(text) > MAX_ANSWER_CHARS:
        text = text[:MAX_ANSWER_CHARS] + f"\n[... answer of {len(completion.text)} characters cut]"
    record.update(answer=text, latency_s=round(completion.latency_s, 4), cost_usd=completion.cost_usd,
                  attempts=completion.attempts, request_hash=getattr(completion, "request_hash", ""),
                  source=getattr(completion, "source", "provider"),
                  usage={"prompt_tokens": completion.prompt_tokens, "completion_tokens": completion.completion_tokens})
