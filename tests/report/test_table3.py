"""Table III: the shipped sweep, run against the local stub with two model names, gives a report whose Table III
has a row per model and image, with the paper's columns and each model's tokens, cost and latency."""

import json
import math

import pandas as pd
import pytest
import typer
from typer.testing import CliRunner

from codrive_cli.report import make_report
from codrive_cli.report.table3 import table3, wanted
from codrive_cli.sweep.cli import sweep_command
from codrive_cli.vlm.exchanges import SWEEP_BUDGET_ENV, SWEEP_LEDGER_ENV
from codrive_cli.vlm.stub_server import reverse_order_reply
from support import REPO

app = typer.Typer()
app.command()(sweep_command)

SMALL = ["fleet.size=3", "requests.total=6", "requests.origin_distance=[15,80]", "timing.duration_s=40",
         "planner.name=independent", "vlm.image_px=[320,240]", "vlm.retries=0",
         "vlm.input_cost_per_token=1e-6", "vlm.output_cost_per_token=2e-6"]
CALL_COST = 100 * 1e-6 + 20 * 2e-6   # the stub reports 100 prompt and 20 completion tokens per answer


def test_the_table3_sweep_against_the_stub_reports_both_models(tmp_path, stub, monkeypatch):
    for name in (SWEEP_BUDGET_ENV, SWEEP_LEDGER_ENV):  # the sweep sets them in this process: undone after the test
        monkeypatch.setenv(name, "")
    server = stub(reverse_order_reply)
    out = tmp_path / "table3"
    budget = 2.5 * CALL_COST   # three answers are paid (0, 1 and 2 calls' cost spent before them), then no more
    args = [str(REPO / "scenarios/sweeps/paper_table3.yaml"), "--grid", "vlm.model=hosted_vllm/model-a,hosted_vllm/model-b",
            "--seeds", "1", "--out", str(out), "--executor", "inline", "--quiet", "--max-cost-usd", str(budget),
            "--set", f"vlm.api_base={server.api_base}"]
    for item in SMALL:
        args += ["--set", item]
    ran = CliRunner().invoke(app, args)
    assert ran.exit_code == 0, ran.output
    assert len(server.requests) == 3 and {body["model"] for body in server.requests} <= {"model-a", "model-b"}
    assert sum(map(float, (out / "cost_ledger.txt").read_text().split())) == pytest.approx(3 * CALL_COST)

    report = make_report(out)
    markdown = (report.folder / "table3.md").read_text()
    for label in ("hosted_vllm/model-a", "hosted_vllm/model-a w/o BEV", "hosted_vllm/model-b",
                  "hosted_vllm/model-b w/o BEV"):
        assert f"| {label} |" in markdown
    assert markdown.splitlines()[0].startswith("| model | T_atr (s) | T_atc (s) | RR (%) | CR (%) |")
    text = report.markdown.read_text()
    assert "Table III" in text and "Cost budget reached" in text and (report.folder / "table3.tex").is_file()

    rows = pd.read_csv(report.folder / "table3.csv")
    assert len(rows) == 4 and (rows["runs"] == 1).all()
    for _, row in rows.iterrows():  # one run per row: its own summary and recorded exchanges
        (run_dir,) = [p.parent for p in out.glob("*/scenario.json")
                      if (lambda s: s["vlm"]["model"] == row["model"] and s["vlm"]["image"] == row["image"])(
                          json.loads(p.read_text()))]
        summary = json.loads((run_dir / "summary.json").read_text())
        assert row["RR"] == pytest.approx(100 * summary["response_rate"])
        assert row["T_atr"] == pytest.approx(summary["T_atr"])   # pooled over one run's requests: its own mean
        records = [json.loads(line) for p in (run_dir / "answers").glob("*.jsonl") for line in p.read_text().split("\n")
                   if line]
        answers = [r for r in records if r["text"] is not None]
        assert row["calls"] == len(answers) and row["budget_runs"] == int(len(answers) < len(records))
        assert row["prompt_tokens"] == 100 * len(answers) and row["completion_tokens"] == 20 * len(answers)
        if answers:
            assert row["cost_usd"] == pytest.approx(CALL_COST * len(answers))
        else:  # every call of this run was refused: nothing was priced
            assert math.isnan(row["cost_usd"])

    # the shared results replayed offline (the stub stopped) give the same Table III
    server.close()
    replay = [a for a in args if a not in ("--max-cost-usd", str(budget))]
    replay[replay.index("--out") + 1] = str(tmp_path / "replayed")
    ran = CliRunner().invoke(app, replay + ["--set", f"vlm.replay={out}"])
    assert ran.exit_code == 0, ran.output
    again = pd.read_csv(make_report(tmp_path / "replayed").folder / "table3.csv")
    pd.testing.assert_frame_equal(again, rows)


def test_no_table3_when_every_vlm_run_uses_the_same_model_and_image():
    runs = pd.DataFrame({"dispatcher": ["vlm", "vlm", "fcfs"], "vlm.model": ["m", "m", "other"],
                         "vlm.image": [True, True, False], "setting": ["3x6"] * 3})
    assert not wanted(runs)
    assert wanted(runs.assign(**{"vlm.image": [True, False, False]}))


def test_rows_follow_the_papers_model_order_with_the_bev_first():
    models = ["openai/gpt-4o", "openai/gpt-4o", "openai/gpt-3.5-turbo", "gemini/gemini-1.5-pro"]
    runs = pd.DataFrame({"dispatcher": ["vlm"] * 4, "vlm.model": models, "vlm.image": [False, True, True, True],
                         "setting": ["20x40"] * 4, "response_rate": [0.5, 0.9, 0.7, 0.8],
                         "completion_rate": [0.4, 0.8, 0.6, 0.7], "T_atr": [60.0, 50.0, 70.0, 55.0],
                         "T_atc": [100.0, 90.0, 110.0, 95.0]})
    table = table3(runs)
    assert table["label"].tolist() == ["ChatGPT 3.5", "Gemini 1.5 Pro", "GPT-4o", "GPT-4o w/o BEV"]
    assert table["RR"].tolist() == pytest.approx([70.0, 80.0, 90.0, 50.0])
