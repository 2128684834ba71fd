"""Memory fixtures: the offline embedder (loaded once), a guard that fails on any non-loopback connection."""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "vlm"))  # vlm_situation: the hand-made situation


LOOPBACK = {"127.0.0.1", "::1", "localhost"}


@pytest.fixture(scope="session")
def offline_embedder():
    from codrive_cli.config.schema import Memory
    from codrive_cli.memory.embedders import make_embedder

    return make_embedder(Memory())


@pytest.fixture
def no_internet(monkeypatch):
    """Every non-loopback socket connection raises and is recorded; the test asserts the list stays empty."""
    attempts = []
    original_connect, original_connect_ex = socket.socket.connect, socket.socket.connect_ex

    def allowed(address) -> bool:
        return not isinstance(address, tuple) or address[0] in LOOPBACK  # AF_UNIX paths are local

    def connect(self, address):
        if not allowed(address):
            attempts.append(address)
            raise OSError(f"test forbids a connection to {address}")
        return original_connect(self, address)

    def connect_ex(self, address):
        if not allowed(address):
            attempts.append(address)
            return 111  # ECONNREFUSED
        return original_connect_ex(self, address)

    monkeypatch.setattr(socket.socket, "connect", connect)
    monkeypatch.setattr(socket.socket, "connect_ex", connect_ex)
    return attempts

