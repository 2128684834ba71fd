"""One chat completion through litellm, with retries and backoff, that reports failures as `ModelCallError`.

litellm is imported here only (lazily, on the first call), after LITELLM_LOCAL_MODEL_COST_MAP is set so that
nothing reaches the internet at import. The API key is read from the environment at call time and never stored,
logged or returned; every error text is scrubbed of it.

A client is one run's gateway to its model (exchanges.py): it logs every exchange under <run>/answers/, answers
from the records of `vlm.replay` instead of the provider, from the shared `vlm.cache` before paying, and
refuses to call past `vlm.max_cost_usd` (or the sweep's `--max-cost-usd`), raising `BudgetExceeded`.
With `vlm.image: false` no image part ever leaves the client.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from codrive_cli.vlm.exchanges import (AnswerCache, AnswerLog, ReplayStore, SweepLedger, image_hashes,
                                       request_hash, without_images)

# Rate limits, timeouts, dropped connections and server errors are worth another try; the rest is not.
RETRYABLE = ("RateLimitError", "Timeout", "APIConnectionError", "InternalServerError", "ServiceUnavailableError",
             "BadGatewayError")


class ModelCallError(Exception):
    """The provider gave no completion; the message (key-free) becomes the fallback reason."""


class BudgetExceeded(ModelCallError):
    """The run's (or the sweep's) cost budget is spent: no call was made; the message says whose budget."""


class ReplayMissError(RuntimeError):
    """`vlm.replay` holds no record of a request and `vlm.replay_missing` is `error`: the episode stops."""


@dataclass(frozen=True)
class Completion:
    text: str
    prompt_tokens: int
    completion_tokens: int
    latency_s: float            # wall time of the successful attempt [s]
    cost_usd: float | None      # None where litellm does not know the model's price
    attempts: int
    source: str = "provider"    # provider | cache | replay
    request_hash: str = ""


@dataclass
class Usage:
    """What one client's exchanges cost (summary fields; see VLMClient.summary_fields)."""

    exchanges: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float = 0.0        # the provider's price of every answer received (known prices only)
    paid_usd: float = 0.0        # what this run paid (provider answers only)
    latency_s: float = 0.0       # summed over answers
    answers: int = 0
    by_source: dict = field(default_factory=dict)
    unpriced: int = 0            # answers whose price litellm does not know
    budget_refusals: int = 0
    budget_note: str | None = None
    replay_misses: int = 0


def _litellm():
    os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
    import litellm

    litellm.suppress_debug_info = True
    return litellm


def _scrub(text: str, secret: str | None) -> str:
    return text.replace(secret, "***") if secret else text


def _describe(exc: Exception, secret: str | None) -> str:
    status = getattr(exc, "status_code", None)
    head = f"{type(exc).__name__}" + (f" (HTTP {status})" if status else "")
    return _scrub(f"{head}: {str(exc)[:300]}", secret)


def _is_retryable(exc: Exception) -> bool:
    return any(cls.__name__ in RETRYABLE for cls in type(exc).__mro__)


