"""Ground rasters: read and write a DTM GeoTIFF as a :class:`~nbvplan.ground.GroundModel`
(and :func:`read_raster_band`, the band reader the lost-person prior's rasters share).

Frames. The mesh frame is the frame of the scene's vertices. A georeferenced mesh (an
OpenDroneMap ``*_geo`` mesh, say) lies in a projected CRS shifted by an offset, so that its
coordinates stay small::

    mesh (x, y) = CRS (easting, northing) - offset_m        (z is not shifted)

Both functions take that description of the mesh frame as two keyword arguments, ``crs`` and
``offset_m``, and the caller must say ``crs`` explicitly:

- ``crs="EPSG:32632"`` (anything ``rasterio.crs.CRS.from_user_input`` reads): the raster must
  carry a CRS equal to it; this first version does not reproject (``gdalwarp -t_srs`` does),
  and a raster without a CRS is refused, since nothing says where it lies.
- ``crs=None``: the mesh frame has no known CRS (a simulated forest, a local COLMAP model) and
  the caller states that the raster's coordinates already are mesh-frame coordinates (less
  ``offset_m``). A raster without a CRS or with a local engineering CRS is accepted; one in a
  geographic or projected CRS is refused, since its coordinates cannot be in a local frame.

Pixels are areas (GDAL's default): the height of pixel (row r, column c) belongs to its
centre, which becomes a :class:`GroundModel` sample. Nodata pixels and NaN heights are unknown
(NaN in the model); written rasters use NaN as their nodata value. Heights are written as
float64, so that a model round-trips to the bit.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nbvplan.checks import check_numbers
from nbvplan.errors import InputError
from nbvplan.ground import MAX_GRID_CELLS, GroundModel
from nbvplan.io.atomic import atomic_output

PIXEL_SQUARE_TOLERANCE = 1e-9
"""Largest relative difference between a raster's pixel width and height accepted as square
(a GroundModel has one cell size)."""


@dataclass(frozen=True, eq=False)
class RasterBand:
    """Band 1 of a raster as read, with where it lies."""

    crs: object
    """rasterio CRS, or None where the file has none."""
    transform: object
    """The affine pixel-to-CRS transform (GDAL's convention)."""
    values: np.ndarray
    """(H, W) float64 masked array: nodata masked."""


def read_raster_band(path: str | os.PathLike, max_cells: int | None = None,
                     size_field: str = "values",
                     check_crs: Callable[[object], None] | None = None) -> RasterBand:
    """Band 1 of the raster at ``path`` (anything GDAL reads), as float64 with nodata masked.

    ``max_cells``: refuse (field ``size_field``) a raster of more pixels, before reading it;
    None: any size. ``check_crs``: called with the raster's CRS (or None) before the pixels
    are read, to refuse it early by raising InputError.

    Raises InputError naming the file: ``file`` (missing, unreadable, not a raster),
    ``size_field``, or what ``check_crs`` raises.
    """
    import rasterio  # imported here: GDAL takes a moment to load, and only the readers need it
    from rasterio.errors import RasterioError

    source = str(path)
    if not Path(path).is_file():
        raise InputError(source, "file", "does not exist or is not a file")
    try:
        with rasterio.open(path) as dataset:
            width, height = dataset.width, dataset.height
            if max_cells is not None and width * height > max_cells:
                raise InputError(source, size_field, f"{width} x {height} pixels is more than "
                                 f"{max_cells}")
            if check_crs is not None:
                check_crs(dataset.crs)
            return RasterBand(crs=dataset.crs, transform=dataset.transform,
                              values=dataset.read(1, masked=True).astype(np.float64))
    except InputError:
        raise
    except (RasterioError, OSError) as exc:
        raise InputError(source, "file", f"not a readable raster ({one_line(exc)})") from None


def read_ground_raster(path: str | os.PathLike, *, crs: str | None,
                       offset_m: tuple[float, float] = (0.0, 0.0)) -> GroundModel:
    """Read a single-band DTM GeoTIFF (or any raster GDAL reads) into the mesh frame.

    Parameters
    ----------
    path : the raster; band 1 holds heights in metres (the same vertical datum as the mesh)
    crs : the mesh frame's CRS, or None when the raster is already in the mesh frame (see the
        module docstring)
    offset_m : (x, y) metres subtracted from the raster's coordinates to give mesh-frame ones

    Returns
    -------
    :class:`GroundModel`: one sample per pixel centre, south-west sample first, NaN where the
    raster has nodata or NaN.

    Raises
    ------
    InputError
        Naming the file and the field: ``file`` (missing, unreadable, not a raster), ``crs``
        (none where one is needed, another CRS, a georeferenced raster for a local frame),
        ``transform`` (rotated or sheared, non-square pixels), ``heights`` (every pixel
        nodata, infinite heights, too many pixels).
    """
    source = str(path)
    offset = _offset(offset_m, source)
    wanted = _parse_crs(crs, source, "crs")
    band = read_raster_band(path, MAX_GRID_CELLS, "heights",
                            lambda raster_crs: _check_crs(raster_crs, wanted, source))
    transform, values = band.transform, band.values
    height = values.shape[0]

    if transform.b != 0 or transform.d != 0:
        raise InputError(source, "transform", "the raster is rotated or sheared; warp it "
                         "north-up first (gdalwarp)")
    pixel_x, pixel_y = float(transform.a), float(transform.e)
    if not (math.isfinite(pixel_x) and math.isfinite(pixel_y)) or pixel_x <= 0 or pixel_y == 0:
        raise InputError(source, "transform", f"pixel size ({pixel_x:g}, {pixel_y:g}) is not "
                         "usable")
    if abs(abs(pixel_y) - pixel_x) > PIXEL_SQUARE_TOLERANCE * pixel_x:
        raise InputError(source, "transform", f"pixels are not square ({pixel_x:g} x "
                         f"{abs(pixel_y):g} m); resample it (gdalwarp -tr)")
    heights = np.ma.filled(values, np.nan)
    if np.isinf(heights).any():
        raise InputError(source, "heights", "holds infinite heights")
    if not np.isfinite(heights).any():
        raise InputError(source, "heights", "every pixel is nodata or NaN")
    # Row 0 of a north-up raster is its northern edge; the model's row 0 is its southern one.
    if pixel_y < 0:
        heights = heights[::-1]
        south = float(transform.f) + pixel_y * height
    else:
        south = float(transform.f)
    origin = (float(transform.c) + 0.5 * pixel_x - offset[0],
              south + 0.5 * abs(pixel_y) - offset[1])
    try:
        return GroundModel(origin_m=origin, cell_m=pixel_x, heights_m=heights)
    except InputError as exc:
        raise InputError(source, exc.field, exc.message) from None


def write_ground_raster(path: str | os.PathLike, model: GroundModel, *, crs: str | None,
                        offset_m: tuple[float, float] = (0.0, 0.0)) -> None:
    """Write a ground model as a north-up float64 GeoTIFF, atomically.

    Parameters
    ----------
    path : the file to write (``.tif``)
    model : the ground, mesh frame
    crs : the mesh frame's CRS, written into the file; None writes no CRS (a local frame)
    offset_m : (x, y) metres added to mesh-frame coordinates to give the raster's

    Raises
    ------
    InputError
        Naming the path and the field: ``model``, ``crs``, ``offset_m``, or ``file`` when it
        cannot be written.
    """
    import rasterio
    from rasterio.errors import RasterioError
    from rasterio.transform import Affine

    source = str(path)
    if not isinstance(model, GroundModel):
        raise InputError(source, "model", "must be a GroundModel")
    offset = _offset(offset_m, source)
    wanted = _parse_crs(crs, source, "crs")
    ny, nx = model.shape
    cell = model.cell_m
    west = model.origin_m[0] + offset[0] - 0.5 * cell
    north = model.origin_m[1] + offset[1] + (ny - 0.5) * cell
    profile = {"driver": "GTiff", "width": nx, "height": ny, "count": 1, "dtype": "float64",
               "crs": wanted, "transform": Affine(cell, 0.0, west, 0.0, -cell, north),
               "nodata": float("nan"), "compress": "deflate", "predictor": 3}
    try:
        with atomic_output(path) as tmp:
            with rasterio.open(tmp, "w", **profile) as dataset:
                dataset.write(np.ascontiguousarray(model.heights_m[::-1]), 1)
    except (RasterioError, OSError) as exc:
        raise InputError(source, "file", f"cannot write ({one_line(exc)})") from None


def _parse_crs(crs: str | None, source: str, field: str):
    """A rasterio CRS from the caller's text, or None."""
    if crs is None:
        return None
    from rasterio.crs import CRS
    from rasterio.errors import CRSError

    if not isinstance(crs, str) or not crs.strip():
        raise InputError(source, field, f"must be a CRS such as 'EPSG:32632' or None, got "
                         f"{crs!r}")
    try:
        return CRS.from_user_input(crs)
    except CRSError as exc:
        raise InputError(source, field, f"not a CRS ({one_line(exc)})") from None


def _check_crs(raster_crs, wanted, source: str) -> None:
    """Refuse a raster whose CRS does not put it in the mesh frame (see the module docstring)."""
    georeferenced = raster_crs is not None and (raster_crs.is_geographic
                                                or raster_crs.is_projected)
    if wanted is None:
        if georeferenced:
            raise InputError(source, "crs", f"the raster is in {_name(raster_crs)} but the mesh "
                             "frame has none; give the mesh's CRS and offset")
        return
    if raster_crs is None:
        raise InputError(source, "crs", f"the raster has no CRS; the mesh frame is in "
                         f"{_name(wanted)} (assign it with gdal_edit -a_srs if it is)")
    if raster_crs != wanted:
        raise InputError(source, "crs", f"the raster is in {_name(raster_crs)}, the mesh frame "
                         f"in {_name(wanted)}; reproject it (gdalwarp -t_srs)")


def _name(crs) -> str:
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg is not None else crs.to_wkt()[:60]


def _offset(offset_m, source: str) -> tuple[float, float]:
    return check_numbers("offset_m", offset_m, 2, source=source)


def one_line(exc: BaseException) -> str:
    """An exception's text on one line, at most 200 characters (for InputError messages)."""
    return " ".join(str(exc).split())[:200]
