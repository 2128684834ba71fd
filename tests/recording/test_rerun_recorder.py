"""Drive the recorder with hand-made frames, read the .rrd back and check what landed where."""

import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from codrive_cli.config.schema import Scenario
from codrive_cli.core.states import ASSIGNED, FREE, TO_DROPOFF, TO_PICKUP, WAITING
from codrive_cli.recording import geometry as geo
from codrive_cli.recording.base import StepFrame
from codrive_cli.recording.rerun_recorder import RerunRecorder
from codrive_cli.roads import load_network
from rrd_reader import Recording

DT = 0.1
STEPS = 25
N = 3


def vehicle_states(k: int) -> np.ndarray:
    i = np.arange(N, dtype=float)
    return np.stack([10 * i + k, i, 0.1 * i + 0.01 * k, np.full(N, 5.0)], axis=1)


def vehicle_status(k: int) -> np.ndarray:
    return np.array([FREE, TO_PICKUP if k < 12 else FREE, TO_DROPOFF])


def request_arrays(k: int):
    n = 2 if k < 15 else 3
    state = np.full(n, WAITING)
    if k >= 5:
        state[0] = ASSIGNED
    origin = np.arange(2 * n, dtype=float).reshape(n, 2)
    return np.arange(n), origin, origin + 20.0, state


def png(path: Path, value: int) -> Path:
    import cv2

    cv2.imwrite(str(path), np.full((8, 12, 3), value, dtype=np.uint8))
    return path


def dialogue(images):
    return {"model": "fake/model", "messages": [{"role": "system", "content": "sys"}, {"role": "user", "content": "q"}],
            "answer": "####[]", "parsed": [], "fallback_reason": None, "images": images,
            "usage": {"prompt_tokens": 3, "completion_tokens": 1}, "latency_s": 0.1, "cost_usd": None}


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Recording:
    run_dir = tmp_path_factory.mktemp("run")
    (run_dir / "images").mkdir()
    bev = [png(run_dir / "images" / f"bev{i}.png", 40 * i) for i in range(3)]
    recorder = RerunRecorder(flush_rows=10 * N)   # 25 steps: three flushes, the last one at close
    recorder.start(Scenario(), load_network("builtin:default"), run_dir)
    recorder.log_route(DT, 1, np.array([[10.0, 1.0], [30.0, 1.0], [30.0, 20.0]]), "pickup")
    for k in range(STEPS):
        t = (k + 1) * DT
        ids, origin, destination, state = request_arrays(k)
        recorder.log_step(StepFrame(t=t, vehicle_ids=np.arange(N), states=vehicle_states(k), status=vehicle_status(k),
                                    request_ids=ids, request_origin=origin, request_destination=destination,
                                    request_state=state, scalars={"response_rate": k / 100, "min_gap": 7.5}))
        if k in (0, 20):
            predicted = np.repeat(vehicle_states(k)[:, None, :], 21, axis=1)
            recorder.log_plan(t, np.arange(N), predicted, ((0, 2), (1,)), {"solve_ms": 2.0 + k, "converged": True})
        if k == 3:
            recorder.log_dialogue(t, "dispatch", dialogue([str(bev[0])]))
        if k == 9:
            recorder.log_dialogue(t, "dispatch", dialogue([str(bev[1].relative_to(run_dir))]))   # relative path
            recorder.log_dialogue(t, "grouping", dialogue([str(bev[2]), "images/missing.png"]))
            recorder.log_event(t, "request 0 assigned")
    path = recorder.close()
    assert path == run_dir / "episode.rrd"
    return Recording(path)


def test_one_entity_per_vehicle_with_a_row_every_step(recording):
    assert recording.entities("/world/vehicles/") == {f"/world/vehicles/{i}" for i in range(N)}
    for i in range(N):
        assert recording.rows[(f"/world/vehicles/{i}", False)] == STEPS
        assert recording.rows[(f"/world/vehicles/{i}", True)] == 1   # box, arrow, label: logged once
    times = recording.times_s("/world/vehicles/1", "Transform3D:translation")
    np.testing.assert_allclose(times, DT * np.arange(1, STEPS + 1), atol=1e-9)


