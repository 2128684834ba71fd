"""Human-readable text for the recording: one Markdown document per VLM call."""

from __future__ import annotations

import json

_ROLE_TITLES = {"system": "System", "user": "Human", "memory": "Memory (few-shot)", "assistant": "AI"}


def _fenced(text: str) -> str:
    """A fence longer than any tilde run inside `text`, so prompts containing code blocks stay intact."""
    longest = 0
    run = 0
    for char in text:
        run = run + 1 if char == "~" else 0
        longest = max(longest, run)
    fence = "~" * max(3, longest + 1)
    return f"{fence}text\n{text}\n{fence}"


def dialogue_markdown(t: float, kind: str, record: dict) -> str:
    """Render a dialogue record (see CONTRACTS: model, messages, answer, parsed, fallback_reason, usage...)."""
    usage = record.get("usage") or {}
    head = [f"# {kind} at t = {t:.1f} s", "",
            f"- model: `{record.get('model', '?')}`",
            f"- latency: {record.get('latency_s', float('nan')):.2f} s",
            f"- tokens: {usage.get('prompt_tokens', '?')} prompt, {usage.get('completion_tokens', '?')} completion"]
    if record.get("cost_usd") is not None:
        head.append(f"- cost: ${record['cost_usd']:.4f}")
    if record.get("images"):
        head.append(f"- images: {', '.join(str(p) for p in record['images'])}")
    parts = ["\n".join(head)]
    for message in record.get("messages") or []:
        role = message.get("role", "?")
        parts.append(f"## {_ROLE_TITLES.get(role, role)}\n\n{_fenced(str(message.get('content', '')))}")
    if record.get("answer") is not None:
        parts.append(f"## Answer\n\n{_fenced(str(record['answer']))}")
    parts.append(f"## Parsed decision\n\n`{json.dumps(record.get('parsed'))}`")
    reason = record.get("fallback_reason")
    parts.append(f"## Fallback\n\n{reason if reason else 'none: the answer was used'}")
    return "\n\n".join(parts) + "\n"
