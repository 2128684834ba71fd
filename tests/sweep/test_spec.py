"""Sweep files expand into validated, uniquely named scenarios."""

from pathlib import Path

import pytest
import yaml
from support import REPO, tiny_scenario

from codrive_cli.sim.identity import run_id
from codrive_cli.sweep import SweepError, expand, load_sweep, restrict


@pytest.fixture
def sweep_file(tmp_path, write_scenario):
    write_scenario(tiny_scenario(), "tiny.yaml")

    def write(**spec) -> Path:
        path = tmp_path / "sweeps" / "sweep.yaml"
        path.parent.mkdir(exist_ok=True)
        path.write_text(yaml.safe_dump({"base": "../tiny.yaml", "out": str(tmp_path / "out"), **spec}))
        return path

    return write


def test_grid_methods_and_seeds_expand_to_their_product(sweep_file):
    spec = load_sweep(sweep_file(methods=["distance_first", "fcfs"], grid={"fleet.size": [2, 3]}, seeds=2))
    runs = expand(spec)
    assert len(runs) == 8
    assert len({r.run_id for r in runs}) == 8
    for r in runs:
        assert r.scenario.dispatcher.name == r.method
        assert r.scenario.fleet.size == r.params["fleet.size"]
        assert r.scenario.seed == r.seed
        assert r.run_id == run_id(r.scenario)
        assert r.scenario.requests.total == 6          # from the base file, relative to the sweep file
    assert sorted({(r.method, r.params["fleet.size"], r.seed) for r in runs}) == [
        (m, n, s) for m in ("distance_first", "fcfs") for n in (2, 3) for s in (0, 1)]


def test_methods_may_set_several_fields_and_presets_are_known(sweep_file):
    spec = load_sweep(sweep_file(methods=[{"label": "optimal-road", "set": {"dispatcher.name": "optimal",
                                                                            "dispatcher.distance": "road"}},
                                          "codrivevlm"], seeds=[4]))
    first, second = expand(spec)
    assert (first.method, first.scenario.dispatcher.name, first.scenario.dispatcher.distance) == \
        ("optimal-road", "optimal", "road")
    assert second.scenario.dispatcher.name == "vlm"
    assert second.scenario.planner.grouping == "vlm" and second.scenario.memory.enabled
    assert first.seed == second.seed == 4


def test_an_invalid_point_names_its_field(sweep_file):
    spec = load_sweep(sweep_file(grid={"fleet.size": [2, 0]}))
    with pytest.raises(SweepError) as info:
        expand(spec)
    assert "1 invalid point" in str(info.value)
    assert "fleet.size" in str(info.value) and "{'fleet.size': 0}" in str(info.value)


def test_points_that_resolve_to_the_same_scenario_are_rejected(sweep_file):
    spec = load_sweep(sweep_file(grid={"output.record": [True, False]}))   # output is not part of the hash
    with pytest.raises(SweepError, match="the same scenario"):
        expand(spec)


def test_bad_sweep_files(tmp_path, sweep_file):
    with pytest.raises(SweepError, match="not found"):
        load_sweep(tmp_path / "nope.yaml")
    with pytest.raises(SweepError, match="grid"):
        load_sweep(sweep_file(grid={"fleet.size": []}))
    with pytest.raises(SweepError, match="seeds"):
        load_sweep(sweep_file(seeds=0))
    with pytest.raises(SweepError, match="unknown_key"):
        load_sweep(sweep_file(unknown_key=1))


def test_command_line_restrictions(sweep_file):
    spec = load_sweep(sweep_file(methods=["distance_first", "fcfs", "optimal"], grid={"fleet.size": [2, 3]}, seeds=5))
    narrowed = restrict(spec, methods="fcfs,idle_first", seeds="2", grid=["fleet.size=4"],
                        overrides=["timing.duration_s=10"])
    assert [m.label for m in narrowed.methods] == ["fcfs", "idle_first"]
    assert narrowed.seeds == (0, 1)
    assert narrowed.grid == {"fleet.size": (4,)}
    runs = expand(narrowed)
    assert len(runs) == 4
    assert all(r.scenario.timing.duration_s == 10 for r in runs)
    assert restrict(spec, seeds="3,7").seeds == (3, 7)
    assert restrict(spec, seeds="[5]").seeds == (5,)


@pytest.mark.parametrize("name, settings, methods", [("paper_table2", 5, 5), ("paper_fewshot", 1, 1)])
def test_shipped_paper_sweeps_expand(name, settings, methods):
    spec = load_sweep(REPO / "scenarios" / "sweeps" / f"{name}.yaml")
    runs = expand(restrict(spec, seeds="1"))
    grid_points = 6 if name == "paper_fewshot" else 1
    assert len(runs) == settings * methods * grid_points
    assert len({r.run_id for r in runs}) == len(runs)
    if name == "paper_table2":
        assert {f"{r.scenario.fleet.size}x{r.scenario.requests.total}" for r in runs} == \
            {"10x30", "15x30", "15x40", "20x40", "25x40"}
        assert {r.method for r in runs} == {"distance_first", "idle_first", "fcfs", "mixed_first", "optimal"}
    else:
        assert sorted(r.scenario.memory.k for r in runs) == [0, 1, 2, 3, 4, 5]
        assert all(r.scenario.dispatcher.name == "vlm" and not r.scenario.memory.reflection for r in runs)


def test_every_method_sees_one_distance_matrix_unless_the_sweep_varies_it(sweep_file, tmp_path, write_scenario):
    methods = ["distance_first", "optimal"]
    pinned = expand(load_sweep(sweep_file(methods=methods)))
    assert {r.method: r.scenario.dispatcher.distance for r in pinned} == {"distance_first": "euclidean",
                                                                         "optimal": "euclidean"}
    road = expand(load_sweep(sweep_file(methods=methods, distance="road")))
    assert {r.scenario.dispatcher.distance for r in road} == {"road"}
    varied = expand(load_sweep(sweep_file(methods=["optimal"], grid={"dispatcher.distance": ["euclidean", "road"]})))
    assert sorted(r.scenario.dispatcher.distance for r in varied) == ["euclidean", "road"]
    write_scenario(tiny_scenario(dispatcher={"name": "fcfs", "distance": "manhattan"}), "tiny.yaml")
    from_file = expand(load_sweep(sweep_file(methods=methods)))
    assert {r.scenario.dispatcher.distance for r in from_file} == {"manhattan"}   # the base file's choice stands


def test_paper_table2_compares_optimal_on_the_papers_euclidean_distance():
    runs = expand(restrict(load_sweep(REPO / "scenarios" / "sweeps" / "paper_table2.yaml"), seeds="1"))
    assert {r.method for r in runs} >= {"distance_first", "optimal"}
    assert {r.scenario.dispatcher.distance for r in runs} == {"euclidean"}


@pytest.mark.parametrize("path", sorted((REPO / "scenarios" / "sweeps").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_sweep_expands(path):
    """Every point of every shipped sweep is a valid scenario (the pooling sweeps switch a city scenario to the
    `independent` planner, which takes none of the city preset's cooperative options)."""
    runs = expand(restrict(load_sweep(path), seeds="1"))
    assert runs and len({r.run_id for r in runs}) == len(runs)
