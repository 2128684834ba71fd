"""An output path that cannot be written as asked: every command stops at once, naming its option, exit 2.

Issue 31, item 8: `codrive run ... --out FILE` used to end in a NotADirectoryError traceback (exit 1).
"""

import pytest
import yaml
from typer.testing import CliRunner

from codrive_cli.cli import app
from support import tiny_scenario

runner = CliRunner()


def squashed(text: str) -> str:
    """Without whitespace and box borders: Typer's error box wraps long paths anywhere."""
    return "".join(text.replace("│", "").split())


def assert_refused(result, option: str, reason: str, before: set, root) -> None:
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)   # no traceback
    assert squashed(option) in squashed(result.output) and squashed(reason) in squashed(result.output), result.output
    assert set(root.rglob("*")) == before   # nothing written


@pytest.fixture
def blocker(tmp_path):
    path = tmp_path / "taken"
    path.write_text("a file, not a folder\n")
    return path


@pytest.mark.parametrize("below", [False, True], ids=["the file", "a folder inside the file"])
def test_run_out_that_is_a_file(tmp_path, write_scenario, blocker, below):
    scenario = write_scenario(tiny_scenario())
    out = blocker / "sub" if below else blocker
    before = set(tmp_path.rglob("*"))
    result = runner.invoke(app, ["run", str(scenario), "--out", str(out), "--no-record", "-q"])
    reason = f"cannot create {out}: {blocker} is a file" if below else f"cannot write into {out}: it is a file"
    assert_refused(result, "'--out'", reason, before, tmp_path)
    assert blocker.read_text() == "a file, not a folder\n"


def test_run_scenario_output_dir_that_is_a_file(tmp_path, write_scenario, blocker):
    scenario = write_scenario(tiny_scenario(output={"record": False, "dir": str(blocker)}))
    before = set(tmp_path.rglob("*"))
    result = runner.invoke(app, ["run", str(scenario), "-q"])
    assert_refused(result, "output.dir", "is a file, not a folder", before, tmp_path)


def test_sweep_out_that_is_a_file_on_the_command_line_or_in_the_file(tmp_path, write_scenario, blocker):
    write_scenario(tiny_scenario(), "tiny.yaml")
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(yaml.safe_dump({"base": "tiny.yaml", "out": str(blocker), "methods": ["fcfs"]}))
    before = set(tmp_path.rglob("*"))
    given = runner.invoke(app, ["sweep", str(sweep), "--out", str(blocker), "-q"])
    assert_refused(given, "'--out'", "is a file, not a folder", before, tmp_path)
    from_file = runner.invoke(app, ["sweep", str(sweep), "-q"])
    assert_refused(from_file, "out:", "is a file, not a folder", before, tmp_path)


def test_report_and_memory_export_into_a_file(tmp_path, blocker):
    before = set(tmp_path.rglob("*"))
    report = runner.invoke(app, ["report", str(tmp_path), "--out", str(blocker)])
    assert_refused(report, "'--out'", "is a file, not a folder", before, tmp_path)
    export = runner.invoke(app, ["memory", "export", str(blocker), "--path", str(tmp_path / "memory_db")])
    assert_refused(export, "'out'", "is a file, not a folder", before, tmp_path)


def test_map_import_onto_a_folder_or_below_a_file(tmp_path, blocker):
    before = set(tmp_path.rglob("*"))
    onto = runner.invoke(app, ["map", "import", "pyrosm:test", "-o", str(tmp_path)])
    assert_refused(onto, "'--out'", f"cannot write {tmp_path}: it is a folder, not a file", before, tmp_path)
    below = runner.invoke(app, ["map", "import", "pyrosm:test", "-o", str(blocker / "town.xodr")])
    assert_refused(below, "'--out'", f"{blocker} is a file, not a folder", before, tmp_path)
