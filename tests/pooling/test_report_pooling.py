"""The pooling table averages seeds per (fleet, dispatcher, capacity, rebalancing); the plot is written."""

import pandas as pd
import pytest

from codrive_cli.report.pooling import pooled_runs, pooling_table, write_pooling


def runs():
    rows = []
    for size in (100, 200):
        for cap, served in ((1, 0.5), (4, 0.8)):
            for seed in (0, 1):
                rows.append({"fleet.size": size, "dispatcher.name": "rtv", "fleet.capacity": cap,
                             "rebalancing.name": "none", "seed": seed,
                             "served_within_max_wait_share": served + 0.1 * seed, "wait_p90": 100.0 + seed,
                             "response_rate": 0.9})
    rows.append({"fleet.size": 100, "dispatcher.name": "optimal", "seed": 0, "response_rate": 1.0})
    return pd.DataFrame(rows)


def test_table_means_and_scales(tmp_path):
    table = pooling_table(pooled_runs(runs()))
    assert len(table) == 4   # the capacity-1 `optimal` run without rebalancing is not a pooled run
    row = table[(table["vehicles"] == 200) & (table["capacity"] == 4)].iloc[0]
    assert row["runs"] == 2
    assert row["served <= max wait (%)"] == pytest.approx(85.0)
    assert row["wait p90 (s)"] == pytest.approx(100.5)
    section = write_pooling(runs(), tmp_path)
    assert "## Pooling and rebalancing" in section
    assert (tmp_path / "plots" / "pooling.png").stat().st_size > 0
    assert (tmp_path / "pooling.csv").is_file()


def test_nothing_pooled_writes_nothing(tmp_path):
    plain = pd.DataFrame([{"fleet.size": 10, "dispatcher.name": "optimal", "seed": 0}])
    assert write_pooling(plain, tmp_path) == ""
    assert not (tmp_path / "pooling.md").exists()


def test_one_fleet_size_plots_against_capacity(tmp_path):
    one = runs()
    one = one[one["fleet.size"] == 200]
    section = write_pooling(one, tmp_path)
    assert "plots/pooling.png" in section and (tmp_path / "plots" / "pooling.png").stat().st_size > 0


def test_a_demand_grid_keeps_its_levels_apart(tmp_path):
    two = runs()
    two = two[two["fleet.size"] == 200].copy()
    low = two.copy()
    low["requests.generated.trips_per_hour"], two["requests.generated.trips_per_hour"] = 4000, 8000
    two["served_within_max_wait_share"] -= 0.3
    table = pooling_table(pd.concat([low, two]), grid_keys=["requests.generated.trips_per_hour", "fleet.capacity"])
    assert len(table) == 4 and set(table["trips/h"]) == {4000, 8000}
    served = table.set_index(["trips/h", "capacity"])["served <= max wait (%)"]
    assert served[(4000, 4)] - served[(8000, 4)] == pytest.approx(30.0)
    assert "plots/pooling.png" in write_pooling(pd.concat([low, two]), tmp_path,
                                                ["requests.generated.trips_per_hour"])
