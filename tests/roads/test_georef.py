"""Georeference: the .xodr header's PROJ string and offset, lon/lat <-> the network's planar frame."""

import math

import numpy as np
import pytest

from codrive_cli.roads.georef import Georeference, read_georeference

UTM35 = "+proj=utm +zone=35 +ellps=WGS84 +datum=WGS84 +units=m +no_defs"


def _xodr(tmp_path, header_inner: str):
    path = tmp_path / "map.xodr"
    path.write_text(f'<?xml version="1.0"?>\n<OpenDRIVE>\n  <header revMajor="1" revMinor="4">{header_inner}</header>\n'
                    '  <road id="1" length="1"/>\n</OpenDRIVE>\n')
    return path


def test_header_is_parsed_like_netconvert_writes_it(tmp_path):
    path = _xodr(tmp_path, f'<geoReference>\n <![CDATA[\n {UTM35}\n]]>\n</geoReference>'
                           '<offset x="385424.12" y="6671459.42" z="-0.00" hdg="0"/>')
    assert read_georeference(path) == Georeference(UTM35, 385424.12, 6671459.42, 0.0, 0.0)


@pytest.mark.parametrize("inner", ["", "<geoReference>not a projection</geoReference>", "<geoReference/>"])
def test_missing_or_unusable_georeference_is_none(tmp_path, inner):
    assert read_georeference(_xodr(tmp_path, inner)) is None


def test_central_meridian_point_lands_at_the_offset():
    # UTM zone 35's central meridian is 27 deg E: on the equator easting 500 km, northing 0.
    geo = Georeference(UTM35, offset_x=500_000.0, offset_y=0.0)
    x, y = geo.lonlat_to_xy(27.0, 0.0)
    assert abs(float(x)) < 1e-6 and abs(float(y)) < 1e-6
    # One degree of latitude north along the meridian is 110.6 km on the UTM grid (k0 = 0.9996).
    _, y = geo.lonlat_to_xy(27.0, 1.0)
    assert float(y) == pytest.approx(0.9996 * 110_574.4, rel=1e-4)


def test_round_trip_with_a_rotated_offset():
    geo = Georeference(UTM35, offset_x=385_000.0, offset_y=6_671_000.0, offset_hdg=math.radians(30))
    rng = np.random.default_rng(0)
    lon, lat = 24.9 + rng.uniform(0, 0.05, 50), 60.15 + rng.uniform(0, 0.03, 50)
    x, y = geo.lonlat_to_xy(lon, lat)
    assert x.shape == (50,)
    back_lon, back_lat = geo.xy_to_lonlat(x, y)
    assert np.allclose(back_lon, lon, atol=1e-9) and np.allclose(back_lat, lat, atol=1e-9)
    # The rotation keeps distances: compare with the unrotated frame.
    plain = Georeference(UTM35, offset_x=385_000.0, offset_y=6_671_000.0)
    px, py = plain.lonlat_to_xy(lon, lat)
    assert np.allclose(np.hypot(x - x[0], y - y[0]), np.hypot(px - px[0], py - py[0]))
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    assert np.allclose(px, c * x - s * y) and np.allclose(py, s * x + c * y)


def test_builtin_maps_have_no_georeference():
    from codrive_cli.roads import load_network

    assert load_network("builtin:default").georef is None
