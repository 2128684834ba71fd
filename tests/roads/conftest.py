"""Shared road-network fixtures: real CARLA maps (built once per test session) and tiny generated towns."""

from pathlib import Path

import pytest

from codrive_cli.roads import load_network

MAPS = Path(__file__).resolve().parents[2] / ".." / "shared" / "maps"


@pytest.fixture(scope="session")
def maps_dir():
    return MAPS


@pytest.fixture(scope="session")
def town10():
    return load_network(str(MAPS / "Town10HD.xodr"))


@pytest.fixture(scope="session")
def town01():
    return load_network(str(MAPS / "Town01.xodr"))


@pytest.fixture(scope="session")
def default_town():
    return load_network("builtin:default")
