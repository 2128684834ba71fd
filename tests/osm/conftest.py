"""Tiny synthetic OSM files written by the tests: a 3 x 3 grid of two-way streets near Helsinki, plus a one-way
spur leading out of it into nothing (vehicles could enter it but never leave)."""

import math

import pytest

LON0, LAT0 = 24.94, 60.17
SPACING_M = 150.0
DLAT = SPACING_M / 111_320.0
DLON = SPACING_M / (111_320.0 * math.cos(math.radians(LAT0)))


def grid_osm(highway: str = "residential", spur: bool = True) -> tuple[str, dict[int, tuple[float, float]], list]:
    """(OSM XML text, node id -> (lon, lat), ways as lists of node ids) of a 3 x 3 grid, 150 m apart."""
    nodes = {10 * i + j + 1: (LON0 + j * DLON, LAT0 + i * DLAT) for i in range(3) for j in range(3)}
    rows = [[10 * i + j + 1 for j in range(3)] for i in range(3)]
    ways = rows + [list(column) for column in zip(*rows)]
    if spur:  # one way east from the middle of the right column into nothing
        nodes[100] = (LON0 + 3 * DLON, LAT0 + DLAT)
        ways.append([13, 100])
    oneway = {len(ways) - 1} if spur else set()
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="codrive-tests">']
    lines += [f'  <node id="{k}" version="1" lat="{lat:.7f}" lon="{lon:.7f}"/>' for k, (lon, lat) in nodes.items()]
    for w, refs in enumerate(ways, start=1000):
        lines.append(f'  <way id="{w}" version="1">')
        lines += [f'    <nd ref="{r}"/>' for r in refs]
        lines.append(f'    <tag k="highway" v="{highway}"/>')
        lines += ['    <tag k="oneway" v="yes"/>'] if w - 1000 in oneway else []
        lines.append("  </way>")
    lines.append("</osm>")
    return "\n".join(lines) + "\n", nodes, ways


@pytest.fixture
def grid_file(tmp_path):
    text, _, _ = grid_osm()
    path = tmp_path / "grid.osm"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def grid_map(tmp_path_factory):
    """(network, OSM nodes, OSM ways) of the synthetic grid imported with the taxi defaults."""
    from codrive_cli.osm import import_map, parse_source
    from codrive_cli.roads import load_network

    folder = tmp_path_factory.mktemp("grid")
    text, nodes, ways = grid_osm()
    (folder / "grid.osm").write_text(text)
    import_map(parse_source(str(folder / "grid.osm")), folder / "grid.xodr")
    return load_network(str(folder / "grid.xodr")), nodes, ways
