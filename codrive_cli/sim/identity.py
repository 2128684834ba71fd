"""A run's identity: the name of its folder under `output.dir`, from the scenario and the memory it reads."""

from __future__ import annotations

import hashlib

from codrive_cli.config import Scenario, scenario_hash


def run_id(scenario: Scenario) -> str:
    """`output.run_name`, else `<name>-<hash>`: the hash of the scenario and, for a run that reads the memory, of the
    memory's content too (codrive_cli.memory.snapshot), so runs against different memories never share a folder."""
    if scenario.output.run_name:
        return scenario.output.run_name
    digest = scenario_hash(scenario)
    if scenario.memory.enabled:
        from codrive_cli.memory.snapshot import memory_fingerprint

        memory = memory_fingerprint(scenario)
        if memory is not None:
            digest = hashlib.sha256(f"{digest}+memory:{memory}".encode()).hexdigest()
    return f"{scenario.name}-{digest[:10]}"
