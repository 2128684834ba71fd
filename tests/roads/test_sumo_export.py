"""`codrive map export`: our lane networks as SUMO networks, in our own frame, loadable by SUMO."""

import importlib.util
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections import defaultdict

import numpy as np
import pytest
from typer.testing import CliRunner

from codrive_cli.cli import app
from codrive_cli.roads import load_network
from support import REPO

runner = CliRunner()
TINY = "builtin:grid-3x3"


def parse_net(path):
    """(edges: id -> [lane shapes (K, 2)], external connections {(from, to, fromLane, toLane)}, location attrs)."""
    root = ET.parse(path).getroot()
    edges = {}
    for edge in root.iter("edge"):
        if edge.get("function") == "internal":
            continue
        edges[edge.get("id")] = [np.array([p.split(",")[:2] for p in lane.get("shape").split()], float)
                                 for lane in edge.iter("lane")]
    connections = {(c.get("from"), c.get("to"), int(c.get("fromLane")), int(c.get("toLane")))
                   for c in root.iter("connection") if not c.get("from").startswith(":")}
    return edges, connections, root.find("location").attrib


def distance_to_polyline(points, line):
    """(n,) [m]: each point's distance to the polyline (K, 2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("pkd,kd->pk", points[:, None] - a, ab) / np.maximum((ab**2).sum(1), 1e-12), 0, 1)
    foot = a + t[..., None] * ab
    return np.hypot(*(points[:, None] - foot).transpose(2, 0, 1)).min(axis=1)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "grid.net.xml"
    result = runner.invoke(app, ["map", "export", TINY, "-o", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output


def test_export_has_our_roads_lanes_and_junction_links_in_our_frame(exported):
    out, output = exported
    net = load_network(TINY)
    edges, connections, location = parse_net(out)
    road = [lane for lane in net.lanes if not lane.in_junction]
    directions = {(lane.key[0], lane.key[2] < 0) for lane in road}
    assert len(edges) == len(directions) and sum(map(len, edges.values())) == len(road)
    # The grid town has one connector lane per lane-to-lane link through a junction, and no U-turns.
    assert len(connections) == sum(lane.in_junction for lane in net.lanes)
    assert all(not (f.split("_")[0] == t.split("_")[0]) for f, t, _, _ in connections)
    assert f"{len(edges)} edges with {len(road)} lanes, {len(connections)} lane connections" in " ".join(output.split())
    assert location["netOffset"] == "0.00,0.00"
    # Every SUMO lane lies on one of our road lane centrelines, in our frame (no offset).
    for shapes in edges.values():
        for shape in shapes:
            nearest = net.lanes[net.node_lane[net.nearest_node(shape[len(shape) // 2])]]
            assert distance_to_polyline(shape, nearest.centerline).max() < 0.05


def test_export_is_strongly_connected_as_ours_is(exported):
    edges, connections, _ = parse_net(exported[0])
    onward = defaultdict(set)
    for f, t, _, _ in connections:
        onward[f].add(t)
    for start in edges:
        seen, stack = {start}, [start]
        while stack:
            for nxt in onward[stack.pop()] - seen:
                seen.add(nxt)
                stack.append(nxt)
        assert seen == set(edges), start


def test_sumo_loads_the_export_and_drives_across_it(exported, tmp_path):
    sumo = pytest.importorskip("sumo")
    edges, _, _ = parse_net(exported[0])
    names = sorted(edges)
    trips = "".join(f'<trip id="t{i}" depart="{i}" from="{a}" to="{b}"/>'
                    for i, (a, b) in enumerate(zip(names, reversed(names))) if a != b)
    (tmp_path / "trips.rou.xml").write_text(f"<routes>{trips}</routes>")
    run = subprocess.run([f"{sumo.SUMO_HOME}/bin/sumo", "-n", str(exported[0]), "-r", str(tmp_path / "trips.rou.xml"),
                          "--end", "600", "--tripinfo-output", str(tmp_path / "trips.xml"), "--no-step-log", "true"],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    arrived = ET.parse(tmp_path / "trips.xml").getroot().findall("tripinfo")
    assert len(arrived) == trips.count("<trip")


def _osm_grid():
    """The synthetic OSM grid of the OSM import tests."""
    spec = importlib.util.spec_from_file_location("osm_grid", REPO / "tests" / "osm" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.grid_osm()[0]


def test_georeferenced_export_maps_lon_lat_onto_our_frame(tmp_path):
    from codrive_cli.osm import import_map, parse_source

    (tmp_path / "grid.osm").write_text(_osm_grid())
    import_map(parse_source(str(tmp_path / "grid.osm")), tmp_path / "grid.xodr")
    result = runner.invoke(app, ["map", "export", str(tmp_path / "grid.xodr"), "-o", str(tmp_path / "grid.net.xml")])
    assert result.exit_code == 0, result.output
    sys.path.append(str(__import__("sumo").SUMO_HOME + "/tools"))
    import sumolib

    sumo_net = sumolib.net.readNet(str(tmp_path / "grid.net.xml"))
    net = load_network(str(tmp_path / "grid.xodr"))
    xy = net.node_xy[:: max(1, len(net.node_xy) // 20)]
    lon, lat = net.georef.xy_to_lonlat(xy[:, 0], xy[:, 1])
    back = np.array([sumo_net.convertLonLat2XY(a, b) for a, b in zip(lon, lat)])
    assert np.abs(back - xy).max() < 0.01
    _, connections, _ = parse_net(tmp_path / "grid.net.xml")
    assert connections   # the two directions of each street, one-way roads in the .xodr, meet at its junctions


@pytest.mark.parametrize("case", ["unknown map", "folder", "no netconvert"])
def test_bad_export_input_exits_2_and_writes_nothing(tmp_path, monkeypatch, case):
    spec, out = TINY, tmp_path / "out.net.xml"
    if case == "unknown map":
        spec = "builtin:nowhere"
    elif case == "folder":
        out = tmp_path
    else:   # neither the eclipse-sumo wheel nor a netconvert on PATH
        monkeypatch.setitem(sys.modules, "sumo", None)
        monkeypatch.setenv("PATH", str(tmp_path))
    before = set(tmp_path.rglob("*"))
    result = runner.invoke(app, ["map", "export", spec, "-o", str(out)])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.replace("│", "").split())
    assert {"unknown map": "unknown builtin map 'nowhere'", "folder": "it is a folder, not a file",
            "no netconvert": "netconvert not found"}[case] in text
    assert set(tmp_path.rglob("*")) == before
