"""A sweep killed with SIGKILL takes its workers with it (issue 31, item 8): none is left running its episode
beside a resumed sweep."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from support import tiny_scenario

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads processes from /proc")


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return fields[0], int(fields[1])


def _running(pid: int) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[0] not in "ZX"   # a zombie has ended; only its exit status is left


def _workers(parent: int) -> list[int]:
    """The pool workers among `parent`'s children (multiprocessing's spawn entry point in their command)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (_stat(int(entry.name)) or ("", 0))[1] == parent:
            try:
                command = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if b"spawn_main" in command:
                found.append(int(entry.name))
    return found


def _wait_for(condition, deadline_s: float, poll_s: float = 0.1):
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    return condition()


@pytest.mark.slow
def test_sigkill_of_a_sweep_ends_its_workers(tmp_path, write_scenario):
    write_scenario(tiny_scenario(timing={"duration_s": 3600.0}), "long.yaml")   # minutes each: still running
    out = tmp_path / "out"
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(yaml.safe_dump({"base": "long.yaml", "out": str(out), "methods": ["fcfs"], "seeds": 2}))
    log = tmp_path / "sweep.log"
    with log.open("w") as sink:
        sweeper = subprocess.Popen([sys.executable, "-m", "codrive_cli.cli", "sweep", str(sweep), "-j", "2", "-q"],
                                   cwd=tmp_path, stdout=sink, stderr=subprocess.STDOUT)
    workers: list[int] = []
    try:
        # both episodes under way: their run folders hold scenario.json (the first run may compile first)
        started = _wait_for(lambda: sweeper.poll() is None and len(list(out.glob("*/scenario.json"))) == 2, 300)
        assert started, log.read_text()
        workers = _wait_for(lambda: len(_workers(sweeper.pid)) == 2 and _workers(sweeper.pid), 30)
        assert workers and all(_running(pid) for pid in workers)
        sweeper.send_signal(signal.SIGKILL)
        sweeper.wait()
        gone = _wait_for(lambda: not any(_running(pid) for pid in workers), 5.0)
        assert gone, f"workers {[pid for pid in workers if _running(pid)]} outlived their sweep"
        assert list(out.glob("*/summary.json")) == []   # no worker published a run after the sweep died
    finally:
        if sweeper.poll() is None:
            sweeper.kill()
        for pid in workers:   # without the fix they would run on for minutes
            if _running(pid):
                os.kill(pid, signal.SIGKILL)
