"""Background trips from SUMO route files (traffic/sumo_routes.py) on the default town exported to SUMO."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from codrive_cli.config import validate
from codrive_cli.roads.georef import Georeference
from codrive_cli.roads.loader import load_network
from codrive_cli.sim.world import build_world
from codrive_cli.traffic.flows import TrafficError, lane_places
from codrive_cli.traffic.options import SumoRoutes
from codrive_cli.traffic.sumo_routes import SumoNet, _to_map, read_net, sumo_trips
from support import rejected_run, tiny_scenario

DURATION_S = 120.0
# Edges of the default town (roads/sumo_export.py names them road_section_f|b): 15_0_f runs east along y = 300 with
# two lanes (lane 0 the rightmost, y = 294.75), 10_0_b west along y = 150, 11_0_b south along x = 150, all 126 m.
ROUTES = """<routes>
  <vType id="car" vClass="passenger" length="4.5"/>
  <vType id="bike" vClass="bicycle"/>
  <route id="r1" edges="15_0_f 11_0_b"/>
  <vehicle id="v0" depart="5" route="r1" departPos="20" arrivalPos="-10"/>
  <vehicle id="v1" depart="1:10" type="car" departLane="1"><route edges="15_0_f"/></vehicle>
  <trip id="t0" depart="3" from="10_0_b" to="11_0_b" via="12_0_b"/>
  <vehicle id="b0" depart="2" type="bike" route="r1"/>
  <vehicle id="late" depart="500" route="r1"/>
  <person id="p0" depart="0"><walk edges="10_0_f"/></person>
