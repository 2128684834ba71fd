"""One chat completion through litellm, with retries and backoff, that reports failures as `ModelCallError`.

litellm is imported here only (lazily, on the first call), after LITELLM_LOCAL_MODEL_COST_MAP is set so that
nothing reaches the internet at import. The API key is read from the environment at call time and never stored,
logged or returned; every error text is scrubbed of it.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

# Rate limits, timeouts, dropped connections and server errors are worth another try; the rest is not.
RETRYABLE = ("RateLimitError", "Timeout", "APIConnectionError", "InternalServerError", "ServiceUnavailableError",
             "BadGatewayError")


class ModelCallError(Exception):
    """The provider gave no completion; the message (key-free) becomes the fallback reason."""


@dataclass(frozen=True)
class Completion:
    text: str
    prompt_tokens: int
    completion_tokens: int
    latency_s: float            # wall time of the successful attempt [s]
    cost_usd: float | None      # None where litellm does not know the model's price
    attempts: int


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

    def __init__(self, cfg):
        self.cfg = cfg

    def complete(self, messages: list[dict]) -> Completion:
        """One completion of `messages` (OpenAI chat format); raises ModelCallError when none comes."""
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
            return self._completion(litellm, response, latency, attempt, key)
        summary = failures[-1] if len(failures) == 1 else f"{failures[-1]} (after {len(failures)} attempts)"
        if cfg.api_key_env and key is None:
            summary += f" [environment variable {cfg.api_key_env} is not set]"
        raise ModelCallError(summary)

    @staticmethod
    def _completion(litellm, response, latency: float, attempts: int, key: str | None) -> Completion:
        try:
            text = response.choices[0].message.content or ""
        except (AttributeError, IndexError) as exc:
            raise ModelCallError(_describe(exc, key)) from None
        usage = getattr(response, "usage", None)
        try:
            cost = float(litellm.completion_cost(completion_response=response))
        except Exception:  # unknown model or price: raises by design
            cost = None
        return Completion(text=_scrub(str(text), key), latency_s=latency, cost_usd=cost, attempts=attempts,
                          prompt_tokens=int(getattr(usage, "prompt_tokens", 0) or 0),
                          completion_tokens=int(getattr(usage, "completion_tokens", 0) or 0))
