"""Pooled-service metrics over an episode's request table, as pure functions (plus a per-step occupancy meter).

Request table columns used: request_id, vehicle, t_spawn, t_pickup, t_arrival, party_size (requests.parquet).
"""

from __future__ import annotations

import numpy as np
import pandas as pd


class OccupancyMeter:
    """Vehicle-seconds spent with 0, 1, 2, ... seats taken: seconds[k] [s] (time-weighted occupancy)."""

    def __init__(self, capacity: int):
        self.seconds = np.zeros(max(int(capacity), 1) + 1)

    def update(self, seats_taken: np.ndarray, dt: float) -> None:
        """seats_taken: (N,) int seats in use per vehicle during a step of dt [s]."""
        counts = np.bincount(np.asarray(seats_taken, np.int64), minlength=len(self.seconds))
        if len(counts) > len(self.seconds):
            self.seconds = np.r_[self.seconds, np.zeros(len(counts) - len(self.seconds))]
        self.seconds[:len(counts)] += counts * dt


def occupancy_metrics(seconds: np.ndarray) -> dict:
    """Time-weighted mean seats taken and the share of vehicle time with k on board, for k = 0..len-1."""
    seconds = np.asarray(seconds, float)
    total = seconds.sum()
    if total <= 0:
        return {"occupancy_mean": None}
    share = seconds / total
    out = {"occupancy_mean": float((np.arange(len(seconds)) * share).sum())}
    out.update({f"occupancy_share_{k}": float(s) for k, s in enumerate(share)})
    return out


def shared_ride_share(req: pd.DataFrame) -> float:
    """Share of picked-up requests whose ride overlapped another rider's on the same vehicle.

    Rides still under way end at +inf (they overlap whatever is picked up later on that vehicle).
    """
    rides = req[req["t_pickup"].notna()]
    if not len(rides):
        return float("nan")
    shared = np.zeros(len(rides), bool)
    start = rides["t_pickup"].to_numpy(float)
    end = rides["t_arrival"].fillna(np.inf).to_numpy(float)
    vehicle = rides["vehicle"].to_numpy()
    for v in np.unique(vehicle):
        idx = np.flatnonzero(vehicle == v)
        s, e = start[idx], end[idx]
        overlap = (s[:, None] < e[None, :] - 1e-9) & (s[None, :] < e[:, None] - 1e-9)
        np.fill_diagonal(overlap, False)
        shared[idx] = overlap.any(axis=1)
    return float(shared.mean())


def detour_metrics(ride_s: np.ndarray, direct_s: np.ndarray) -> dict:
    """Mean and p95 of ride time / direct ride time over completed rides with a positive direct time."""
    ride_s, direct_s = np.asarray(ride_s, float), np.asarray(direct_s, float)
    ok = np.isfinite(ride_s) & np.isfinite(direct_s) & (direct_s > 0)
    if not ok.any():
        return {"detour_ratio_mean": None, "detour_ratio_p95": None}
    ratio = ride_s[ok] / direct_s[ok]
    return {"detour_ratio_mean": float(ratio.mean()), "detour_ratio_p95": float(np.quantile(ratio, 0.95))}


def served_within_metrics(req: pd.DataFrame, max_wait_s: float, t_end: float = np.inf) -> dict:
    """Share of the judged requests picked up within max_wait_s [s] of appearing, and the count that were not.

    A request is judged once its outcome is known by t_end [s]: it was picked up, or its max_wait_s deadline
    passed. Requests that appeared within max_wait_s of the end and are still waiting are left out: counting
    them as failures would charge every run for the episode's cut-off, whatever its dispatcher.
    """
    wait = (req["t_pickup"] - req["t_spawn"]).to_numpy(float)
    picked = np.isfinite(wait)
    judged = picked | (req["t_spawn"].to_numpy(float) + max_wait_s <= t_end + 1e-9)
    in_time = picked & (wait <= max_wait_s + 1e-9)
    n = int(judged.sum())
    return {"served_within_max_wait_share": float(in_time.sum() / n) if n else float("nan"),
            "max_wait_missed": int(n - in_time.sum()), "requests_judged": n}


def batch_time_metrics(times_ms) -> dict:
    """Assignment compute time per dispatch batch [ms]: mean, p95, max (names end in _compute_ms: timing, not
    part of the reproducible summary)."""
    t = np.asarray(times_ms, float)
    if not t.size:
        return {"batch_mean_compute_ms": None, "batch_p95_compute_ms": None, "batch_max_compute_ms": None}
    return {"batch_mean_compute_ms": float(t.mean()), "batch_p95_compute_ms": float(np.quantile(t, 0.95)),
            "batch_max_compute_ms": float(t.max())}


def pooling_metrics(req: pd.DataFrame, direct_s: np.ndarray, occupancy_seconds: np.ndarray, vkt_km: float,
                    empty_km: float, batch_ms, max_wait_s: float, t_end: float = np.inf,
                    rebalancing_km: float = 0.0, rebalancing_moves: int = 0) -> dict:
    """Every pooled-service metric of issue 12 for summary.json.

    req: request table (spawned requests); direct_s: (len(req),) direct ride time of each request [s] (NaN
    unknown); occupancy_seconds: OccupancyMeter.seconds; vkt_km, empty_km: fleet totals [km] (empty includes
    rebalancing); batch_ms: compute time of each dispatch batch [ms]; t_end: episode end [s] (for judging waits).
    """
    arrived = int(req["t_arrival"].notna().sum())
    ride = (req["t_arrival"] - req["t_pickup"]).to_numpy(float)
    passengers = float(req.loc[req["t_arrival"].notna(), "party_size"].sum()) if "party_size" in req else arrived
    return {
        **occupancy_metrics(occupancy_seconds),
        "shared_ride_share": shared_ride_share(req),
        **detour_metrics(ride, direct_s),
        **served_within_metrics(req, max_wait_s, t_end),
        "vkm_per_passenger": float(vkt_km / passengers) if passengers else None,
        "empty_km_share_incl_rebalancing": float(empty_km / vkt_km) if vkt_km > 0 else 0.0,
        "rebalancing_km": float(rebalancing_km), "rebalancing_moves": int(rebalancing_moves),
        **batch_time_metrics(batch_ms),
    }
