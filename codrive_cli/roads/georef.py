"""Georeference of a map: geographic (lon, lat) <-> the network's planar frame [m].

OpenDRIVE headers carry `<geoReference>` (a PROJ string, e.g. netconvert's
`+proj=utm +zone=35 +ellps=WGS84 +datum=WGS84 +units=m +no_defs`) and `<offset x y z hdg>`. The network's
frame is the .xodr file's own right-handed frame (see roads/opendrive.py), and a projected point is

    (e, n) = R(hdg) (x, y) + (offset_x, offset_y)

(netconvert writes hdg = 0 and the offset that moves the map's south-west corner to the origin).

    georef = net.georef                       # None when the map has no georeference
    x, y = georef.lonlat_to_xy(lon, lat)      # numpy arrays in, numpy arrays out
    lon, lat = georef.xy_to_lonlat(x, y)
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

_WGS84 = "EPSG:4326"


@dataclass(frozen=True)
class Georeference:
    """proj: PROJ string of the projected frame; offset_x/y/z [m] and offset_hdg [rad] from the map frame to it."""

    proj: str
    offset_x: float = 0.0
    offset_y: float = 0.0
    offset_z: float = 0.0
    offset_hdg: float = 0.0

    @cached_property
    def _transformers(self):
        from pyproj import CRS, Transformer  # imported on first use: most maps never need it

        crs = CRS.from_user_input(self.proj)
        return (
            Transformer.from_crs(_WGS84, crs, always_xy=True),
            Transformer.from_crs(crs, _WGS84, always_xy=True),
        )

    def lonlat_to_xy(self, lon, lat) -> tuple[np.ndarray, np.ndarray]:
        """lon, lat [deg] (arrays of one shape, or scalars) -> x, y [m] in the network frame (same shape)."""
        east, north = self._transformers[0].transform(np.asarray(lon, float), np.asarray(lat, float))
        de, dn = np.asarray(east) - self.offset_x, np.asarray(north) - self.offset_y
        c, s = math.cos(self.offset_hdg), math.sin(self.offset_hdg)
        return c * de + s * dn, -s * de + c * dn

    def xy_to_lonlat(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """x, y [m] in the network frame -> lon, lat [deg] (same shape)."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        c, s = math.cos(self.offset_hdg), math.sin(self.offset_hdg)
        east, north = c * x - s * y + self.offset_x, s * x + c * y + self.offset_y
        lon, lat = self._transformers[1].transform(east, north)
        return np.asarray(lon), np.asarray(lat)


def read_georeference(path: str | Path) -> Georeference | None:
    """The georeference in an OpenDRIVE file's header, or None when it has none (or an unusable one).

    Reads only up to the end of `<header>`, so it costs nothing on large files.
    """
    proj = None
    offset = {}
    try:
        for event, elem in ET.iterparse(str(path), events=("end",)):
            if elem.tag == "geoReference":
                proj = " ".join((elem.text or "").split()) or None
            elif elem.tag == "offset":
                offset = dict(elem.attrib)
            elif elem.tag == "header":
                break
    except (ET.ParseError, OSError):
        return None
    if not proj:
        return None
    try:
        from pyproj import CRS

        CRS.from_user_input(proj)
    except Exception:  # noqa: BLE001 - pyproj raises several types; an unusable string is no georeference
        return None

    def number(key: str) -> float:
        try:
            value = float(offset.get(key, 0.0))
        except ValueError:
            return 0.0
        return value if math.isfinite(value) else 0.0

    return Georeference(proj, number("x"), number("y"), number("z"), number("hdg"))
