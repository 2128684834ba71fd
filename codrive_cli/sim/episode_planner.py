"""The planner an episode uses: the scenario's planner with its grouping (rule, none, or the VLM's)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable


def episode_planner(scenario, run_dir: Path, network, on_grouping_record: Callable[[float, dict], None],
                    fleet=None, client=None):
    """Build scenario.planner; a VLM grouping reports each exchange through on_grouping_record(t, record), draws
    each vehicle's route ahead from `fleet`, and shares the VLM dispatcher's `client` (one budget per run).
    Returns (planner, the scenario's grouping)."""
    from codrive_cli.planning import make_planner
    from codrive_cli.planning.grouping import make_grouping

    cfg = scenario.planner
    if cfg.grouping == "vlm":
        from codrive_cli.vlm.grouping import VLMGrouping

        grouping = VLMGrouping(scenario, run_dir, network=network, on_record=on_grouping_record, client=client,
                               fleet=fleet)
    else:
        grouping = make_grouping(cfg.grouping, scenario.timing)
    return make_planner(cfg.name, cfg.options, scenario.vehicle, scenario.timing, grouping), grouping