</routes>
"""


@pytest.fixture(scope="module")
def town():
    return load_network("builtin:default")


@pytest.fixture(scope="module")
def net_path(town, tmp_path_factory) -> Path:
    from codrive_cli.roads.sumo_export import ExportError, export_sumo

    try:
        return export_sumo(town, tmp_path_factory.mktemp("net") / "default.net.xml").out
    except ExportError as exc:   # no netconvert (the eclipse-sumo wheel)
        pytest.skip(str(exc))


def trips(town, net_path, tmp_path, text, rng=0, **options):
    (tmp_path / "a.rou.xml").write_text(text)
    cfg = SumoRoutes(routes=tmp_path / "a.rou.xml", net=net_path, **options)
    return sumo_trips(cfg, DURATION_S, lane_places(town), np.random.default_rng(rng))


def flow(**attributes) -> str:
    attrs = " ".join(f'{k}="{v}"' for k, v in attributes.items())
    return f'<routes><flow id="f" from="10_0_b" to="11_0_b" {attrs}/></routes>'


def test_vehicles_and_trips_start_and_end_at_the_lane_nodes_nearest_their_edge_positions(town, net_path, tmp_path):
    t, origin, destination, events = trips(town, net_path, tmp_path, ROUTES)
    assert t.tolist() == [3.0, 5.0, 70.0]   # t0, v0, v1; the bicycle skipped, `late` after the episode
    xy, heading = town.node_xy, np.degrees(town.node_heading)
    expected = {  # start, end: the SUMO lane point (x, y) and its direction [deg]
        "t0": ((288.0 - 5.0, 151.75, 180), (148.25, 162.0, -90)),       # base: the default length; max: the end
        "v0": ((12.0 + 20.0, 294.75, 0), (148.25, 288.0 - 116.0, -90)),  # departPos 20; arrivalPos -10 of 126 m
        "v1": ((12.0 + 4.5, 298.25, 0), (138.0, 294.75, 0)),            # departLane 1, the type's length; lane 0
    }
    for k, (start, end) in enumerate(expected.values()):
        for node, (x, y, direction) in ((origin[k], start), (destination[k], end)):
            nearest = np.hypot(*(xy[lane_places(town).nodes] - (x, y)).T).min()
            assert math.hypot(*(xy[node] - (x, y))) <= nearest + 1e-9 < 1.5
            assert abs((heading[node] - direction + 180) % 360 - 180) < 1.0
    assert "3 vehicles from 5 vehicle, trip and flow elements" in events[0]
    assert "1 departing after the episode's 120 s dropped" in events[0]
    assert events[1].endswith("2 not passenger cars skipped (1 bicycle, 1 person)")


@pytest.mark.parametrize("attributes, count", [
    ({"begin": 0, "end": 600, "vehsPerHour": 1800}, 60),           # every 2 s, cut at the episode's end
    ({"begin": 30, "end": 90, "period": 10}, 6),
    ({"begin": 0, "end": 60, "number": 4}, 4),
    ({"begin": 0, "period": 5, "number": 3}, 3),
    ({"begin": 0, "end": 120, "probability": 0.5}, (40, 80)),      # binomial(120, 0.5)
    ({"begin": 0, "end": 120, "period": "exp(0.5)"}, (40, 80)),    # Poisson, mean 60
])
def test_flows_replay_their_rates(town, net_path, tmp_path, attributes, count):
    t = trips(town, net_path, tmp_path, flow(**attributes))[0]
    low, high = count if isinstance(count, tuple) else (count, count)
    assert low <= len(t) <= high
    assert (np.diff(t) >= 0).all() and t.min() >= attributes["begin"] and t.max() < DURATION_S
    if "vehsPerHour" in attributes:
        assert np.allclose(np.diff(t), 2.0) and t[0] == 0.0


def test_random_positions_are_drawn_with_the_seed(town, net_path, tmp_path):
    text = flow(begin=0, end=60, period=5, departPos="random", arrivalPos="random")
    first, again = trips(town, net_path, tmp_path, text, rng=3), trips(town, net_path, tmp_path, text, rng=3)
    other = trips(town, net_path, tmp_path, text, rng=4)
    assert np.array_equal(first[1], again[1]) and np.array_equal(first[2], again[2])
    assert len(set(first[1].tolist())) > 3 and not np.array_equal(first[1], other[1])


@pytest.mark.parametrize("text, reason", [
    ('<vehicle id="v7" depart="1"><route edges="15_0_f nowhere"/></vehicle>', "vehicle 'v7': route edges: edge "
     "'nowhere' is not in the network"),
    ('<trip id="t1" depart="1" from="10_0_b" to="11_0_b" departPos="far"/>', "trip 't1': departPos='far' is not a "
     "number"),
    ('<trip id="t2" depart="1" from="10_0_b" to="11_0_b" departPos="500"/>', "trip 't2': departPos='500' lies off"),
    ('<flow id="f1" begin="0" end="60" from="10_0_b" to="11_0_b"/>', "flow 'f1': a flow needs a rate"),
    ('<flow id="f2" begin="0" end="60" period="x" from="10_0_b" to="11_0_b"/>', "flow 'f2': period='x' is not"),
    ('<vehicle id="v8" depart="triggered" route="r1"/>', "vehicle 'v8': depart='triggered' is not supported"),
    ('<vehicle id="v9" depart="1" route="r9"/>', "vehicle 'v9': route='r9' is not defined"),
    ('<vehicle id="v10" depart="1" type="truck" route="r1"/>', "vehicle 'v10': type='truck' is not defined"),
    ('<trip id="t3" depart="1" fromTaz="a" toTaz="b"/>', "trip 't3': no route"),
])
def test_bad_route_files_name_the_file_element_and_attribute(town, net_path, tmp_path, text, reason):
    with pytest.raises(TrafficError, match=f"a.rou.xml: {reason}"):
        trips(town, net_path, tmp_path, f'<routes><route id="r1" edges="15_0_f"/>{text}</routes>')


def test_an_end_far_from_every_lane_node_heading_its_way_names_the_vehicle(town, tmp_path):
    net = tmp_path / "far.net.xml"
    net.write_text('<net><location netOffset="0.00,0.00" projParameter="!"/><edge id="e" from="a" to="b">'
                   '<lane id="e_0" index="0" length="50" shape="1000,1000 1050,1000"/></edge>'
                   '<edge id="w" from="b" to="a"><lane id="w_0" index="0" length="126" shape="288,148.25 162,148.25"/>'
                   '</edge></net>')
    with pytest.raises(TrafficError, match="vehicle 'v0': its start at \\(1005.0, 1000.0\\): no lane node"):
        trips(town, net, tmp_path, '<routes><vehicle id="v0" depart="0"><route edges="e"/></vehicle></routes>')
    # on our lane's position but against its direction (w runs west on the eastbound lane): no node heading its way
    with pytest.raises(TrafficError, match="vehicle 'v1': its start .* heading its way"):
        trips(town, net, tmp_path, '<routes><vehicle id="v1" depart="0"><route edges="w"/></vehicle></routes>',
              snap_radius_m=3.0)


def test_a_projected_net_is_taken_into_the_map_frame_through_lon_lat():
    """SUMO's xy = projected + netOffset, ours = projected - offset: a net whose netOffset is 100 m east and 50 m north
    of -offset puts every point 100 m east and 50 m north of ours."""
    proj = "+proj=utm +zone=35 +ellps=WGS84 +datum=WGS84 +units=m +no_defs"
    ours = Georeference(proj, 385000.0, 6670000.0)
    net = SumoNet(Path("x.net.xml"), {}, Georeference(proj, 385000.0 - 100.0, 6670000.0 - 50.0))
    sumo = np.array([[100.0, 50.0, 0.0], [400.0, 350.0, math.pi / 2]])
    xy, heading = _to_map(sumo, net, type("Map", (), {"georef": ours})())
    assert np.allclose(xy, [[0.0, 0.0], [300.0, 300.0]], atol=1e-6) and np.allclose(heading, sumo[:, 2], atol=1e-6)


def test_read_net_takes_normal_edges_and_lanes_for_cars(town, net_path, tmp_path):
    net = read_net(net_path)
    assert "15_0_f" in net.edges and not any(e.startswith(":") for e in net.edges) and net.projection is None
    assert len(net.edges["15_0_f"]) == 2 and all(lane.cars for lane in net.edges["15_0_f"])
    walk = tmp_path / "walk.net.xml"
    walk.write_text('<net><edge id="e"><lane id="e_0" index="0" allow="pedestrian" length="5" shape="0,0 5,0"/>'
                    '<lane id="e_1" index="1" disallow="pedestrian" length="5" shape="0,3 5,3"/></edge></net>')
    assert [lane.cars for lane in read_net(walk).edges["e"]] == [False, True]
    with pytest.raises(TrafficError, match="vehicle 'v0': departLane='0': that lane of edge 'e' does not allow"):
        trips(town, walk, tmp_path, '<routes><vehicle id="v0" depart="0" departLane="0"><route edges="e"/>'
              '</vehicle></routes>')


# --- in the scenario ------------------------------------------------------------------------------------------------

def scenario(routes: str, net: str, **traffic) -> dict:
    return tiny_scenario(requests={"model": "none"}, timing={"duration_s": DURATION_S},
                         traffic={"model": "sumo", "sumo": {"routes": routes, "net": net}, **traffic})


def test_the_world_takes_the_route_files_trips_with_their_cooperative_share(net_path, tmp_path):
    (tmp_path / "a.rou.xml").write_text(ROUTES)
    (tmp_path / "b.rou.xml").write_text(flow(begin=0, end=60, period=2))
    world = build_world(validate(scenario([str(tmp_path / "a.rou.xml"), str(tmp_path / "b.rou.xml")],
                                          str(net_path), cav_share=1.0)))
    background = world.background.trips
    assert len(background) == 3 + 30 and background.cooperative.all()
    assert any("SUMO routes" in e for e in background.events)


def test_model_sumo_needs_its_section():
    with pytest.raises(Exception, match="traffic.model: sumo needs traffic.sumo"):
        validate(tiny_scenario(traffic={"model": "sumo"}))


def test_a_route_file_with_an_unknown_edge_exits_2_naming_the_vehicle_and_edge(net_path, tmp_path, write_scenario):
    (tmp_path / "bad.rou.xml").write_text('<routes><vehicle id="veh42" depart="0"><route edges="15_0_f 99_0_f"/>'
                                          '</vehicle></routes>')
    (tmp_path / "town.net.xml").write_bytes(net_path.read_bytes())
    path = write_scenario(scenario("bad.rou.xml", "town.net.xml"))   # relative to the scenario's folder
    text = rejected_run(path, tmp_path / "out")
    assert "vehicle 'veh42'" in text and "edge '99_0_f' is not in the network" in text
