"""The lost-person prior from the command line: ``ipp:LAT,LON`` rings or a probability raster,
as a density at each vertex of the mesh (:mod:`nbvplan.prior` has the model).

- ``ipp:LAT,LON``: the initial planning point in WGS84 degrees, put in the mesh frame through
  its :class:`~nbvplan.io.frames.MeshFrame` (horizontal position only); the rings are
  horizontal distances in the mesh frame's metres (a projected frame's grid metres: within
  0.04 % of ground metres in a UTM zone).
- a raster (GeoTIFF, or anything GDAL reads), band 1 the probability (or any non-negative
  score) per cell, in any CRS: every vertex is put in the raster's CRS through the mesh frame
  (PROJ) and takes the value of the cell it falls in (nearest, not interpolated:
  :func:`nbvplan.prior.raster_cells`); nodata and cells off the raster count 0. A raster's
  cells need not be equal in area: a geographic (degree) raster's cells shrink with the
  cosine of the latitude, under 0.1 % across a few kilometres, which is left as it is.
"""

from __future__ import annotations

import math
import os
import re

import numpy as np

from nbvplan.errors import InputError
from nbvplan.io.frames import MeshFrame
from nbvplan.io.terrain import read_raster_band
from nbvplan.prior import raster_cells

MAX_PRIOR_CELLS = 50_000_000
"""Most pixels a prior raster may have (400 MB as float64, as a ground grid): larger is a cell
size far too small for a search area, refused before its pixels are read."""
IPP_PREFIX = "ipp:"
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_IPP = re.compile(rf"^\s*({_NUMBER})\s*,\s*({_NUMBER})\s*$")


def parse_ipp(text: str, source: str = "", field: str = "prior") -> tuple[float, float]:
    """``ipp:LAT,LON`` -> (lat_deg, lon_deg), WGS84, checked for range (InputError naming
    ``source`` and ``field``)."""
    body = text[len(IPP_PREFIX):] if text.lower().startswith(IPP_PREFIX) else text
    match = _IPP.match(body)
    if match is None:
        raise InputError(source, field, f"expected ipp:LAT,LON (WGS84 degrees) or a raster "
                         f"file, got {text!r}")
    lat, lon = float(match.group(1)), float(match.group(2))
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise InputError(source, field, f"latitude {lat:g} is outside [-90, 90]")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise InputError(source, field, f"longitude {lon:g} is outside [-180, 180]")
    return lat, lon


def ipp_in_frame(lat_deg: float, lon_deg: float, frame: MeshFrame) -> tuple[float, float]:
    """(x, y) of the IPP in the mesh frame, metres."""
    local = frame.local_from_geodetic([lat_deg], [lon_deg], [0.0])[0]
    return float(local[0]), float(local[1])


def read_prior_raster(path: str | os.PathLike, frame: MeshFrame,
                      points_m: np.ndarray) -> np.ndarray:
    """(N,) the raster's value at (N, 3) mesh-frame points (see the module docstring).

    Raises
    ------
    InputError
        Naming the file: ``file`` (missing, not a raster), ``size`` (more than
        ``MAX_PRIOR_CELLS`` pixels), ``crs`` (none, or PROJ has no exact
        way there from WGS84), ``values`` (negative, NaN outside nodata, infinite, all 0),
        ``bounds`` (no point of the mesh falls on the raster).
    """
    source = str(path)
    band = read_raster_band(path, MAX_PRIOR_CELLS, "size")
    crs, transform, values = band.crs, band.transform, band.values
    if crs is None:
        raise InputError(source, "crs", "the raster has no CRS, so nothing says where it lies "
                         "(assign it with gdal_edit -a_srs)")
    cells = np.ma.filled(values, 0.0)
    if np.isnan(cells).any():
        raise InputError(source, "values", "holds NaN outside its nodata value")
    if np.isinf(cells).any() or (cells < 0).any():
        raise InputError(source, "values", "must be finite and >= 0 (a probability or score "
                         "per cell)")
    if not (cells > 0).any():
        raise InputError(source, "values", "every cell is 0 or nodata")
    try:
        xy = frame.xy_in_crs(points_m, crs.to_wkt())
    except InputError as error:
        raise InputError(source, "crs", error.message) from None
    columns, rows = ~transform @ (xy[:, 0], xy[:, 1])
    columns, rows = np.asarray(columns, dtype=np.float64), np.asarray(rows, dtype=np.float64)
    height, width = cells.shape
    on_raster = (columns >= 0) & (columns < width) & (rows >= 0) & (rows < height)
    if not on_raster.any():
        from rasterio.transform import array_bounds

        west, south, east, north = array_bounds(height, width, transform)
        low, high = xy.min(axis=0), xy.max(axis=0)
        raise InputError(source, "bounds", f"does not overlap the mesh: the raster covers "
                         f"x {west:.6g}..{east:.6g}, y {south:.6g}..{north:.6g}, the mesh x "
                         f"{low[0]:.6g}..{high[0]:.6g}, y "
                         f"{low[1]:.6g}..{high[1]:.6g} in its CRS (the mesh frame is "
                         f"{frame.describe()}: is that right?)")
    return raster_cells(cells, columns, rows)

