"""First run: the kernels are compiled once, up front and announced, never behind a progress bar frozen at 0."""

import io

from rich.console import Console

from codrive_cli import warmup


def test_the_first_run_compiles_once_and_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(warmup, "cache_dir", lambda: tmp_path / "cache")   # a fresh installation's marker place
    assert not warmup.is_compiled()
    first = io.StringIO()
    warmup.ensure_compiled(Console(file=first, width=200))
    assert "compiled and cached in" in first.getvalue() and warmup.is_compiled()
    from codrive_cli.planning.admm import ilqr
    from codrive_cli.planning.traffic import starts
    assert starts.solve_groups.signatures and ilqr.ilqr_batch.signatures   # the threaded kernels too
    from codrive_cli.sim import junction_kernel, leader_kernel
    assert leader_kernel.leader_stops.signatures and junction_kernel.next_passages.signatures   # the stop lines'
    second = io.StringIO()
    warmup.ensure_compiled(Console(file=second, width=200))
    assert second.getvalue() == ""   # once only
