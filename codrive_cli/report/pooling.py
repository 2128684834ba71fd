"""Pooling table and plot (issue 12): pooled dispatchers, capacities and rebalancing side by side.

One row per (fleet size, dispatcher, capacity, rebalancing), means over seeds:

    vehicles | dispatcher | capacity | rebalancing | runs | served <= max wait (%) | RR (%) | wait p50/p90/p95 (s) |
    occupancy | shared (%) | detour mean / p95 | veh-km / passenger | empty km (%) | batch ms (mean)

The plot shows the served-within-max-wait share and the p90 wait against fleet size, a line per
(dispatcher, capacity, rebalancing), or against capacity when the runs have one fleet size. Written only when the runs vary capacity, use a pooled dispatcher or
rebalance.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from codrive_cli.io.atomic import atomic_path, write_text  # noqa: E402

KEYS = ["fleet.size", "dispatcher.name", "fleet.capacity", "rebalancing.name"]
HEADERS = {"fleet.size": "vehicles", "dispatcher.name": "dispatcher", "fleet.capacity": "capacity",
           "rebalancing.name": "rebalancing", "requests.generated.trips_per_hour": "trips/h"}
COLUMNS = {  # summary key -> (header, scale)
    "served_within_max_wait_share": ("served <= max wait (%)", 100.0),
    "max_wait_missed": ("missed max wait", 1.0),
    "response_rate": ("RR (%)", 100.0),
    "wait_p50": ("wait p50 (s)", 1.0), "wait_p90": ("wait p90 (s)", 1.0), "wait_p95": ("wait p95 (s)", 1.0),
    "occupancy_mean": ("occupancy", 1.0),
    "shared_ride_share": ("shared (%)", 100.0),
    "detour_ratio_mean": ("detour mean", 1.0), "detour_ratio_p95": ("detour p95", 1.0),
    "vkm_per_passenger": ("veh-km / passenger", 1.0),
    "empty_km_share_incl_rebalancing": ("empty km (%)", 100.0),
    "batch_mean_compute_ms": ("batch ms", 1.0),
}


def pooled_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs that belong in the pooling table (none when nothing pooled or rebalanced)."""
    if runs.empty or "dispatcher.name" not in runs:
        return runs.iloc[0:0]
    capacity = runs.get("fleet.capacity", pd.Series(1, index=runs.index)).fillna(1)
    rebalancing = runs.get("rebalancing.name", pd.Series("none", index=runs.index)).fillna("none")
    pooled = runs["dispatcher.name"].isin(["insertion", "rtv"]) | (capacity > 1) | (rebalancing != "none")
    return runs[pooled] if pooled.any() else runs.iloc[0:0]


def pooling_table(runs: pd.DataFrame, grid_keys=()) -> pd.DataFrame:
    """Means over seeds per (fleet size, dispatcher, capacity, rebalancing), scaled for display; any other grid key
    the runs vary (e.g. the demand) leads the row key, so its levels stay apart."""
    runs = runs.copy()
    for key, default in (("fleet.capacity", 1), ("rebalancing.name", "none")):
        runs[key] = runs[key].fillna(default) if key in runs else default
    present = [k for k in COLUMNS if k in runs]
    keys = [k for k in grid_keys if k not in KEYS and k in runs and runs[k].nunique() > 1] + KEYS
    grouped = runs.groupby(keys, dropna=False)
    table = grouped[present].mean(numeric_only=True)
    table.insert(0, "runs", grouped.size())
    for key in present:
        table[key] = table[key] * COLUMNS[key][1]
    table = table.rename(columns={k: COLUMNS[k][0] for k in present}).reset_index()
    return table.rename(columns=HEADERS)


def plot_pooling(table: pd.DataFrame, path: Path) -> Path | None:
    """Served share and p90 wait against fleet size, one line per (dispatcher, capacity, rebalancing); with a
    single fleet size, against capacity, one line per (dispatcher, rebalancing)."""
    served, wait = COLUMNS["served_within_max_wait_share"][0], COLUMNS["wait_p90"][0]
    if served not in table or wait not in table:
        return None
    by_size = table["vehicles"].nunique() > 1
    x, lines = ("vehicles", ["dispatcher", "capacity", "rebalancing"]) if by_size else \
        ("capacity", ["dispatcher", "rebalancing"])
    varied = list(table.columns[:table.columns.get_loc("vehicles")])   # other grid keys lead the row key
    lines = [*varied, *lines]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for key, rows in table.groupby(lines):
        rows = rows.sort_values(x)
        label = " ".join(f"cap {int(v)}" if name == "capacity" else f"{v:g} {name}" if name in varied else str(v)
                         for name, v in zip(lines, key))
        axes[0].plot(rows[x], rows[served], marker="o", label=label)
        axes[1].plot(rows[x], rows[wait], marker="o", label=label)
    fleet = "" if by_size else f", {int(table['vehicles'].iloc[0])} vehicles"
    axes[0].set(xlabel=x, ylabel=served, title="served within max wait" + fleet)
    axes[1].set(xlabel=x, ylabel=wait, title="wait p90" + fleet)
    if not by_size:
        for ax in axes:
            ax.set_xticks(sorted(table["capacity"].unique()))
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path


def write_pooling(runs: pd.DataFrame, folder: Path, grid_keys=()) -> str:
    """Write pooling.md, pooling.csv and plots/pooling.png under folder; the report section, or "" if no runs.
    grid_keys: the keys the sweeps varied (collect.Results.grid_keys)."""
    chosen = pooled_runs(runs)
    if chosen.empty:
        return ""
    table = pooling_table(chosen, grid_keys)
    folder = Path(folder)
    markdown = table.to_markdown(index=False, floatfmt=".2f")
    write_text(folder / "pooling.md", markdown + "\n")
    write_text(folder / "pooling.csv", table.to_csv(index=False))
    png = plot_pooling(table, folder / "plots" / "pooling.png")
    lines = ["## Pooling and rebalancing", "", markdown, "",
             "Means over seeds. Served <= max wait: share of the judged requests (picked up, or past their deadline at the "
             "end) picked up within service.max_wait_s; "
             "detour: ride time over the direct road ride at cruise speed; empty km include rebalancing. "
             "Also as [CSV](pooling.csv)."]
    if png is not None:
        lines += ["", f"![served share and wait p90](plots/{png.name})"]
    return "\n".join(lines)
