"""Shared test fixtures. Tests never reach the network (numba's cache folder is chosen by codrive_cli)."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")

import pytest
import yaml

from support import REPO, SHARED_MAPS, tiny_scenario  # noqa: E402,F401


@pytest.fixture(scope="session")
def shared_maps() -> Path:
    if not (SHARED_MAPS / "Town10HD.xodr").is_file():
        pytest.skip("../shared/maps is not present")
    return SHARED_MAPS


@pytest.fixture
def write_scenario(tmp_path):
    """Write a scenario dict as YAML and return its path."""

    def write(data: dict, name: str = "scenario.yaml") -> Path:
        path = tmp_path / name
        path.write_text(yaml.safe_dump(data))
        return path

    return write


@pytest.fixture
def stub():
    """stub(script) -> a started local OpenAI-compatible StubVLMServer on 127.0.0.1, stopped after the test."""
    from codrive_cli.vlm.stub_server import StubVLMServer

    servers = []

    def start(script):
        server = StubVLMServer(script).__enter__()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.close()
