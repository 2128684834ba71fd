import numpy as np
import typer
from typer.testing import CliRunner

from codrive_cli.config.schema import Scenario
from codrive_cli.recording.base import StepFrame
from codrive_cli.recording.rerun_recorder import RERUN_VERSION, RerunRecorder
from codrive_cli.recording.view import find_recording, recorded_version, view_command

app = typer.Typer()
app.command()(view_command)


class Network:
    lanes = ()
    bounds = (0.0, 0.0, 10.0, 10.0)


def record(run_dir):
    recorder = RerunRecorder()
    recorder.start(Scenario(), Network(), run_dir)
    recorder.log_step(StepFrame(t=0.1, vehicle_ids=np.arange(1), states=np.zeros((1, 4)), status=np.zeros(1, int),
                                request_ids=np.arange(0), request_origin=np.zeros((0, 2)),
                                request_destination=np.zeros((0, 2)), request_state=np.zeros(0, int), scalars={}))
    return recorder.close()


def test_without_a_display_the_command_is_printed(tmp_path, monkeypatch):
    rrd = record(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    result = CliRunner().invoke(app, [str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert f"rerun {rrd}" in result.output
    assert f"--web-viewer {rrd}" in result.output
    assert find_recording(rrd) == rrd
    assert recorded_version(rrd) == RERUN_VERSION


def test_a_run_without_recording_is_an_error(tmp_path):
    result = CliRunner().invoke(app, [str(tmp_path)])
    assert result.exit_code == 1
    assert "no recording at" in result.output
