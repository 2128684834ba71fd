"""Episode recording (rerun .rrd); see base.Recorder for what the episode logs."""

from codrive_cli.recording.base import NullRecorder, Recorder, StepFrame

__all__ = ["NullRecorder", "Recorder", "StepFrame", "make_recorder"]


def make_recorder(enabled: bool):
    if not enabled:
        return NullRecorder()
    from codrive_cli.recording.rerun_recorder import RerunRecorder

    return RerunRecorder()
