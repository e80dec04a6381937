"""Reference geodesy for tests, straight from PROJ's own pipelines (pyproj), independent of
nbvplan's frames: ENU about an origin (PROJ's ``topocentric``), Earth-centred (``cart``).

The functions take and return what pymap3d's functions of the same names do (degrees and
metres, WGS84; arrays or scalars)."""

from __future__ import annotations

import functools

import numpy as np
from pyproj import Transformer
from pyproj.enums import TransformDirection


@functools.lru_cache(maxsize=32)
def _topocentric(lat0: float, lon0: float, h0: float) -> Transformer:
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        "+step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat0!r} +lon_0={lon0!r} +h_0={h0!r}")


@functools.lru_cache(maxsize=1)
def _cart() -> Transformer:
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        "+step +proj=cart +ellps=WGS84")


def _out(values, like):
    values = tuple(np.asarray(v, dtype=np.float64) for v in values)
    if np.ndim(like) == 0:
        return tuple(float(v) for v in values)
    return values


def geodetic2enu(lat, lon, h, lat0, lon0, h0):
    """WGS84 (lat, lon, h) -> (east, north, up) metres about (lat0, lon0, h0)."""
    e, n, u = _topocentric(float(lat0), float(lon0), float(h0)).transform(
        np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64),
        np.asarray(h, dtype=np.float64))
    return _out((e, n, u), lat)


def enu2geodetic(e, n, u, lat0, lon0, h0):
    """(east, north, up) metres about (lat0, lon0, h0) -> WGS84 (lat, lon, h)."""
    lon, lat, h = _topocentric(float(lat0), float(lon0), float(h0)).transform(
        np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64),
        np.asarray(u, dtype=np.float64), direction=TransformDirection.INVERSE)
    return _out((lat, lon, h), e)


def enu2ecef(e, n, u, lat0, lon0, h0):
    """(east, north, up) metres about (lat0, lon0, h0) -> Earth-centred metres."""
    lat, lon, h = enu2geodetic(e, n, u, lat0, lon0, h0)
    x, y, z = _cart().transform(np.asarray(lon), np.asarray(lat), np.asarray(h))
    return _out((x, y, z), e)


def enu2uvw(e, n, u, lat0, lon0):
    """An ENU direction at (lat0, lon0) -> the same direction in Earth-centred axes."""
    lat, lon = np.radians(lat0), np.radians(lon0)
    t = np.cos(lat) * u - np.sin(lat) * n
    w = np.sin(lat) * u + np.cos(lat) * n
    return _out((np.cos(lon) * t - np.sin(lon) * e, np.sin(lon) * t + np.cos(lon) * e, w), e)
