"""Hostile inputs through the CLI: each exits 2, names the field and the reason, and writes nothing at all.

Issue 13, item 5: a short CSV row, a fleet larger than the map's room, a run_name that leads out of --out,
option keys nobody reads, and the schema's default planner.
"""

import pytest
from typer.testing import CliRunner

from codrive_cli.cli import app
from codrive_cli.config import load_scenario
from support import tiny_scenario

runner = CliRunner()


def run_cli(path, out, *overrides):
    args = ["run", str(path), "--out", str(out), "--no-record", "-q"]
    for text in overrides:
        args += ["--set", text]
    return runner.invoke(app, args)


def assert_rejected(result, field: str, reason: str, out) -> None:
    assert result.exit_code == 2, result.output
    assert field in result.output and reason in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)  # no traceback
    assert not out.exists()  # rejected before any work: not even the run folder


@pytest.mark.parametrize("name", ["../../../x", "a/b", "..", "a\\b"])
def test_run_name_must_be_a_plain_name(tmp_path, write_scenario, name):
    out = tmp_path / "a" / "b" / "c"
    result = run_cli(write_scenario(tiny_scenario()), out, f"output.run_name={name}")
    assert_rejected(result, "output.run_name", "not a plain name", out)
    assert not (tmp_path / "x").exists() and list(tmp_path.rglob("summary.json")) == []


def test_scenario_name_must_be_a_plain_name(tmp_path, write_scenario):
    out = tmp_path / "out"
    assert_rejected(run_cli(write_scenario(tiny_scenario()), out, "name=../escape"), "name", "not a plain name", out)


@pytest.mark.parametrize("override, field", [
    ("dispatcher.options={temperature: 0.2}", "dispatcher.options"),  # vlm settings live in the vlm section
    ("memory.options={k: 9}", "memory.options"),
])
def test_option_keys_nobody_reads_are_unknown_keys(tmp_path, write_scenario, override, field):
    out = tmp_path / "out"
    result = run_cli(write_scenario(tiny_scenario(dispatcher={"name": "vlm"})), out, override)
    assert_rejected(result, field, "unknown key", out)


def test_the_default_planner_is_the_papers_admm(write_scenario):
    data = tiny_scenario()
    del data["planner"]
    assert load_scenario(write_scenario(data)).planner.name == "admm"


@pytest.mark.parametrize("rows, reason", [
    ("0,10,10,50,50\n5,20,20\n", "row 3"),              # a short row: dx, dy missing
    ("0,10,10,50,50\n5,20,nan,40,40\n", "row 3"),       # a NaN coordinate
], ids=["short-row", "nan"])
def test_bad_request_csv_rows_are_named(tmp_path, write_scenario, rows, reason):
    csv = tmp_path / "requests.csv"
    csv.write_text("t,ox,oy,dx,dy\n" + rows)
    out = tmp_path / "out"
    result = run_cli(write_scenario(tiny_scenario(requests={"model": "csv", "csv": str(csv)})), out)
    assert_rejected(result, "requests.csv", reason, out)


def test_a_fleet_larger_than_the_maps_room_is_named(tmp_path, write_scenario):
    out = tmp_path / "out"
    result = run_cli(write_scenario(tiny_scenario()), out, "fleet.size=3000")
    assert_rejected(result, "fleet.size", "room for", out)
