"""The VLM collision-risk grouping (paper §V-C): a sky-blue BEV of the vehicles and their reference paths plus
their states -> lists of vehicle ids at risk, merged by union-find, vehicles in no list kept as singletons.

Any model-side problem (provider error, malformed answer, unknown ids, spent budget) falls back to the rule
grouping (codrive_cli.planning.grouping.RuleGrouping). Every call is reported through `on_record(t, record)`.
Given the `fleet` (its `routes` and `progress`), the view draws each vehicle's route over the next
`vlm.route_ahead_m` metres; without it, the reference paths.
"""

from __future__ import annotations

import os

os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")  # before anything imports litellm

from pathlib import Path
from typing import Callable

import numpy as np

from codrive_cli.planning.grouping import RuleGrouping, merge_groups
from codrive_cli.render.bev import encode_png, grouping_view
from codrive_cli.vlm import prompts
from codrive_cli.vlm.answer import AnswerError, parse_groups
from codrive_cli.vlm.client import BudgetExceeded, ModelCallError, ReplayMissError, VLMClient
from codrive_cli.vlm.records import ImageLog, add_completion, new_record


class VLMGrouping:
    def __init__(self, scenario, run_dir: Path, on_record: Callable[[float, dict], None] | None = None,
                 network=None, client: VLMClient | None = None, fleet=None):
        self.sc, self.cfg = scenario, scenario.vlm
        self.on_record = on_record or (lambda t, record: None)
        self._network = network
        self.templates = prompts.Templates(self.cfg.templates_dir)
        self.client = client or VLMClient(self.cfg, run_dir, "grouping")
        self.fleet = fleet
        self.images = ImageLog(run_dir, scenario.output.save_images)
        self.rule = RuleGrouping(horizon_s=float(scenario.timing.horizon_s), dt=float(scenario.timing.dt))
        self.calls = self.fallbacks = 0
        self.risk_distance_m = 2.0 * scenario.vehicle.length  # "close" for the model: two vehicle lengths

    @property
    def network(self):
        if self._network is None:
            from codrive_cli.roads import load_network

            self._network = load_network(self.sc.map, interp_step_m=self.sc.route_step_m)
        return self._network

    def groups(self, problem) -> list[list[int]]:
        """problem: codrive_cli.planning.base.PlanningProblem -> groups of vehicle ids covering every vehicle."""
        t = float(problem.t)
        self.calls += 1
        vehicle = self.sc.vehicle
        png = None
        if self.cfg.image:
            image, _ = grouping_view(self.network, problem.states, problem.vehicle_ids, problem.references,
                                     self.cfg.image_px, self.cfg.px_per_m, vehicle.length, vehicle.width,
                                     0.5 * vehicle.wheelbase, self._routes_ahead(problem.vehicle_ids))
            png = encode_png(image)
        top_speed = max(float(abs(problem.states[:, 3]).max(initial=0.0)),
                        float(abs(problem.references[:, :, 3]).max(initial=0.0)), vehicle.v_ref)
        horizon_s = problem.horizon * problem.dt
        near_m = 2.0 * top_speed * horizon_s + self.risk_distance_m  # pairs that could meet within the horizon
        system = prompts.grouping_system(self.templates, horizon_s, self.risk_distance_m, self.cfg.image,
                                         self.cfg.route_ahead_m)
        human = prompts.grouping_human(self.templates, problem, t, near_m)
        record = new_record(self.cfg.model, [{"role": "system", "content": system}, {"role": "user", "content": human}],
                            self.images.save("grouping", t, png) if png is not None else [])
        messages = [{"role": "system", "content": system}, prompts.user_message(human, png)]
        try:
            completion = self.client.complete(messages, "grouping")
            add_completion(record, completion)
            answer = parse_groups(completion.text)
            known = {int(v) for v in problem.vehicle_ids}
            unknown = sorted({v for g in answer for v in g} - known)
            if unknown:
                raise AnswerError(f"unknown vehicle ids {unknown}")
            reason, groups = None, answer
        except BudgetExceeded as exc:
            reason, groups = str(exc), None
        except ModelCallError as exc:
            reason, groups = f"model call failed: {exc}", None
        except ReplayMissError:
            raise
        except AnswerError as exc:
            reason, groups = f"malformed answer: {exc}", None
        except Exception as exc:  # a reply that breaks the parser is the reply's problem, not the planner's
            reason, groups = f"unparseable answer: {type(exc).__name__}", None
        record["parsed"] = groups
        if reason is not None:
            self.fallbacks += 1
            record["fallback_reason"] = reason
            groups = self.rule.groups(problem)
        ids = problem.vehicle_ids
        merged = [[int(ids[i]) for i in component] for component in merge_groups(ids, groups)]
        record["groups"] = merged
        self.on_record(t, record)
        return merged

    def _routes_ahead(self, vehicle_ids) -> list[np.ndarray | None] | None:
        if self.fleet is None:
            return None
        return [route_ahead(self.fleet.routes[int(v)], int(self.fleet.progress[int(v)]), self.cfg.route_ahead_m)
                for v in vehicle_ids]

    def summary_fields(self) -> dict:
        """Like VLMDispatcher.summary_fields, for this grouping's own client (prefix them when both are used)."""
        return self.client.summary_fields()


def route_ahead(route, index: int, distance_m: float) -> np.ndarray | None:
    """The next `distance_m` metres of `route` (.xy (M, 2), .s (M,) [m]) from point `index`: (K, 2), or None."""
    if route is None:
        return None
    index = min(max(int(index), 0), len(route.s) - 1)
    end = int(np.searchsorted(route.s, route.s[index] + distance_m, side="right"))
    ahead = route.xy[index:max(end, index + 2)]
    return ahead if len(ahead) >= 2 else None
