import typer
import yaml
from support import tiny_scenario
from typer.testing import CliRunner

from codrive_cli.sweep.cli import sweep_command

app = typer.Typer()
app.command()(sweep_command)


def test_dry_run_lists_the_runs_and_a_failed_run_sets_the_exit_code(tmp_path, write_scenario):
    write_scenario(tiny_scenario(timing={"duration_s": 10.0}), "tiny.yaml")
    broken = tmp_path / "broken.xodr"
    broken.write_text("not a map")
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(yaml.safe_dump({"base": "tiny.yaml", "out": str(tmp_path / "out"), "methods": ["fcfs"],
                                     "grid": {"map": ["builtin:default", str(broken)]}}))
    listed = CliRunner().invoke(app, [str(sweep), "--dry-run", "--seeds", "2"])
    assert listed.exit_code == 0, listed.output
    assert "4 runs" in listed.output and listed.output.count("pending") == 4
    ran = CliRunner().invoke(app, [str(sweep), "--executor", "inline", "--quiet"])
    assert ran.exit_code == 1
    assert "2 runs: 0 already finished, 1 finished now, 1 failed" in " ".join(ran.output.split())
    assert "failed.json" in ran.output
    bad = CliRunner().invoke(app, [str(sweep), "--grid", "fleet.size=0"])
    assert bad.exit_code == 2 and "fleet.size" in bad.output
