"""`codrive schema`, a bad preset through `codrive run`, and `codrive map info` suggesting the city preset."""

import importlib.util
import json

from typer.testing import CliRunner

from codrive_cli.cli import app
from codrive_cli.config.reference import MARKDOWN_FILE, SCHEMA_FILE
from support import REPO, tiny_scenario

runner = CliRunner()


def test_schema_prints_the_checked_in_json_schema_and_page():
    result = runner.invoke(app, ["schema"])
    assert result.exit_code == 0, result.output
    assert result.stdout == (REPO / SCHEMA_FILE).read_text()
    assert "fleet" in json.loads(result.stdout)["properties"]
    page = runner.invoke(app, ["schema", "--markdown"])
    assert page.exit_code == 0 and page.stdout == (REPO / MARKDOWN_FILE).read_text()


def test_unknown_preset_exits_2_naming_the_field_and_the_known_presets(tmp_path, write_scenario):
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(write_scenario(tiny_scenario())), "--out", str(out), "--no-record",
                                 "-q", "--set", "preset=suburb"])
    assert result.exit_code == 2, result.output
    assert "preset: unknown preset 'suburb'; known: paper, city" in " ".join(result.output.split())
    assert not out.exists()


def _osm_grid():
    """The synthetic OSM grid of the OSM import tests."""
    spec = importlib.util.spec_from_file_location("osm_grid", REPO / "tests" / "osm" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.grid_osm()[0]


def test_map_info_suggests_the_city_preset_for_a_real_city_only(tmp_path):
    from codrive_cli.osm import import_map, parse_source

    (tmp_path / "grid.osm").write_text(_osm_grid())
    import_map(parse_source(str(tmp_path / "grid.osm")), tmp_path / "grid.xodr")
    city = runner.invoke(app, ["map", "info", str(tmp_path / "grid.xodr")])
    assert city.exit_code == 0, city.output
    assert "suggested preset: city" in city.output
    town = runner.invoke(app, ["map", "info", "builtin:grid-3x3"])
    assert town.exit_code == 0 and "suggested preset" not in town.output