def test_vehicle_pose_and_status_colour(recording):
    k = 17
    x, y, theta, _ = vehicle_states(k)[2]
    translation = recording.column("/world/vehicles/2", "Transform3D:translation")[k][0]
    np.testing.assert_allclose(translation, [x, y, 0.0], atol=1e-4)
    quat = recording.column("/world/vehicles/2", "Transform3D:quaternion")[k][0]
    np.testing.assert_allclose(quat, [0, 0, math.sin(theta / 2), math.cos(theta / 2)], atol=1e-6)
    colors = recording.column("/world/vehicles/1", "Boxes3D:colors")
    assert colors[0] == [int(geo.pack_colors(np.array(geo.VEHICLE_COLORS[TO_PICKUP])))]
    assert colors[12] == [int(geo.pack_colors(np.array(geo.VEHICLE_COLORS[FREE])))]
    box = recording.static["/world/vehicles/2"][0]
    np.testing.assert_allclose(box.column("Boxes3D:half_sizes").to_pylist()[0], [[2.35, 0.9, 0.75]], atol=1e-6)
    assert box.column("Boxes3D:labels").to_pylist()[0] == ["2"]
    np.testing.assert_allclose(box.column("Arrows3D:vectors").to_pylist()[0], [[0.8 * 4.7, 0, 0]], atol=1e-5)


def test_scalars_at_every_step(recording):
    values = recording.column("/metrics/response_rate", "Scalars:scalars")
    np.testing.assert_allclose(np.ravel(values), np.arange(STEPS) / 100)
    assert recording.rows[("/metrics/min_gap", False)] == STEPS


def test_one_text_document_per_vlm_call_and_one_image_per_file(recording):
    assert recording.rows[("/dialogue/dispatch", False)] == 2
    assert recording.rows[("/dialogue/grouping", False)] == 1
    assert recording.rows[("/bev/dispatch", False)] == 2
    assert recording.rows[("/bev/grouping", False)] == 1        # the missing file is reported, not logged
    warnings = recording.column("/log/events", "TextLog:text")
    assert any("missing BEV image images/missing.png" in str(w) for w in warnings)
    text = recording.column("/dialogue/dispatch", "TextDocument:text")[0]
    assert "# dispatch at t = 0.4 s" in str(text)


def test_requests_are_logged_when_their_set_changes(recording):
    assert recording.rows[("/world/requests/origins", False)] == 3    # at steps 0, 5 (assigned), 15 (spawn)
    labels = recording.column("/world/requests/origins", "Points3D:labels")
    assert labels[0] == ["r0 waiting", "r1 waiting"]
    assert labels[2] == ["r0 assigned", "r1 waiting", "r2 waiting"]
    destinations = recording.column("/world/requests/destinations", "Points3D:labels")
    assert destinations[0] == [] and destinations[1] == ["r0 dest"]


def test_route_is_cleared_when_the_vehicle_becomes_free(recording):
    strips = recording.column("/world/routes/1", "LineStrips3D:strips")
    assert [len(row) for row in strips] == [1, 0]               # the route, then an empty row at step 12
    np.testing.assert_allclose(strips[0][0], [[10, 1, 0.05], [30, 1, 0.05], [30, 20, 0.05]], atol=1e-5)
    assert recording.times_s("/world/routes/1", "LineStrips3D:strips") == pytest.approx([DT, 13 * DT])
    assert ("/world/routes/0", False) not in recording.rows     # never routed: nothing to clear


def test_plans_and_subgraphs(recording):
    assert recording.rows[("/world/plans", False)] == 2
    strips = recording.column("/world/plans", "LineStrips3D:strips")[0]
    assert len(strips) == N and len(strips[0]) == 21
    labels = recording.column("/world/subgraphs", "LineStrips3D:labels")
    assert labels[0] == ["subgraph 0: [0, 2]"]     # singletons draw no link
    np.testing.assert_allclose(np.ravel(recording.column("/planner/solve_ms", "Scalars:scalars")), [2.0, 22.0])
    assert ("/planner/converged", False) not in recording.rows   # booleans are not plotted


