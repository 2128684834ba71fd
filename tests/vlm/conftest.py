"""VLM test fixtures: the canary key in the environment, local stub servers stopped after each test."""

from __future__ import annotations

import pytest

from codrive_cli.vlm.stub_server import StubVLMServer
from vlm_situation import CANARY, KEY_ENV


@pytest.fixture
def canary_key(monkeypatch):
    monkeypatch.setenv(KEY_ENV, CANARY)
    return CANARY


@pytest.fixture
def stub():
    """stub(script) -> a started StubVLMServer, stopped after the test."""
    servers = []

    def start(script):
        server = StubVLMServer(script).__enter__()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.close()
