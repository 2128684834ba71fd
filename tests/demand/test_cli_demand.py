"""End to end through the CLI: a trip table beside the scenario file, with bad rows, runs and reports them."""

import json

import pandas as pd
import yaml
from typer.testing import CliRunner

from codrive_cli.cli import app
from support import tiny_scenario

runner = CliRunner()


def test_trip_table_run_skips_and_reports_bad_rows(tmp_path):
    folder = tmp_path / "city"
    folder.mkdir()
    # the default town: a road along y = 0 from x = 12 to 138 (lane centres at y = +-1.75)
    pd.DataFrame({"t": [0.0, 2.0, 3.0, 4.0, 9.0], "ox": [30.0, 40.0, 5000.0, 50.0, 100.0],
                  "oy": [-1.75, -1.75, 0.0, None, 1.75], "dx": [120.0, 130.0, 60.0, 60.0, 20.0],
                  "dy": [-1.75, -1.75, 0.0, 0.0, 1.75]}).to_csv(folder / "trips.csv", index=False)
    data = tiny_scenario(requests={"model": "trips", "trips": {"path": "trips.csv", "snap_radius_m": 20.0}},
                         timing={"duration_s": 20.0})
    (folder / "scenario.yaml").write_text(yaml.safe_dump(data))   # the table's path is relative to this file
    out = tmp_path / "out"

    result = runner.invoke(app, ["run", str(folder / "scenario.yaml"), "--out", str(out), "--no-record", "-q"])

    assert result.exit_code == 0, result.output
    run_dir = next(out.iterdir())
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["n_requests"] == 3
    assert summary["requests_skipped"] == 2
    assert summary["requests_skipped_off_map"] == 1 and summary["requests_skipped_missing_value"] == 1
    spawned = pd.read_parquet(run_dir / "requests.parquet")
    assert list(spawned["t_spawn"]) == [0.0, 2.0, 9.0]
    events = [json.loads(line)["event"] for line in (run_dir / "events.jsonl").read_text().splitlines()]
    assert any("missing_value 1" in e and "off_map 1" in e for e in events)


def test_unreadable_trip_table_exits_2_before_any_work(tmp_path):
    table = tmp_path / "trips.csv"
    table.write_text("when,where\n1,2\n")
    data = tiny_scenario(requests={"model": "trips", "trips": str(table)})
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(tmp_path / "s.yaml"), "--out", str(out), "--no-record", "-q"])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())   # unwrapped
    assert "requests.trips: no usable columns" in text
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert not out.exists()
