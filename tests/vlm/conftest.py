"""VLM test fixtures: the canary key in the environment, local stub servers stopped after each test."""

from __future__ import annotations

import pytest

from vlm_situation import CANARY, KEY_ENV


@pytest.fixture
def canary_key(monkeypatch):
    monkeypatch.setenv(KEY_ENV, CANARY)
    return CANARY



@pytest.fixture(scope="session")
def offline_embedder():
    """The bundled offline embedder, loaded once (it takes seconds)."""
    from codrive_cli.config.schema import Memory
    from codrive_cli.memory.embedders import make_embedder

    return make_embedder(Memory())
