"""Episode metrics: the paper's (§VI) and those peers report, each a named function in a registry.

Inputs are the per-request table (requests.parquet) and the per-step table (steps.parquet) of one episode, so
every metric can be recomputed from the files alone.

Paper definitions, over all requests of the episode (unreachable ones included):
    RR = picked-up / total,  CR = arrived / total,
    T_atr = mean(t_pickup - t_spawn) over picked-up requests,  T_atc = mean(t_arrival - t_spawn) over arrived ones,
    DP_k = exp(-d_k),  d_k = min over vehicle pairs and steps of slot k of (centre distance / d_max), clipped to (0, 1].
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pandas as pd

REQUEST_METRICS: dict[str, Callable[[pd.DataFrame], float]] = {}


def request_metric(name: str):
    def wrap(fn):
        REQUEST_METRICS[name] = fn
        return fn

    return wrap


def _mean(values: pd.Series) -> float:
    return float(values.mean()) if len(values) else float("nan")


def _picked(req: pd.DataFrame) -> pd.Series:
    return req["t_pickup"].notna()


@request_metric("response_rate")
def response_rate(req: pd.DataFrame) -> float:
    return float(_picked(req).sum() / len(req)) if len(req) else float("nan")


@request_metric("completion_rate")
def completion_rate(req: pd.DataFrame) -> float:
    return float(req["t_arrival"].notna().sum() / len(req)) if len(req) else float("nan")


@request_metric("T_atr")
def average_response_time(req: pd.DataFrame) -> float:
    return _mean((req["t_pickup"] - req["t_spawn"]).dropna())


@request_metric("T_atc")
def average_completion_time(req: pd.DataFrame) -> float:
    return _mean((req["t_arrival"] - req["t_spawn"]).dropna())


def _wait_quantile(q: float):
    def metric(req: pd.DataFrame) -> float:
        wait = (req["t_pickup"] - req["t_spawn"]).dropna()
        return float(np.quantile(wait, q)) if len(wait) else float("nan")

    return metric


for _q in (50, 90, 95):
    request_metric(f"wait_p{_q}")(_wait_quantile(_q / 100))


@request_metric("ride_time_mean")
def ride_time_mean(req: pd.DataFrame) -> float:
    return _mean((req["t_arrival"] - req["t_pickup"]).dropna())


@request_metric("n_unreachable")
def unreachable(req: pd.DataFrame) -> float:
    return float((req["state"] == "unreachable").sum())


def distance_penalty_slots(t: np.ndarray, min_center_distance: np.ndarray, slot_s: float, d_max: float) -> pd.DataFrame:
    """DP per slot. t: (S,) step times [s]; min_center_distance: (S,) per-step minimum over pairs [m] (inf if < 2)."""
    slot = np.floor(t / slot_s + 1e-9).astype(int)
    rows = []
    for k in np.unique(slot):
        d = min_center_distance[slot == k]
        d_norm = float(np.clip(np.min(d) / d_max, 1e-12, 1.0)) if d.size else 1.0
        rows.append({"slot": int(k), "t_start": k * slot_s, "t_end": (k + 1) * slot_s,
                     "d_min": float(np.min(d)) if d.size else float("inf"), "DP": float(np.exp(-d_norm))})
    return pd.DataFrame(rows, columns=["slot", "t_start", "t_end", "d_min", "DP"])


def request_summary(req: pd.DataFrame) -> dict[str, float]:
    return {name: fn(req) for name, fn in REQUEST_METRICS.items()}


# Summary fields measured in wall time: they differ between identical runs, every other field must not.
TIMING_FIELDS = frozenset({"wall_time_s", "realtime_factor", "dispatch_time_ms_mean", "plan_time_ms_median",
                           "plan_time_ms_p95"})


def is_timing_field(name: str) -> bool:
    return name in TIMING_FIELDS or name.startswith("wall_") or name.endswith("_compute_ms") or "latency" in name


def without_timing(summary: dict) -> dict:
    """The summary's reproducible part: what the same scenario, seed and inputs must reproduce exactly."""
    return {k: v for k, v in summary.items() if not is_timing_field(k)}
