"""A report over a hand-written results folder reproduces the numbers put into it."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import typer
from typer.testing import CliRunner

from codrive_cli.report import load_results, make_report
from codrive_cli.report.cli import report_command
from codrive_cli.report.plots import fewshot_table, rate_curves, slot_penalties

# (method, seed) -> RR, CR, T_atr, T_atc, collisions for the 2x4 setting (4 requests: rates are multiples of 1/4)
RUNS_2x4 = {
    ("distance_first", 0): (0.50, 0.25, 10.0, 40.0, 0),
    ("distance_first", 1): (0.75, 0.25, 20.0, 50.0, 0),
    ("fcfs", 0): (0.25, 0.25, 30.0, 60.0, 1),
    ("fcfs", 1): (0.25, 0.25, 30.0, 80.0, 0),
}


def write_run(out: Path, run_id: str, *, method: str, seed: int, fleet: int, total: int, rr: float, cr: float,
              t_atr: float | None, t_atc: float | None, collisions: int, memory_k: int = 3,
              memory: bool = False) -> None:
    run = out / run_id
    run.mkdir(parents=True)
    (run / "scenario.json").write_text(json.dumps({"fleet": {"size": fleet}, "requests": {"total": total},
                                                   "seed": seed, "memory": {"enabled": memory, "k": memory_k}}))
    t = np.round(np.arange(1, 41) * 0.5, 6)                 # 20 s; RR ramps linearly to its final value
    steps = pd.DataFrame({"t": t, "response_rate": rr * t / 20, "completion_rate": cr * t / 20})
    steps.to_parquet(run / "steps.parquet")
    pd.DataFrame({"slot": [0], "t_start": [0.0], "t_end": [20.0], "d_min": [5.0],
                  "DP": [0.5 + 0.1 * seed]}).to_parquet(run / "slots.parquet")
    (run / "summary.json").write_text(json.dumps({
        "response_rate": rr, "completion_rate": cr, "T_atr": t_atr, "T_atc": t_atc, "collisions": collisions,
        "distance_penalty_mean": 0.5 + 0.1 * seed, "n_vehicles": fleet, "n_requests": total - 1,
        "setting": f"{fleet}x{total - 1}", "dispatcher": method, "planner": "independent", "grouping": "rule",
        "seed": seed, "run_id": run_id, "version_numpy": "2.4.6"}))


@pytest.fixture
def results(tmp_path) -> Path:
    out = tmp_path / "results"
    for (method, seed), (rr, cr, t_atr, t_atc, collisions) in RUNS_2x4.items():
        write_run(out, f"a-{method}-{seed}", method=method, seed=seed, fleet=2, total=4, rr=rr, cr=cr,
                  t_atr=t_atr, t_atc=t_atc, collisions=collisions)
    write_run(out, "b-fcfs-0", method="fcfs", seed=0, fleet=10, total=30, rr=0.9, cr=0.8, t_atr=None, t_atc=None,
              collisions=0)
    failed = out / "c-broken"
    failed.mkdir()
    (failed / "failed.json").write_text(json.dumps({"run_id": "c-broken", "error": "MapError: bad map"}))
    return out


def test_table_gives_mean_and_sample_std_over_seeds_with_the_best_in_bold(results):
    report = make_report(results)
    table = pd.read_csv(report.table_csv).set_index(["setting", "metric", "method"]).sort_index()
    rr = table.loc[("2x4", "RR (%)", "distance_first")]
    assert (rr["mean"], rr["std"], rr["n"], rr["best"]) == (62.5, pytest.approx(17.677670), 2, True)
    assert table.loc[("2x4", "RR (%)", "fcfs"), ["mean", "std", "best"]].tolist() == [25.0, 0.0, False]
    assert table.loc[("2x4", "T_atc (s)", "distance_first"), "mean"] == 45.0
    assert table.loc[("2x4", "T_atc (s)", "fcfs"), "std"] == pytest.approx(14.142136)
    assert not table.loc[("2x4", "CR (%)")]["best"].any()           # a tie bolds nobody
    assert table.loc[("2x4", "collisions", "distance_first"), "best"]
    assert table.loc[("10x30", "RR (%)", "fcfs"), ["mean", "n"]].tolist() == [90.0, 1]
    assert np.isnan(table.loc[("10x30", "RR (%)", "fcfs"), "std"])

    markdown = report.table_md.read_text()
    assert "| setting | metric | Distance First | FCFS |" in markdown
    assert "| 2x4 | RR (%) | **62.5 ± 17.7** | 25.0 ± 0.0 |" in markdown
    assert "|  | T_atr (s) | **15.0 ± 7.1** | 30.0 ± 0.0 |" in markdown
    assert "|  | CR (%) | 25.0 ± 0.0 | 25.0 ± 0.0 |" in markdown
    assert "| 10x30 | RR (%) | – | 90.0 |" in markdown              # one seed: no ±; no fcfs run there
    assert markdown.index("| 2x4 |") < markdown.index("| 10x30 |")  # settings in numeric order
    latex = report.table_tex.read_text()
    assert r"2x4 & RR (\%) & \textbf{62.5 $\pm$ 17.7} & 25.0 $\pm$ 0.0 \\" in latex
    assert r"T\_atr (s)" in latex and latex.count(r"\midrule") == 2


def test_report_md_embeds_the_plots_and_lists_failures(results):
    report = make_report(results)
    text = report.markdown.read_text()
    assert "5 finished runs: 2 settings x 2 methods, 2 seeds." in text
    assert "`c-broken`: MapError: bad map" in text
    names = sorted(p.name for p in report.plots)
    assert names == ["dp_10x30.png", "dp_2x4.png", "rates_10x30.png", "rates_2x4.png"]
    for plot in report.plots:
        assert f"(plots/{plot.name})" in text
        assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert report.folder == results / "report"
    assert make_report(results).n_runs == 5                          # the report folder is not read back


def test_curves_and_slots_average_over_seeds(results):
    runs = load_results(results).runs
    assert set(runs["setting"]) == {"2x4", "10x30"}                # nominal settings from scenario.json
    curves = rate_curves(runs).set_index(["setting", "method", "t"])
    assert curves.loc[("2x4", "distance_first", 20.0), "RR"] == pytest.approx(62.5)
    assert curves.loc[("2x4", "distance_first", 10.0), "RR"] == pytest.approx(31.25)
    assert curves.loc[("2x4", "fcfs", 20.0), "CR"] == pytest.approx(25.0)
    slots = slot_penalties(runs).set_index(["setting", "method", "slot"])
    assert slots.loc[("2x4", "fcfs", 0), "DP"] == pytest.approx(0.55)


def test_fewshot_ablation(tmp_path):
    out = tmp_path / "fewshot"
    for k, rrs in {0: (0.5, 0.7), 3: (0.9, 0.9)}.items():
        for seed, rr in enumerate(rrs):
            write_run(out, f"k{k}-{seed}", method="vlm", seed=seed, fleet=2, total=4, rr=rr, cr=rr / 2,
                      t_atr=10.0, t_atc=20.0, collisions=0, memory=True, memory_k=k)
    (out / "sweep.json").write_text(json.dumps({"runs": [
        {"run_id": f"k{k}-{s}", "method": "codrivevlm", "params": {"memory.k": k}} for k in (0, 3) for s in (0, 1)]}))
    runs = load_results(out).runs
    assert sorted(set(runs["method"])) == ["codrivevlm memory.k=0", "codrivevlm memory.k=3"]
    table = fewshot_table(runs).set_index("K")
    assert table.loc[0, "RR_mean"] == pytest.approx(60.0) and table.loc[3, "RR_mean"] == pytest.approx(90.0)
    assert table.loc[0, "RR_std"] == pytest.approx(14.142136)
    report = make_report(out)
    assert "fewshot.png" in {p.name for p in report.plots}
    assert "## Few-shot ablation" in report.markdown.read_text()


def test_cli_prints_the_table_and_fails_cleanly_on_an_empty_folder(results, tmp_path):
    app = typer.Typer()
    app.command()(report_command)
    result = CliRunner().invoke(app, [str(results), "--metrics", "RR,T_atr", "--out", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    assert "**62.5 ± 17.7**" in result.output and "CR (%)" not in result.output
    assert (tmp_path / "rep" / "report.md").is_file()
    empty = CliRunner().invoke(app, [str(tmp_path / "nothing")])
    assert empty.exit_code == 2 and "no finished runs" in empty.output
    unknown = CliRunner().invoke(app, [str(results), "--metrics", "XX"])
    assert unknown.exit_code == 2 and "unknown metric" in unknown.output


def test_the_report_states_each_methods_distance_matrix(results):
    text = make_report(results).markdown.read_text()
    assert "Distance matrix per method: Distance First: euclidean; FCFS: euclidean." in text
    assert "do not all use the same distance" not in text
    write_run(results, "a-optimal-0", method="optimal", seed=0, fleet=2, total=4, rr=1.0, cr=0.5, t_atr=5.0,
              t_atc=9.0, collisions=0)   # optimal's default is road distance
    text = make_report(results).markdown.read_text()
    assert "Optimal: road." in text and "The methods do not all use the same distance matrix." in text


def test_runs_the_episode_marked_failed_are_listed_not_tabled(results):
    write_run(results, "d-fcfs-7", method="fcfs", seed=7, fleet=2, total=4, rr=1.0, cr=1.0, t_atr=1.0, t_atc=2.0,
              collisions=0)
    summary = json.loads((results / "d-fcfs-7" / "summary.json").read_text())
    (results / "d-fcfs-7" / "summary.json").write_text(json.dumps({**summary, "status": "failed",
                                                                    "error": "RuntimeError: policy bug"}))
    loaded = load_results(results)
    assert 7 not in set(loaded.runs["seed"])
    assert {Path(f["run_dir"]).name: f["error"] for f in loaded.failed}["d-fcfs-7"] == "RuntimeError: policy bug"
