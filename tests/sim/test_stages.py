"""The episode's stage list (sim/stage.py contract): each stage runs in list order at its cadence and time, is timed
into its wall clock, and reports its own summary fields."""

from collections import defaultdict

import pytest

from codrive_cli.config import validate
from codrive_cli.recording import make_recorder
from codrive_cli.sim.episode import Episode, prepare_run_dir
from codrive_cli.sim.stage import CLOCKS, merged_metrics
from support import tiny_scenario

# fields the summary has always had from the stages, the router and the journal
STAGE_FIELDS = {"requests_skipped", "dispatch_time_ms_mean", "distance", "jam_switches", "off_route_recoveries",
                "make_way_moves", "junction_holds", "junction_detours", "signal_switches", "safety_fallbacks",
                "creeps", "backoffs", "plan_time_ms_median", "plan_time_ms_p95", "vkt_km", "empty_km_share",
                "response_rate", "completion_rate", "collisions", "min_gap", "min_speed", "reversing_samples",
                "distance_penalty_mean", "routes_computed", "dispatch_calls", "fallbacks", "vlm_calls",
                "reflections", "rebalancing_km", "rebalancing_moves"}


class Spy:
    """A stage that notes each call (step, name, t) and hands it on."""

    def __init__(self, stage, calls, world):
        self.stage, self.calls, self.world = stage, calls, world
        self.name, self.clock, self.every, self.after_step = stage.name, stage.clock, stage.every, stage.after_step

    def __call__(self, t):
        self.calls.append((self.world.k, self.name, t))
        return self.stage(t)

    def metrics(self):
        return self.stage.metrics()


def _episode(tmp_path, **sections):
    sc = validate(tiny_scenario(**sections))
    return Episode(sc, prepare_run_dir(sc, tmp_path), make_recorder(False))


def test_each_stage_runs_in_list_order_at_its_cadence_and_time(tmp_path):
    episode = _episode(tmp_path, planner={"name": "admm"}, timing={"duration_s": 12.0, "dispatch_period_s": 1.0})
    calls = []
    episode.stages = tuple(Spy(stage, calls, episode.world) for stage in episode.stages)
    episode.run()
    dt, timing = episode.world.dt, episode.sc.timing
    assert timing.replan_steps > 1 and timing.steps(timing.dispatch_period_s) > 1   # three cadences
    by_step = defaultdict(list)
    recover = next(s for s in episode.stages if s.name == "recover")
    for k, name, t in calls:
        by_step[k].append((name, t))
    names = [stage.name for stage in episode.stages]
    assert sorted(by_step) == list(range(timing.steps(timing.duration_s)))
    for k, ran in by_step.items():
        expected = [s for s in episode.stages if k % s.every == 0]
        assert [name for name, _ in ran] == [s.name for s in expected]
        for stage, (_, t) in zip(expected, ran):
            assert t == ((k + 1) * dt if stage.after_step else k * dt)
    assert names.index("step") < names.index("serve") and recover.every == timing.replan_steps
    assert sum(name == "plan" for _, name, _ in calls) == len(range(0, len(by_step), timing.replan_steps))


def test_the_summary_merges_every_stage_s_fields_and_times_each_wall_clock(tmp_path):
    episode = _episode(tmp_path)
    summary = episode.run()
    fields = merged_metrics(episode.stages)
    assert fields.keys() <= summary.keys() and STAGE_FIELDS <= summary.keys()
    assert not fields.keys() & {"sim_time_s", "wall_time_s", "n_vehicles", "run_id"}   # the episode's own
    clocks = [summary[f"wall_{clock}_s"] for clock in CLOCKS]
    assert all(seconds >= 0.0 for seconds in clocks) and summary["wall_planning_s"] > 0.0
    assert sum(clocks) <= summary["wall_time_s"]   # the stages' shares of the loop's wall time
    assert summary["routes_computed"] > 0 and summary["wall_routing_s"] > 0.0


def test_two_stages_may_not_report_the_same_field():
    class Reports:
        def __init__(self, **fields):
            self.fields = fields

        def metrics(self):
            return self.fields

    assert merged_metrics([Reports(a=1), Reports(b=2)]) == {"a": 1, "b": 2}
    with pytest.raises(ValueError, match="'a'"):
        merged_metrics([Reports(a=1), Reports(a=2, c=3)])
