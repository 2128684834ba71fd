"""Reflection: once a model decision's outcome is known, judge it against the optimal assignment of the same
situation and, when it was poor, store a corrected memory item.

A decision is judged when all its requests are picked up (or at the end of the episode). It is poor when the
model's answer was rejected, when it served fewer requests than possible, when one of its requests was never
picked up, or when its total pickup distance exceeds the optimal one by more than `memory.reflect_regret`.
The corrected answer is the optimal assignment; its reasoning is written by the VLM (`reflect_with: vlm`,
checked to end with exactly that assignment) or by a rule (`annotated_answer` template).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from codrive_cli.memory.bank import MemoryBank, Query
from codrive_cli.memory.items import MemoryItem
from codrive_cli.memory.snapshot import with_id


@dataclass(frozen=True)
class PendingDecision:
    t: float                          # decision time [s]
    ctx: Any                          # codrive_cli.dispatch.base.DispatchContext the model saw
    png: bytes                        # the BEV sent
    human: str                        # the human message sent
    answer: str                       # the model's reply
    pairs: tuple[tuple[int, int], ...]  # what the model answered (empty when it could not be parsed)
    query: Query                      # embeddings of (png, human), reused for the stored item
    rejected: str | None = None       # why the answer was rejected, if it was


@dataclass(frozen=True)
class Judgement:
    poor: bool
    why: str
    better: tuple[tuple[int, int], ...]   # the optimal assignment of the situation
    outcome: dict


def _total(ctx, pairs) -> float:
    row = {int(v): i for i, v in enumerate(ctx.free_ids)}
    col = {int(r): j for j, r in enumerate(ctx.request_ids)}
    return float(sum(ctx.distance[row[v], col[r]] for v, r in pairs))


def pickups_of(requests) -> dict[int, float]:
    """{request id: pickup time [s]} from a requests table (DataFrame with request_id, t_pickup) or a mapping."""
    if hasattr(requests, "columns"):
        return {int(r): float(t) for r, t in zip(requests["request_id"], requests["t_pickup"]) if math.isfinite(t)}
    return {int(r): float(t) for r, t in dict(requests).items() if t is not None and math.isfinite(t)}


def judge(decision: PendingDecision, pickups: Mapping[int, float], final: bool, regret: float) -> Judgement | None:
    """The judgement of a decision, or None while some of its requests still wait for their pickup."""
    from codrive_cli.dispatch.rules import OptimalAssignment

    requests = [r for _, r in decision.pairs]
    if decision.rejected is None and not final and any(r not in pickups for r in requests):
        return None
    better = tuple(OptimalAssignment().decide(decision.ctx).pairs)
    chosen_m, optimal_m = _total(decision.ctx, decision.pairs), _total(decision.ctx, better)
    delays = {r: round(pickups[r] - decision.t, 3) for r in requests if r in pickups}
    unserved = [r for r in requests if r not in pickups]
    if decision.rejected is not None:
        why = f"answer rejected: {decision.rejected}"
    elif unserved:
        why = f"requests {unserved} were never picked up"
    elif len(decision.pairs) < len(better):
        why = f"served {len(decision.pairs)} requests where {len(better)} were possible"
    elif chosen_m > (1.0 + regret) * optimal_m + 1e-6:
        why = f"total pickup distance {chosen_m:.0f} m against {optimal_m:.0f} m for the optimal assignment"
    else:
        why = ""
    outcome = {"pickup_delay_s": {str(r): d for r, d in delays.items()},
               "mean_pickup_delay_s": round(sum(delays.values()) / len(delays), 3) if delays else None,
               "unserved": unserved, "chosen_distance_m": round(chosen_m, 1), "optimal_distance_m": round(optimal_m, 1),
               "n_pairs": len(decision.pairs), "n_possible": len(better), "poor": bool(why), "why": why}
    return Judgement(poor=bool(why), why=why, better=better, outcome=outcome)


class Reflector:
    """Tracks the model's decisions of one run and turns the poor ones into corrected memory items."""

    def __init__(self, bank: MemoryBank, memory_cfg, templates, client=None, source: str = ""):
        self.bank, self.cfg, self.templates, self.client, self.source = bank, memory_cfg, templates, client, source
        self.pending: list[PendingDecision] = []
        self.reflections = 0
        self.stored_decisions = 0
        self.stored = 0   # items stored so far, reflections and decisions

    def track(self, decision: PendingDecision) -> None:
        self.pending.append(decision)

    def on_outcome(self, t: float, requests, final: bool = False) -> list[dict]:
        """Judge every decision whose outcome is now known; returns one record per reflection (for the logs)."""
        pickups = pickups_of(requests)
        records, still = [], []
        for decision in self.pending:
            judgement = judge(decision, pickups, final, self.cfg.reflect_regret)
            if judgement is None:
                still.append(decision)
            elif judgement.poor and self.cfg.reflection:
                records.append(self._reflect(t, decision, judgement))
            elif not judgement.poor and self.cfg.store_decisions:
                self._store(decision, decision.answer, decision.pairs, "decision", judgement.outcome)
                self.stored_decisions += 1
        self.pending = still
        return records

    def _store(self, decision: PendingDecision, ai: str, pairs, kind: str, outcome: dict) -> MemoryItem:
        item = MemoryItem(human=decision.human, ai=ai, parsed=tuple(tuple(p) for p in pairs), kind=kind,
                          outcome=outcome, source=self.source, t=decision.t)
        self.stored += 1
        item = with_id(item, self.source, self.stored, kind, decision.t)  # the same run stores the same ids
        self.bank.add(item, decision.png, decision.query)
        return item

    def _reflect(self, t: float, decision: PendingDecision, judgement: Judgement) -> dict:
        from codrive_cli.vlm import prompts
        from codrive_cli.vlm.records import new_record

        rule_answer = prompts.annotated_answer(self.templates, decision.ctx, judgement.better)
        record = {"t": round(t, 6), "kind": "reflection", "decision_t": decision.t, **new_record("rule", [], [])}
        record.update(answer=rule_answer, parsed=[list(p) for p in judgement.better], outcome=judgement.outcome)
        ai = rule_answer
        if self.cfg.reflect_with == "vlm" and self.client is not None:
            ai = self._ask_model(decision, judgement, record) or rule_answer
        item = self._store(decision, ai, judgement.better, "reflection", judgement.outcome)
        self.reflections += 1
        record["memory_item"] = item.id
        return record

    def _ask_model(self, decision: PendingDecision, judgement: Judgement, record: dict) -> str | None:
        """The model's corrected reasoning if it ends with the better assignment, else None (the rule's is used)."""
        from codrive_cli.vlm import prompts
        from codrive_cli.vlm.answer import AnswerError, parse_pairs
        from codrive_cli.vlm.client import ModelCallError
        from codrive_cli.vlm.records import add_completion

        system = self.templates.render("reflection_system")
        human = self.templates.render(
            "reflection_human", human=decision.human, answer=decision.answer[-4000:] or "(empty)",
            outcome=judgement.why, better_pairs=prompts.pairs_text(judgement.better),
            better_total=f"{judgement.outcome['optimal_distance_m']:.0f}")
        record.update(model=self.client.cfg.model,
                      messages=[{"role": "system", "content": system}, {"role": "user", "content": human}])
        try:
            completion = self.client.complete([{"role": "system", "content": system},
                                               prompts.user_message(human, decision.png)])
        except ModelCallError as exc:
            record["fallback_reason"] = f"reflection call failed, rule answer stored: {exc}"
            return None
        add_completion(record, completion)
        try:
            pairs = parse_pairs(completion.text)
        except AnswerError as exc:
            record["fallback_reason"] = f"reflection answer unusable ({exc}), rule answer stored"
            return None
        if {tuple(p) for p in pairs} != {tuple(p) for p in judgement.better}:
            record["fallback_reason"] = "reflection answer differs from the better assignment, rule answer stored"
            return None
        return completion.text
