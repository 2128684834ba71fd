from codrive_cli.recording.text import dialogue_markdown

RECORD = {
    "model": "openai/gpt-4o",
    "messages": [{"role": "system", "content": "You dispatch taxis."},
                 {"role": "memory", "content": "example ~~~ with a fence"},
                 {"role": "user", "content": "free vehicles: 1, 2"},
                 {"role": "assistant", "content": "####[[1, 7]]"}],
    "answer": "####[[1, 7]]",
    "parsed": [[1, 7]],
    "fallback_reason": None,
    "images": ["images/dispatch_0001.png"],
    "usage": {"prompt_tokens": 812, "completion_tokens": 35},
    "latency_s": 1.25,
    "cost_usd": 0.0042,
}


def test_dialogue_document_shows_every_part_of_the_call():
    text = dialogue_markdown(12.0, "dispatch", RECORD)
    assert text.startswith("# dispatch at t = 12.0 s")
    for title in ("## System", "## Memory (few-shot)", "## Human", "## AI", "## Answer", "## Parsed decision"):
        assert title in text
    assert "`[[1, 7]]`" in text
    assert "812 prompt, 35 completion" in text
    assert "$0.0042" in text
    assert "none: the answer was used" in text


def test_fallback_reason_is_shown_and_fences_outgrow_the_content():
    record = {**RECORD, "parsed": None, "fallback_reason": "vehicle 9 is unknown or busy", "cost_usd": None}
    text = dialogue_markdown(3.0, "dispatch", record)
    assert "vehicle 9 is unknown or busy" in text
    assert "`null`" in text
    assert "~~~~text\nexample ~~~ with a fence\n~~~~" in text
    assert "cost" not in text
