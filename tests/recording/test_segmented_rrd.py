"""The recorder's .rrd verifies with plain `rerun rrd verify` when cut at any point (what a SIGKILL mid-write leaves),
and becomes one ordinary stream with one footer at close."""

from __future__ import annotations

import math
import os
import shutil
import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from codrive_cli.config.schema import Scenario
from codrive_cli.recording import segmented_rrd
from codrive_cli.recording.base import StepFrame
from codrive_cli.recording.rerun_recorder import RerunRecorder
from codrive_cli.recording.segmented_rrd import join_segments
from codrive_cli.roads import load_network

N = 3
STEPS = 40
RERUN = str(Path(sys.executable).with_name("rerun"))
ENV = {**os.environ, "RERUN_ANALYTICS": "false"}


def verify(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, env=ENV)


def stream_headers(data: bytes) -> list[int]:
    """Offsets of the RRD stream headers, walking the framing as rerun's decoder does."""
    headers, pos = [], 0
    while pos + 12 <= len(data):
        assert data[pos:pos + 4] == b"RRF2", pos
        headers.append(pos)
        pos += 12
        while pos + 16 <= len(data) and data[pos:pos + 4] != b"RRF2":
            kind, length = struct.unpack_from("<QQ", data, pos)
            pos += 16 + length
            if kind == 0:   # end of stream: the 32-byte StreamFooter follows
                assert data[pos + 20:pos + 28] == b"RRF2FOOT"
                pos += 32
                break
    return headers


def vehicle_rows(path: Path) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # a cut file has no footer at its end: rerun warns and scans it
        chunks = RrdReader(path).stream().to_chunks()
    return sum(c.num_rows for c in chunks if c.entity_path.startswith("/world/vehicles/") and not c.is_static)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(the file as a kill after the last flush leaves it; the closed file)."""
    run_dir = tmp_path_factory.mktemp("run")
    # a segment every 8 steps, 5 in all, each on disk when log_step returns
    recorder = RerunRecorder(flush_rows=8 * N, flush_wall_s=math.inf, background_writes=False)
    recorder.start(Scenario(), load_network("builtin:default"), run_dir)
    for k in range(STEPS):
        states = np.stack([np.arange(N) * 10.0 + k, np.arange(N), np.zeros(N), np.full(N, 5.0)], axis=1)
        recorder.log_step(StepFrame(t=(k + 1) * 0.1, vehicle_ids=np.arange(N), states=states,
                                    status=np.zeros(N, int), request_ids=np.arange(0),
                                    request_origin=np.zeros((0, 2)), request_destination=np.zeros((0, 2)),
                                    request_state=np.zeros(0, int), scalars={"response_rate": k / 100}))
        if k == 20:
            recorder.log_event((k + 1) * 0.1, "an event in one segment only")
    killed = tmp_path_factory.mktemp("killed") / "episode.rrd"
    shutil.copy(run_dir / "episode.rrd", killed)
    return killed, recorder.close()


def test_a_file_cut_anywhere_after_its_first_stream_verifies(recorded, tmp_path):
    killed, _ = recorded
    data = killed.read_bytes()
    headers = stream_headers(data)
    assert len(headers) == 1 + STEPS // 8   # static data and blueprint, then one segment per 8 steps
    first_end = headers[1]
    cuts = sorted({first_end, len(data), *(h + d for h in headers[1:] for d in (0, 5, 12, 13, 28, 29, 500)),
                   *np.linspace(first_end, len(data), 12).astype(int).tolist()})
    rows = []
    for cut in cuts:
        path = tmp_path / f"cut{cut}.rrd"
        path.write_bytes(data[:cut])
        check = verify(path)   # default flags: footers checked
        assert check.returncode == 0, (cut, check.stderr)
        rows.append(vehicle_rows(path))
    assert rows == sorted(rows) and rows[0] == 0 and rows[-1] == STEPS * N   # each cut keeps all before it


def test_a_killed_file_lists_one_recording_and_its_blueprint(recorded):
    killed, _ = recorded
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(killed)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    assert reader.recordings()[0].application_id == "codrive"


def test_close_leaves_one_stream_with_one_complete_footer(recorded):
    killed, closed = recorded
    assert verify(closed).returncode == 0
    assert stream_headers(closed.read_bytes()) == [0]
    assert sorted(p.name for p in closed.parent.iterdir()) == ["episode.rrd"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # a footer at the end: no legacy-format warning
        reader = RrdReader(closed)
        store = reader.store()   # random access through the footer's chunk index
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    indexed = {c.entity_path for c in store.stream().to_chunks()}
    assert {"/world/vehicles/0", "/world/map/surface", "/metrics/response_rate", "/log/events"} <= indexed
    assert vehicle_rows(closed) == vehicle_rows(killed) == STEPS * N


def test_a_killed_file_can_be_joined_afterwards(recorded, tmp_path):
    killed, _ = recorded
    path = tmp_path / "episode.rrd"
    data = killed.read_bytes()
    headers = stream_headers(data)
    path.write_bytes(data[:headers[-1] + 100])   # the last segment cut short
    assert join_segments(path)
    assert verify(path).returncode == 0 and stream_headers(path.read_bytes()) == [0]
    assert vehicle_rows(path) == vehicle_rows(killed) - 8 * N   # all but the cut segment


def test_a_failed_join_leaves_the_segmented_file(recorded, tmp_path, monkeypatch):
    killed, _ = recorded
    path = tmp_path / "episode.rrd"
    shutil.copy(killed, path)
    monkeypatch.setattr(segmented_rrd, "rerun_cli", lambda: "/bin/false")
    with pytest.warns(RuntimeWarning, match="stays segmented"):
        assert not join_segments(path)
    assert path.read_bytes() == killed.read_bytes() and verify(path).returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode.rrd"]