def test_static_map_version_and_blueprint(recording):
    for part in ("surface", "edges", "centerlines"):
        assert recording.rows[(f"/world/map/{part}", True)] == 1
    assert not any(path.startswith("/world/map") and not static for path, static in recording.rows)
    properties = recording.static["/__properties/codrive"][0]
    assert properties.column("rerun_sdk").to_pylist() == [[rr.__version__]]
    assert {"Map", "BEV dispatch", "Dispatch dialogue", "RR(t), CR(t)", "world", "bev/dispatch",
            "dialogue/dispatch"} <= recording.blueprint_strings


def test_rerun_cli_verifies_the_file(tmp_path):
    recorder = RerunRecorder()

    class Network:
        lanes = ()
        bounds = (0.0, 0.0, 10.0, 10.0)

    recorder.start(Scenario(), Network(), tmp_path)
    recorder.log_step(StepFrame(t=0.1, vehicle_ids=np.arange(2), states=np.zeros((2, 4)), status=np.zeros(2, int),
                                request_ids=np.arange(0), request_origin=np.zeros((0, 2)),
                                request_destination=np.zeros((0, 2)), request_state=np.zeros(0, int), scalars={}))
    path = recorder.close()
    rerun_cli = Path(sys.executable).with_name("rerun")
    result = subprocess.run([str(rerun_cli), "rrd", "verify", str(path)], capture_output=True, text=True,
                            env={"RERUN_ANALYTICS": "false", "PATH": "/usr/bin:/bin"})
    assert result.returncode == 0, result.stderr


def drive(recorder: RerunRecorder, run_dir: Path, steps: int = 16) -> None:
    """The fixture's first `steps` steps and its route, without plans, dialogues or events."""
    recorder.start(Scenario(), load_network("builtin:default"), run_dir)
    recorder.log_route(DT, 1, np.array([[10.0, 1.0], [30.0, 1.0], [30.0, 20.0]]), "pickup")
    for k in range(steps):
        ids, origin, destination, state = request_arrays(k)
        recorder.log_step(StepFrame(t=(k + 1) * DT, vehicle_ids=np.arange(N), states=vehicle_states(k),
                                    status=vehicle_status(k), request_ids=ids, request_origin=origin,
                                    request_destination=destination, request_state=state,
                                    scalars={"response_rate": k / 100}))


@pytest.mark.parametrize("background", [True, False])   # segments encoded and written on a thread, or inline
@pytest.mark.parametrize("flush_steps", [1, 12, 1000])   # 12: vehicle 1 becomes free right after a flush
def test_what_is_recorded_does_not_depend_on_when_buffers_are_sent(tmp_path, flush_steps, background):
    recorder = RerunRecorder(flush_rows=flush_steps * N, background_writes=background)
    drive(recorder, tmp_path)
    recording = Recording(recorder.close())
    assert recording.rows[("/world/vehicles/1", False)] == 16
    assert [len(row) for row in recording.column("/world/routes/1", "LineStrips3D:strips")] == [1, 0]
    assert recording.times_s("/world/routes/1", "LineStrips3D:strips") == pytest.approx([DT, 13 * DT])
    np.testing.assert_allclose(np.ravel(recording.column("/metrics/response_rate", "Scalars:scalars")),
                               np.arange(16) / 100)
    assert recording.rows[("/world/requests/origins", False)] == 3


def test_the_file_verifies_from_start_and_gets_steps_only_when_buffers_are_sent(tmp_path):
    recorder = RerunRecorder(flush_wall_s=math.inf)
    drive(recorder, tmp_path)
    path = tmp_path / "episode.rrd"
    check = subprocess.run([str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(path)],
                           capture_output=True, text=True, env={"RERUN_ANALYTICS": "false", "PATH": "/usr/bin:/bin"})
    assert check.returncode == 0, check.stderr   # a kill now would leave the map, the scenario and the layout
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # rerun: no footer at the end yet, so it scans the file
        early = Recording(path)
    assert early.rows[("/world/map/surface", True)] == 1 and "Map" in early.blueprint_strings
    assert not early.entities("/world/vehicles/")   # steps reach rerun only when the buffers are sent
    assert recorder.close() == path
    assert recorder.close() == path   # a second close is harmless
    assert Recording(path).rows[("/world/vehicles/0", False)] == 16
