"""The search's pose box: where a view may stand and how it may point.

:class:`PoseBoxOptions` holds a plan's settings of the box, checked there, and builds it
(:meth:`PoseBoxOptions.bounds`, or :func:`default_bounds` from the same settings as arguments:
x, y over the search area or the mesh grown by a margin, the mesh's known space over it, and
an altitude band: fixed, above ground, or by default terrain-following and safe) from its
defaults here; :func:`reaches_below_surface`
and :func:`table_grid_for` say what the box asks of the sampled search's depth table (more
bins where a camera may stand among the crowns). The box itself, genes to positions, is
:class:`nbvplan.optimize.SearchBounds`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nbvplan.altitude import DEFAULT_CLEARANCE_RADIUS_M, DEFAULT_MAX_AGL_M, terrain_band
from nbvplan.checks import check_interval, check_number
from nbvplan.errors import InputError
from nbvplan.ground import GroundModel
from nbvplan.known_space import known_space
from nbvplan.optimize import SearchBounds
from nbvplan.scene import Scene
from nbvplan.visibility import DEFAULT_TABLE_GRID

DEFAULT_AREA_MARGIN_M = 15.0
"""Default growth of the search area (without one, the mesh footprint) on each side for the
cameras' x, y bounds. Measured on the island forest before views were held to the known space
(run 0 of the study, 20 views): J_v found 58 of 100 targets with cameras held over the 30 m
area and 98 with 15 m of margin, ground-only J_v 69 and 99; those views stood over the empty
ground around the island. Today the margin reaches only as far as the mesh does."""

DEFAULT_CLEARANCE_M = 5.0
"""Default safe band: from this far above the highest surface (canopy included) within
``DEFAULT_CLEARANCE_RADIUS_M`` of the camera ..."""
DEFAULT_BAND_HEIGHT_M = 20.0
"""... up to this much higher, and never more than ``DEFAULT_MAX_AGL_M`` above the ground
beneath (see :mod:`nbvplan.altitude`)."""
DEFAULT_PITCH_RANGE_DEG = (-90.0, -20.0)
"""Default gimbal pitch range of the search, degrees: nadir up to 20 degrees below the
horizon."""

FINE_TABLE_GRID = 32
"""The depth table's bins per side when the pose box reaches below the mesh's surface
(:func:`table_grid_for`). Among the crowns a camera is near the faces that hide a vertex from
it, so the first-hit distance changes fast across one bin; 32 bins a side halve the estimate's
error there, for about 1.4x the search's time. The default forest with a band z in [5, 20] m
(its tops at 10.8 m): 0.987 of the exact search's J_v at 16, 0.992 at 32 (3 seeds, 3 draws of
both searches each, benchmarks/plan_speed.py; on the tall-trees case both about 0.99)."""
SURFACE_PROBE_CELL_M = 2.0
""":func:`reaches_below_surface` tests the highest vertex of each cell of this side."""


MAX_MARGIN_M = 1e4
"""Largest margin around the search area (or the mesh footprint), metres."""


@dataclass(frozen=True)
class PoseBoxOptions:
    """The settings of a plan's pose box, each checked here: where the search's views may
    stand (x, y and an altitude band) and how they may point. :meth:`bounds` builds the box
    on a scene (:func:`default_bounds`); plan, select's scene and the study share these.
    Metres and degrees, the mesh frame."""

    area_m: tuple[float, float, float, float] | None = None
    """Camera x/y bounds (x0, y0, x1, y1), metres; None: the search area's bounding box, else
    the mesh footprint, grown by ``margin_m``."""
    margin_m: float = DEFAULT_AREA_MARGIN_M
    """How far the default x/y bounds extend beyond the search area (else the mesh
    footprint), metres, in [0, ``MAX_MARGIN_M``]."""
    z_range_m: tuple[float, float] | None = None
    """Camera altitude band in the mesh frame (a fixed z); None: ``agl_range_m`` or the
    default band."""
    agl_range_m: tuple[float, float] | None = None
    """Camera height above the ground beneath it (the mesh's lowest surface, or the ground
    model), at most ``max_agl_m``; None: ``z_range_m`` or the default band, terrain-following:
    from ``clearance_m`` above the highest surface within ``DEFAULT_CLEARANCE_RADIUS_M``
    (15 m) of the camera, ``DEFAULT_BAND_HEIGHT_M`` (20 m) high. Not with ``z_range_m``."""
    clearance_m: float = DEFAULT_CLEARANCE_M
    """How far the default band starts above the highest surface (canopy included) within
    ``DEFAULT_CLEARANCE_RADIUS_M`` of the camera, metres, in [0, 1000]."""
    max_agl_m: float = DEFAULT_MAX_AGL_M
    """No default view flies higher than this above the ground beneath it, and
    ``agl_range_m`` may not reach above it, metres, in (0, 10000] (the drone limit of most
    countries)."""
    unknown_clearance_m: float | None = None
    """None: no view stands over ground the mesh does not cover (:mod:`nbvplan.known_space`);
    else views may, at least this far above the highest surface within
    ``DEFAULT_UNKNOWN_RADIUS_M`` (15 m) of the nearest covered cell, metres, in [0, 1000]."""
    column_clearance_m: float | None = None
    """With the default band: let views stand below its floor down canopy gaps whose
    vertical column keeps this distance from every surface, metres, in [0, 100] (the flight
    climbs the column); None: never."""
    pitch_range_deg: tuple[float, float] = DEFAULT_PITCH_RANGE_DEG
    """Gimbal pitch range, degrees (-90 = nadir)."""

    def __post_init__(self) -> None:
        check_number("margin_m", self.margin_m, 0.0, MAX_MARGIN_M)
        check_number("clearance_m", self.clearance_m, 0.0, 1000.0)
        check_number("max_agl_m", self.max_agl_m, 0.0, 10_000.0, low_open=True)
        if self.unknown_clearance_m is not None:
            check_number("unknown_clearance_m", self.unknown_clearance_m, 0.0, 1000.0)
        if self.column_clearance_m is not None:
            check_number("column_clearance_m", self.column_clearance_m, 0.0, 100.0)
        if self.z_range_m is not None and self.agl_range_m is not None:
            raise InputError("", "agl_range_m", "give `z_range_m` or `agl_range_m`, not both")
        if self.agl_range_m is not None:
            low, high = check_interval("agl_range_m", self.agl_range_m, 0.0)
            object.__setattr__(self, "agl_range_m", (low, high))  # as checked: floats
            if high > self.max_agl_m:
                raise InputError("", "agl_range_m", f"reaches {high:g} m above ground, over "
                                 f"the limit of {self.max_agl_m:g} m (`max_agl_m`)")
        # The ranges given are checked before any scene is read (the x, y of a box left to
        # the scene with a stand-in).
        area = self.area_m
        SearchBounds(x_m=area[0::2] if area else (0, 1), y_m=area[1::2] if area else (0, 1),
                     z_m=self.z_range_m or (0, 1), pitch_deg=self.pitch_range_deg)

    def bounds(self, scene: Scene, ground: GroundModel | None = None, search_area=None, *,
               band_height_m: float = DEFAULT_BAND_HEIGHT_M,
               clearance_radius_m: float = DEFAULT_CLEARANCE_RADIUS_M) -> SearchBounds:
        """The pose box on ``scene``: x, y over ``area_m``, by default the bounding box of
        ``search_area`` (a shapely Polygon or MultiPolygon in the mesh frame's x, y, metres;
        see :func:`nbvplan.roi.roi_vertex_ids`), else the mesh footprint, grown by
        ``margin_m`` on every side, and an altitude band.

        The margin lets a camera stand outside the area and look in under the crowns at its
        edge, as the paper's "range close to the area of interest" allows, where the mesh
        reaches beyond the area. Wherever the box lies, a view stands only over the space the
        mesh knows (:mod:`nbvplan.known_space`): by default only over cells the mesh covers;
        with ``unknown_clearance_m`` H also beyond them, at least H above the highest surface
        within ``DEFAULT_UNKNOWN_RADIUS_M`` of the nearest covered cell. The altitude, one of:

        - ``z_range_m`` (ZMIN, ZMAX): a fixed band of z in the mesh frame;
        - ``agl_range_m`` (MIN, MAX): the camera's height above the ground beneath it
          (``ground`` where given, else the mesh's lowest surface), MAX at most ``max_agl_m``;
        - neither (the default): terrain-following and safe, from ``clearance_m`` above the
          highest surface (canopy included) within ``clearance_radius_m`` of the camera up to
          ``band_height_m`` higher, never more than ``max_agl_m`` above the ground beneath;
          with ``column_clearance_m``, lower where open sky reaches down through a gap, as
          long as the view's vertical column up to the floor keeps that distance from every
          surface (:func:`nbvplan.altitude.column_floor_m`; the flight climbs that column).

        See :mod:`nbvplan.altitude` for the surfaces.
        """
        area_m = self.area_m
        if area_m is None:
            # The search area where there is one: the mesh may reach far beyond it (a forest
            # that goes on), and a box over all of it would spend the search on views of
            # ground that is not searched.
            if search_area is not None:
                x0, y0, x1, y1 = search_area.bounds
            else:
                (x0, y0, _), (x1, y1, _) = scene.bounds_m
            margin = self.margin_m
            area_m = (x0 - margin, y0 - margin, x1 + margin, y1 + margin)
        x0, y0, x1, y1 = area_m
        pitch = tuple(self.pitch_range_deg)
        # The box's own checks first, then the mesh's known space over it.
        SearchBounds(x_m=(x0, x1), y_m=(y0, y1), z_m=self.z_range_m or (0.0, 1.0),
                     pitch_deg=pitch)
        area = (float(x0), float(y0), float(x1), float(y1))
        region = known_space(scene, area, self.unknown_clearance_m)  # refuses a box off it
        box = dict(x_m=(x0, x1), y_m=(y0, y1), pitch_deg=pitch, region=region)
        if self.z_range_m is not None:
            return SearchBounds(z_m=tuple(self.z_range_m), **box)
        if self.agl_range_m is not None:
            band = terrain_band(scene, area, "ground", ground)
            return SearchBounds(z_m=tuple(self.agl_range_m), altitude=band, **box)
        height = check_number("band_height_m", band_height_m, 0.0, 10_000.0)
        band = terrain_band(scene, area, "floor", ground, self.clearance_m, clearance_radius_m,
                            self.max_agl_m, self.column_clearance_m)
        return SearchBounds(z_m=(0.0, height), altitude=band, **box)


def default_bounds(scene: Scene, area_m: tuple[float, float, float, float] | None = None,
                   z_range_m: tuple[float, float] | None = None,
                   pitch_range_deg: tuple[float, float] = DEFAULT_PITCH_RANGE_DEG,
                   margin_m: float = DEFAULT_AREA_MARGIN_M, *,
                   agl_range_m: tuple[float, float] | None = None,
                   ground: GroundModel | None = None,
                   clearance_m: float = DEFAULT_CLEARANCE_M,
                   band_height_m: float = DEFAULT_BAND_HEIGHT_M,
                   max_agl_m: float = DEFAULT_MAX_AGL_M,
                   clearance_radius_m: float = DEFAULT_CLEARANCE_RADIUS_M,
                   unknown_clearance_m: float | None = None,
                   column_clearance_m: float | None = None,
                   search_area=None) -> SearchBounds:
    """The pose box of the :class:`PoseBoxOptions` these arguments give (checked there), on
    ``scene`` with ``ground`` and ``search_area``: :meth:`PoseBoxOptions.bounds` says how."""
    options = PoseBoxOptions(area_m=area_m, margin_m=margin_m, z_range_m=z_range_m,
                             agl_range_m=agl_range_m, clearance_m=clearance_m,
                             max_agl_m=max_agl_m, unknown_clearance_m=unknown_clearance_m,
                             column_clearance_m=column_clearance_m,
                             pitch_range_deg=pitch_range_deg)
    return options.bounds(scene, ground, search_area, band_height_m=band_height_m,
                          clearance_radius_m=clearance_radius_m)


def reaches_below_surface(scene: Scene, bounds: SearchBounds) -> bool:
    """Whether the pose box lets a camera stand lower than the mesh's surface at its (x, y):
    the lowest camera the box allows there below the highest vertex of the mesh in that
    ``SURFACE_PROBE_CELL_M`` cell (a band among or below the crowns, or a range above ground
    lower than the trees). The default terrain-following band does not: its floor is the
    highest surface within the clearance radius, plus the clearance."""
    points = scene.vertices_m
    x0, x1 = bounds.x_m
    y0, y1 = bounds.y_m
    inside = ((points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0)
              & (points[:, 1] <= y1))
    points = points[inside]
    if len(points) == 0:
        return False
    cells = np.floor((points[:, :2] - (x0, y0)) / SURFACE_PROBE_CELL_M).astype(np.int64)
    key = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    # The highest vertex of each cell: sorted by cell, then by height, the last of each cell.
    order = np.lexsort((points[:, 2], key))
    last = np.flatnonzero(np.append(key[order][1:] != key[order][:-1], True))
    tops = points[order[last]]
    genes = np.zeros((len(tops), 5))
    genes[:, :2] = tops[:, :2]
    genes[:, 2] = bounds.z_m[0]
    return bool(np.any(bounds.positions_m(genes)[:, 2] < tops[:, 2]))


def table_grid_for(scene: Scene, bounds: SearchBounds) -> int:
    """The depth table's bins per side for a search in ``bounds``: ``FINE_TABLE_GRID`` where
    the box reaches below the mesh's surface (:func:`reaches_below_surface`), else
    ``DEFAULT_TABLE_GRID`` (above the surface, 16 reached 0.991 of the exact search's J_v on
    the default forest and 0.995 on hills, 3 seeds, 3 draws of both searches each)."""
    return FINE_TABLE_GRID if reaches_below_surface(scene, bounds) else DEFAULT_TABLE_GRID



__all__ = ["DEFAULT_AREA_MARGIN_M", "DEFAULT_BAND_HEIGHT_M", "DEFAULT_CLEARANCE_M",
           "DEFAULT_PITCH_RANGE_DEG", "FINE_TABLE_GRID", "MAX_MARGIN_M", "PoseBoxOptions",
           "SURFACE_PROBE_CELL_M", "default_bounds", "reaches_below_surface", "table_grid_for"]