class VLMClient:
    """Calls `scenario.vlm.model` with the scenario's settings; `extra` is passed through to litellm.completion
    (e.g. `mock_response` for unit tests, `api_version` for Azure, provider-specific options)."""

    def __init__(self, cfg, run_dir: Path | None = None, log_name: str = "vlm"):
        self.cfg = cfg
        replay = getattr(cfg, "replay", None)
        if replay and run_dir is not None and Path(replay).resolve() == Path(run_dir).resolve():
            raise ValueError(f"vlm.replay={replay} is this run's own folder, whose records it would overwrite: "
                             "write the replay elsewhere (output.dir or output.run_name)")
        self.replay = ReplayStore(replay) if replay else None   # read before this run's log starts afresh
        self.log = AnswerLog(run_dir, log_name) if run_dir is not None else None
        self.cache = AnswerCache(cfg.cache) if getattr(cfg, "cache", None) else None
        self.sweep_ledger = SweepLedger.from_env()
        self.usage = Usage()

    # --- the gateway ----------------------------------------------------------------------------------------
    def complete(self, messages: list[dict], kind: str = "vlm") -> Completion:
        """One completion of `messages` (OpenAI chat format); raises ModelCallError when none comes
        (BudgetExceeded past the budget), ReplayMissError for an unrecorded request under `replay_missing: error`."""
        if not getattr(self.cfg, "image", True):
            messages = without_images(messages)
        key = request_hash(self.cfg, messages)
        base = {"hash": key, "kind": kind, "model": self.cfg.model, "images": image_hashes(messages)}
        if self.replay is not None:
            return self._replayed(key, base)
        if self.cache is not None:
            hit = self.cache.get(key)
            if hit is not None:
                return self._answered(base, self._from_record(hit, "cache", key), paid=0.0)
        refusal = self._budget_refusal()
        if refusal is not None:
            self.usage.budget_refusals += 1
            self.usage.budget_note = self.usage.budget_note or refusal
            self._log({**base, "source": "budget", "text": None, "error": refusal})
            raise BudgetExceeded(refusal)
        try:
            completion = replace(self._call(messages), request_hash=key)
        except ModelCallError as exc:
            self._log({**base, "source": "provider", "text": None, "error": str(exc)})
            raise
        if self.cache is not None:
            self.cache.put(key, self._record(base, completion, paid=0.0))
        return self._answered(base, completion, paid=completion.cost_usd or 0.0)

    def summary_fields(self) -> dict:
        """Flat summary.json fields: tokens, cost, latency, answer sources, budget and replay notes."""
        u = self.usage
        return {"vlm_exchanges": u.exchanges, "vlm_prompt_tokens": u.prompt_tokens,
                "vlm_completion_tokens": u.completion_tokens, "vlm_cost_usd": round(u.cost_usd, 8),
                "vlm_paid_usd": round(u.paid_usd, 8),
                "vlm_latency_s_mean": u.latency_s / u.answers if u.answers else None,
                "vlm_unpriced_answers": u.unpriced, "vlm_cache_hits": u.by_source.get("cache", 0),
                "vlm_replayed": u.by_source.get("replay", 0), "vlm_replay_misses": u.replay_misses,
                "vlm_budget_refusals": u.budget_refusals, "vlm_budget_note": u.budget_note}

    def _budget_refusal(self) -> str | None:
        cap = getattr(self.cfg, "max_cost_usd", None)
        if cap is not None:
            if self.usage.unpriced:
                return (f"cost budget cannot be enforced: litellm knows no price for {self.cfg.model} (set "
                        f"vlm.input_cost_per_token and vlm.output_cost_per_token)")
            if self.usage.paid_usd >= cap:
                return f"cost budget reached: this run paid ${self.usage.paid_usd:.6f} of vlm.max_cost_usd={cap:g}"
        if self.sweep_ledger is not None:
            spent = self.sweep_ledger.spent()
            if spent >= self.sweep_ledger.budget_usd:
                return (f"sweep cost budget reached: the sweep paid ${spent:.6f} of "
                        f"--max-cost-usd={self.sweep_ledger.budget_usd:g}")
        return None

    def _replayed(self, key: str, base: dict) -> Completion:
        record = self.replay.take(key)
        if record is None:
            self.usage.replay_misses += 1
            reason = f"no recorded answer for request {key[:16]} ({base['kind']}) under vlm.replay={self.cfg.replay}"
            if getattr(self.cfg, "replay_missing", "error") == "error":
                raise ReplayMissError(reason + " (vlm.replay_missing: fallback falls back instead)")
            self._log({**base, "source": "replay", "text": None, "error": reason})
            raise ModelCallError(reason)
        if record.get("text") is None:  # a recorded failure or budget refusal happens again, for the same reason
            refusal = record.get("source") == "budget"
            self._log({**base, "source": "budget" if refusal else "replay", "replayed": True, "text": None,
                       "error": record.get("error")})
            if refusal:
                self.usage.budget_refusals += 1
                self.usage.budget_note = self.usage.budget_note or record.get("error")
                raise BudgetExceeded(record.get("error") or "cost budget reached")
            raise ModelCallError(record.get("error") or "recorded failure")
        return self._answered(base, self._from_record(record, "replay", key), paid=0.0)

    @staticmethod
    def _from_record(record: dict, source: str, key: str) -> Completion:
        return Completion(text=record["text"], prompt_tokens=int(record.get("prompt_tokens") or 0),
                          completion_tokens=int(record.get("completion_tokens") or 0),
                          latency_s=float(record.get("latency_s") or 0.0), cost_usd=record.get("cost_usd"),
                          attempts=0, source=source, request_hash=key)

    @staticmethod
    def _record(base: dict, c: Completion, paid: float) -> dict:
        return {**base, "source": c.source, "text": c.text, "error": None, "prompt_tokens": c.prompt_tokens,
                "completion_tokens": c.completion_tokens, "latency_s": round(c.latency_s, 4),
                "cost_usd": c.cost_usd, "paid_usd": paid, "attempts": c.attempts}

    def _answered(self, base: dict, c: Completion, paid: float) -> Completion:
        u = self.usage
        u.answers += 1
        u.prompt_tokens += c.prompt_tokens
        u.completion_tokens += c.completion_tokens
        u.latency_s += c.latency_s
        u.by_source[c.source] = u.by_source.get(c.source, 0) + 1
        if c.cost_usd is None:
            u.unpriced += c.source == "provider"
        else:
            u.cost_usd += c.cost_usd
        u.paid_usd += paid
        if paid > 0 and self.sweep_ledger is not None:
            self.sweep_ledger.add(paid)
        self._log(self._record(base, c, paid))
        return c

    def _log(self, record: dict) -> None:
        self.usage.exchanges += 1
        if self.log is not None:
            self.log.append(record)

    # --- the provider ---------------------------------------------------------------------------------------
    def _call(self, messages: list[dict]) -> Completion:
        cfg = self.cfg
        litellm = _litellm()
        key = os.environ.get(cfg.api_key_env) if cfg.api_key_env else None
        kwargs = {"model": cfg.model, "temperature": cfg.temperature, "max_tokens": cfg.max_tokens,
                  "timeout": cfg.timeout_s, "num_retries": 0}  # retries are ours, with backoff
        if cfg.api_base:
            kwargs["api_base"] = cfg.api_base
        kwargs.update(cfg.extra)
        kwargs["messages"] = messages
        if key:
            kwargs["api_key"] = key
        failures = []
        for attempt in range(1, cfg.retries + 2):
            start = time.perf_counter()
            try:
                response = litellm.completion(**kwargs)
            except Exception as exc:  # provider-side problems of every kind end here
                failures.append(_describe(exc, key))
                if not _is_retryable(exc) or attempt > cfg.retries:
                    break
                time.sleep(cfg.backoff_s * 2 ** (attempt - 1))
                continue
            latency = time.perf_counter() - start
            return self._completion(litellm, response, latency, attempt, key, self._prices())
        summary = failures[-1] if len(failures) == 1 else f"{failures[-1]} (after {len(failures)} attempts)"
        if cfg.api_key_env and key is None:
            summary += f" [environment variable {cfg.api_key_env} is not set]"
        raise ModelCallError(summary)

    def _prices(self) -> dict | None:
        """Custom prices [USD per token] for litellm's cost accounting, when the scenario gives them."""
        inp, out = getattr(self.cfg, "input_cost_per_token", None), getattr(self.cfg, "output_cost_per_token", None)
        if inp is None and out is None:
            return None
        return {"input_cost_per_token": float(inp or 0.0), "output_cost_per_token": float(out or 0.0)}

    @staticmethod
    def _completion(litellm, response, latency: float, attempts: int, key: str | None,
                    prices: dict | None = None) -> Completion:
        try:
            text = response.choices[0].message.content or ""
        except (AttributeError, IndexError) as exc:
            raise ModelCallError(_describe(exc, key)) from None
        usage = getattr(response, "usage", None)
        try:
            cost = float(litellm.completion_cost(completion_response=response, custom_cost_per_token=prices))
        except Exception:  # unknown model or price: raises by design
            cost = None
        return Completion(text=_scrub(str(text), key), latency_s=latency, cost_usd=cost, attempts=attempts,
                          prompt_tokens=int(getattr(usage, "prompt_tokens", 0) or 0),
                          completion_tokens=int(getattr(usage, "completion_tokens", 0) or 0))
