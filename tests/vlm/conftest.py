"""VLM test fixtures: the canary key in the environment, local stub servers stopped after each test."""

from __future__ import annotations

import pytest

from vlm_situation import CANARY, KEY_ENV


@pytest.fixture
def canary_key(monkeypatch):
    monkeypatch.setenv(KEY_ENV, CANARY)
    return CANARY

