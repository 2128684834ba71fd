"""Road-network fixtures: real CARLA maps (built once per test session) and the generated town.

`shared_maps` (../shared/maps, skips when absent) comes from tests/conftest.py.
"""

import pytest

from codrive_cli.roads import load_network


@pytest.fixture(scope="session")
def town10(shared_maps):
    return load_network(str(shared_maps / "Town10HD.xodr"))


@pytest.fixture(scope="session")
def town01(shared_maps):
    return load_network(str(shared_maps / "Town01.xodr"))


@pytest.fixture(scope="session")
def default_town():
    return load_network("builtin:default")
