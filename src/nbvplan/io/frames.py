"""The mesh frame's geography: where the mesh's metres lie on the Earth, through PROJ (pyproj).

A mesh frame (docs/architecture.md, "Frames and units") is one of two kinds:

- **local ENU** about a :class:`GeoOrigin`: x east, y north, z up in metres, on the tangent
  plane of the WGS84 ellipsoid at the origin (simulated forests with ``--origin``, DJI photos,
  OpenSfM about its ``reference_lla``, georeferenced Metashape chunks);
- **a projected CRS shifted by an offset**: ``local = (easting, northing, height) - offset_m``,
  the frame of an OpenDroneMap ``*_geo`` mesh (``odm_georeferencing/coords.txt``) and of any
  mesh given with ``--crs EPSG:XXXX [--offset X,Y[,Z]]``.

Every conversion between a mesh frame and geography (photo positions in, waypoints and GIS
layers out, camera rotations from Earth-centred frames) goes through :class:`MeshFrame`, and
each frame through one PROJ transformer: WGS84 geographic (EPSG:4979) <-> Earth-centred
(EPSG:4978) for ENU frames, then one rotation and shift; WGS84 (EPSG:4326) <-> the CRS for
projected ones. Both are exact (a tenth of a millimetre and below); a CRS on another datum goes
through PROJ's best transformation from WGS84, and a "ballpark" transformation (an unknown
datum shift) or one that needs a grid PROJ does not have offline is refused. Latitudes and
longitudes are WGS84 degrees.

Headings. A camera's yaw counts clockwise from the frame's +y axis. That is true north only
at an ENU frame's origin, and grid north, not true north, in a projected CRS: they differ by the
meridian convergence (up to a few degrees at the edge of a UTM zone, 0.009 degrees per km in an
ENU frame). :meth:`MeshFrame.north_azimuth_deg` gives, at any point, the angle from the frame's
+y clockwise to true north, computed through the frame's own transformer; compass headings in
and out are turned by it point by point.

Heights (:attr:`MeshFrame.height_kind`). In an ENU frame z is the height above the origin's
tangent plane and a point's geodetic height is the origin's ``alt_m`` plus the height along the
ellipsoid's normal, in the datum of ``alt_m`` (``"as given"``: whatever the source gave, GNSS
ellipsoidal heights or heights above mean sea level). In a projected frame z + offset is the
height the CRS says: a compound CRS with a vertical CRS (``EPSG:32632+5773``, EGM96 heights)
makes it ``"orthometric"``, a 3D projected CRS ``"ellipsoidal"``, a 2D CRS ``"as given"`` (an
OpenDroneMap mesh: the photos' GPS heights). Heights are never converted between datums
except through PROJ with its data on this machine; what needs a geoid model PROJ lacks is
refused (:meth:`MeshFrame.ellipsoidal_heights_m`).
"""

from __future__ import annotations

import functools
import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nbvplan.checks import check_number, check_numbers
from nbvplan.errors import InputError

HEIGHT_KINDS = ("as given", "orthometric", "ellipsoidal")
"""What a frame's heights are (see the module docstring)."""

NORTH_STEP_DEG = 1e-5
"""Latitude step (about 1.1 m) of the central difference that finds true north in a frame:
both projections are smooth at this scale, so the difference is exact to 1e-9 rad."""


@dataclass(frozen=True)
class GeoOrigin:
    """Geographic position (WGS84) of the local ENU frame's origin."""

    lat_deg: float
    """Latitude in degrees, in [-90, 90]."""
    lon_deg: float
    """Longitude in degrees, in [-180, 180]."""
    alt_m: float
    """Height in metres (of the frame origin, as the source of the mesh gives it)."""

    def __post_init__(self) -> None:
        for name, limit in (("lat_deg", 90.0), ("lon_deg", 180.0), ("alt_m", math.inf)):
            value = check_number(name, getattr(self, name))
            if abs(value) > limit:
                raise InputError("", name, f"must be within [-{limit:g}, {limit:g}], got {value!r}")
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class MeshFrame:
    """Where a mesh frame lies on the Earth: local ENU about ``origin``, or ``crs`` less
    ``offset_m``. Build one with :meth:`enu` or :meth:`projected`; exactly one of ``origin``
    and ``crs`` is set."""

    origin: GeoOrigin | None = None
    """The ENU frame's origin; None for a projected frame."""
    crs: str | None = None
    """The projected CRS, as PROJ spells it (``EPSG:32632``, ``EPSG:32632+5773``, or WKT);
    None for an ENU frame."""
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """(easting, northing, height) metres subtracted from CRS coordinates to give the mesh's
    (OpenDroneMap: the integer mean position of its photos, height 0); zero for ENU."""

    def __post_init__(self) -> None:
        if (self.origin is None) == (self.crs is None):
            raise InputError("", "frame", "needs an ENU origin or a CRS, not both or neither")
        if self.origin is not None and not isinstance(self.origin, GeoOrigin):
            raise InputError("", "origin", "must be a GeoOrigin")
        offset = check_numbers("offset_m", self.offset_m, 3)
        object.__setattr__(self, "offset_m", tuple(float(v) for v in offset))
        if self.origin is not None and any(offset):
            raise InputError("", "offset_m", "an ENU frame has no offset (its origin is (0, 0, 0))")
        if self.crs is not None:
            object.__setattr__(self, "crs", _normal_crs_text(self.crs))

    @classmethod
    def enu(cls, origin: GeoOrigin) -> MeshFrame:
        """Local ENU about ``origin``."""
        return cls(origin=origin)

    @classmethod
    def projected(cls, crs: str, offset_m=(0.0, 0.0, 0.0)) -> MeshFrame:
        """``crs`` (any text PROJ reads: ``EPSG:32632``, a PROJ string, WKT) less ``offset_m``,
        2 or 3 numbers (a missing height offset is 0)."""
        offset = tuple(offset_m)
        if len(offset) == 2:
            offset = (*offset, 0.0)
        return cls(crs=crs, offset_m=offset)

    @property
    def is_enu(self) -> bool:
        return self.origin is not None

    def describe(self) -> str:
        """The frame in words, for messages and files."""
        if self.origin is not None:
            o = self.origin
            return f"local ENU about {o.lat_deg:.7f}, {o.lon_deg:.7f}, {o.alt_m:g} m"
        shift = ", ".join(f"{v:.3f}".rstrip("0").rstrip(".") for v in self.offset_m)
        name = self.crs if len(self.crs) <= 40 else _crs_name(parse_crs(self.crs))
        return f"{name} less ({shift}) m" if any(self.offset_m) else name

    @property
    def height_kind(self) -> str:
        """One of :data:`HEIGHT_KINDS` (see the module docstring)."""
        if self.crs is None:
            return "as given"
        crs = parse_crs(self.crs)
        if crs.is_compound:
            return "orthometric"
        return "ellipsoidal" if len(crs.axis_info) == 3 else "as given"

    # --- positions --------------------------------------------------------------------------

    def local_from_geodetic(self, lat_deg, lon_deg, height_m) -> np.ndarray:
        """(N,) WGS84 latitudes, longitudes (degrees) and heights (the frame's datum, see
        :attr:`height_kind`) -> (N, 3) float64 metres in the mesh frame."""
        lat, lon, height = _columns(lat_deg, lon_deg, height_m)
        if self.origin is not None:
            centre, rotation = _enu_about(self.origin)
            return (ecef_from_geodetic(lat, lon, height) - centre) @ rotation.T
        x, y = _transform(self._transformer(), lon, lat, forward=True)
        return np.column_stack([x, y, height]) - np.asarray(self.offset_m)

    def geodetic_from_local(self, points_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 3) metres in the mesh frame -> (N,) WGS84 latitudes, longitudes (degrees) and
        heights (metres, the frame's datum)."""
        points = _points(points_m)
        if self.origin is not None:
            centre, rotation = _enu_about(self.origin)
            return geodetic_from_ecef(points @ rotation + centre)
        shifted = points + np.asarray(self.offset_m)
        lon, lat = _transform(self._transformer(), shifted[:, 0], shifted[:, 1], forward=False)
        return lat, lon, shifted[:, 2].copy()

    def heights_m(self, points_m) -> np.ndarray:
        """(N,) heights of mesh-frame points in the frame's datum (:attr:`height_kind`)."""
        points = _points(points_m)
        if self.origin is None:
            return points[:, 2] + self.offset_m[2]
        return self.geodetic_from_local(points)[2]

    def ellipsoidal_heights_m(self, points_m) -> np.ndarray:
        """(N,) WGS84 ellipsoidal heights of mesh-frame points: the frame's own heights where
        they are ellipsoidal or as given, else through PROJ's geoid model.

        Raises InputError (``crs``) where that model is not on this machine (PROJ works
        offline here; nbvplan never downloads one)."""
        if self.height_kind != "orthometric":
            return self.heights_m(points_m)
        points = _points(points_m) + np.asarray(self.offset_m)
        transformer = _vertical_transformer(self.crs)
        _, _, height = transformer.transform(points[:, 0], points[:, 1], points[:, 2])
        height = np.asarray(height, dtype=np.float64)
        if not np.isfinite(height).all():
            raise InputError("", "crs", f"PROJ cannot convert the heights of {self.describe()} "
                             "to ellipsoidal ones here")
        return height

    # --- map coordinates (GIS layers) -------------------------------------------------------

    @property
    def map_crs(self) -> str:
        """The CRS of the frame's GIS layers: a projected frame's own (its horizontal part),
        an ENU frame's UTM zone (EPSG:326zz north, 327zz south)."""
        if self.origin is not None:
            zone = min(60, max(1, int((self.origin.lon_deg + 180.0) // 6.0) + 1))
            return f"EPSG:{(32600 if self.origin.lat_deg >= 0 else 32700) + zone}"
        return _crs_text(_horizontal(parse_crs(self.crs)))

    def map_from_local(self, points_m) -> np.ndarray:
        """(N, 3) mesh-frame points -> (N, 2) easting, northing in :attr:`map_crs`, metres."""
        points = _points(points_m)
        if self.origin is None:
            return points[:, :2] + np.asarray(self.offset_m[:2])
        lat, lon, _ = self.geodetic_from_local(points)
        x, y = _transform(_map_transformer(self.map_crs), lon, lat, forward=True)
        return np.column_stack([x, y])

    def xy_in_crs(self, points_m, crs_text: str) -> np.ndarray:
        """(N, 3) mesh-frame points -> (N, 2) their (x, y) in any horizontal CRS (a raster's:
        projected, or geographic as longitude, latitude), through WGS84 and PROJ's best
        transformation (refused where that is a ballpark). Heights are ignored."""
        points = _points(points_m)
        lat, lon, _ = self.geodetic_from_local(points)
        x, y = _transform(_map_transformer(crs_text), lon, lat, forward=True)
        return np.column_stack([x, y])

    def lonlat_from_map(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """(N,) map coordinates (:attr:`map_crs`) -> (N,) WGS84 longitudes, latitudes."""
        x = np.atleast_1d(np.asarray(x_m, dtype=np.float64))
        y = np.atleast_1d(np.asarray(y_m, dtype=np.float64))
        return _transform(_map_transformer(self.map_crs), x, y, forward=False)

    def map_from_lonlat(self, lon_deg, lat_deg) -> tuple[np.ndarray, np.ndarray]:
        """(N,) WGS84 longitudes, latitudes -> (N,) map coordinates (:attr:`map_crs`)."""
        lon = np.atleast_1d(np.asarray(lon_deg, dtype=np.float64))
        lat = np.atleast_1d(np.asarray(lat_deg, dtype=np.float64))
        return _transform(_map_transformer(self.map_crs), lon, lat, forward=True)

    # --- headings and rotations -------------------------------------------------------------

    def north_azimuth_deg(self, points_m) -> np.ndarray:
        """(N,) degrees clockwise from the frame's +y axis to true north at each point (minus
        the meridian convergence: negative east of a UTM zone's central meridian in the
        north)."""
        points = _points(points_m)
        lat, lon, height = self.geodetic_from_local(points)
        if self.origin is not None:
            # True north at each point, in the frame's axes (exact for a rigid ENU frame).
            _, rotation = _enu_about(self.origin)
            phi, lam = np.radians(lat), np.radians(lon)
            north_ecef = np.column_stack([-np.sin(phi) * np.cos(lam), -np.sin(phi) * np.sin(lam),
                                          np.cos(phi)])
            north = north_ecef @ rotation.T
            return np.degrees(np.arctan2(north[:, 0], north[:, 1]))
        step = np.where(lat > 90.0 - 2 * NORTH_STEP_DEG, -NORTH_STEP_DEG, NORTH_STEP_DEG)
        north = self.local_from_geodetic(lat + step, lon, height)
        south = self.local_from_geodetic(lat - step, lon, height)
        delta = (north - south) * np.sign(step)[:, None]
        return np.degrees(np.arctan2(delta[:, 0], delta[:, 1]))

    def local_headings_deg(self, compass_deg, points_m) -> np.ndarray:
        """(N,) compass headings (degrees clockwise from true north) at mesh-frame points ->
        (N,) yaws against the frame's +y axis."""
        return np.atleast_1d(np.asarray(compass_deg, dtype=np.float64)) \
            + self.north_azimuth_deg(points_m)

    def compass_headings_deg(self, yaw_deg, points_m) -> np.ndarray:
        """(N,) yaws against the frame's +y axis at mesh-frame points -> (N,) compass headings
        in [0, 360)."""
        heading = np.atleast_1d(np.asarray(yaw_deg, dtype=np.float64)) \
            - self.north_azimuth_deg(points_m)
        return np.mod(heading, 360.0) % 360.0

    def local_from_ecef(self, centers_ecef, rotations_ecef_from_cam
                        ) -> tuple[np.ndarray, np.ndarray]:
        """Earth-centred (EPSG:4978) centres (N, 3) and world-from-camera rotations (N, 3, 3)
        -> the same in this frame (heights: the ellipsoidal ones of the centres)."""
        centers = _points(centers_ecef)
        rotations = np.asarray(rotations_ecef_from_cam, dtype=np.float64).reshape(-1, 3, 3)
        if self.origin is not None:
            centre, rotation = _enu_about(self.origin)
            return (centers - centre) @ rotation.T, rotation @ rotations
        lat, lon, height = geodetic_from_ecef(centers)
        local = self.local_from_geodetic(lat, lon, height)
        turn = self._frame_from_enu(local)
        enu_from_ecef = np.stack([enu_from_ecef_rotation(a, b) for a, b in zip(lat, lon,
                                                                                strict=True)])
        return local, turn @ enu_from_ecef @ rotations

    def ecef_from_local(self, centers_m, rotations_local_from_cam
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The inverse of :meth:`local_from_ecef`."""
        centers = _points(centers_m)
        rotations = np.asarray(rotations_local_from_cam, dtype=np.float64).reshape(-1, 3, 3)
        if self.origin is not None:
            centre, rotation = _enu_about(self.origin)
            return centers @ rotation + centre, rotation.T @ rotations
        lat, lon, height = self.geodetic_from_local(centers)
        turn = self._frame_from_enu(centers)
        ecef_from_enu = np.stack([enu_from_ecef_rotation(a, b).T for a, b in zip(lat, lon,
                                                                                 strict=True)])
        return (ecef_from_geodetic(lat, lon, height),
                ecef_from_enu @ np.transpose(turn, (0, 2, 1)) @ rotations)

    def _frame_from_enu(self, points_m) -> np.ndarray:
        """(N, 3, 3) rotations from the local east-north-up axes at each point to the frame's
        axes: a conformal map turns them by the north azimuth, about the same up."""
        azimuth = np.radians(self.north_azimuth_deg(points_m))
        c, s = np.cos(azimuth), np.sin(azimuth)
        turn = np.zeros((len(azimuth), 3, 3))
        turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1] = c, s, -s, c
        turn[:, 2, 2] = 1.0
        return turn

    def _transformer(self):
        return _projected_transformer(self.crs)


def as_frame(origin: GeoOrigin | None = None, frame: MeshFrame | None = None
             ) -> MeshFrame | None:
    """``frame``, or ENU about ``origin``; None when neither is given.

    Raises InputError (``frame``) when both are given and differ."""
    if origin is not None and not isinstance(origin, GeoOrigin):
        raise InputError("", "origin", "must be a GeoOrigin or None")
    if frame is not None and not isinstance(frame, MeshFrame):
        raise InputError("", "frame", "must be a MeshFrame or None")
    if origin is None:
        return frame
    enu = MeshFrame.enu(origin)
    if frame is not None and frame != enu:
        raise InputError("", "frame", f"two frames given: {frame.describe()} and "
                         f"{enu.describe()}")
    return enu


# --- CRS ---------------------------------------------------------------------------------


def parse_crs(text: str, source: str = "", field: str = "crs"):
    """A pyproj CRS for a mesh frame: projected (or compound over a projected one), in metres.

    Raises InputError naming ``source`` and ``field`` for text PROJ does not know, and for a
    geographic, geocentric or non-metric CRS.
    """
    return _parsed_crs(text, source, field)


@functools.lru_cache(maxsize=64)
def _parsed_crs(text: str, source: str, field: str):
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    if not isinstance(text, str) or not text.strip():
        raise InputError(source, field, f"must be a CRS such as EPSG:32632, got {text!r}")
    try:
        crs = CRS.from_user_input(text.strip())
    except CRSError as exc:
        raise InputError(source, field, f"{text.strip()[:60]!r} is not a CRS PROJ knows "
                         f"({_one_line(exc)})") from None
    horizontal = _horizontal(crs)
    if horizontal is None or not horizontal.is_projected:
        kind = "geographic (degrees)" if horizontal is not None and horizontal.is_geographic \
            else "not a projected CRS"
        raise InputError(source, field, f"{_crs_name(crs)} is {kind}; a mesh frame is in "
                         "metres: give a projected CRS (the UTM zone, EPSG:326zz or 327zz) or "
                         "`origin` for local ENU")
    for axis in horizontal.axis_info[:2]:
        if axis.unit_name not in ("metre", "meter") or abs(axis.unit_conversion_factor - 1) > 0:
            raise InputError(source, field, f"{_crs_name(crs)} is in {axis.unit_name}; a mesh "
                             "frame is in metres")
    return crs


def _horizontal(crs):
    """The horizontal part of a CRS (the first of a compound one), or None."""
    if crs.is_compound:
        return next((sub for sub in crs.sub_crs_list if not sub.is_vertical), None)
    if len(crs.axis_info) == 3 and crs.is_projected:
        return crs.to_2d()
    return crs


def _crs_text(crs) -> str:
    """The shortest text that PROJ reads back as the same CRS (``EPSG:32632``), else WKT."""
    from pyproj import CRS

    text = crs.to_string()
    try:
        if CRS.from_user_input(text) == crs:
            return text
    except Exception:  # noqa: BLE001 - any failure means: use the full WKT
        pass
    return crs.to_wkt()


@functools.lru_cache(maxsize=64)
def _normal_crs_text(text: str) -> str:
    return _crs_text(parse_crs(text))


def _crs_name(crs) -> str:
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg is not None else crs.name


@functools.lru_cache(maxsize=64)
def _projected_transformer(crs_text: str):
    """WGS84 (lon, lat) <-> the CRS's horizontal part (x east, y north): one transformer."""
    return _best_transformer("EPSG:4326", _crs_text(_horizontal(parse_crs(crs_text))))


@functools.lru_cache(maxsize=64)
def _map_transformer(map_crs: str):
    return _best_transformer("EPSG:4326", map_crs)


def _best_transformer(source_crs: str, target_crs: str):
    """PROJ's best transformation, refused where it is a ballpark or needs a missing grid."""
    from pyproj import Transformer
    from pyproj.exceptions import ProjError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return Transformer.from_crs(source_crs, target_crs, always_xy=True,
                                        allow_ballpark=False, only_best=True)
    except (ProjError, UserWarning) as exc:
        raise InputError("", "crs", f"PROJ has no exact transformation from WGS84 to "
                         f"{target_crs[:60]} on this machine ({_one_line(exc)})") from None


@functools.lru_cache(maxsize=16)
def _vertical_transformer(crs_text: str):
    """The frame's compound CRS -> WGS84 geographic 3D (ellipsoidal heights)."""
    from pyproj import Transformer
    from pyproj.exceptions import ProjError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return Transformer.from_crs(crs_text, "EPSG:4979", always_xy=True,
                                        allow_ballpark=False, only_best=True)
    except (ProjError, UserWarning) as exc:
        vertical = next((s.name for s in parse_crs(crs_text).sub_crs_list if s.is_vertical),
                        "its vertical CRS")
        raise InputError("", "crs", f"ellipsoidal heights from {vertical} need a geoid model "
                         f"PROJ does not have on this machine ({_one_line(exc)[:120]}); "
                         "nbvplan works offline: install the grid (projsync) or use relative "
                         "heights") from None


def _transform(transformer, a, b, forward: bool) -> tuple[np.ndarray, np.ndarray]:
    from pyproj.enums import TransformDirection

    direction = TransformDirection.FORWARD if forward else TransformDirection.INVERSE
    x, y = transformer.transform(np.asarray(a, dtype=np.float64),
                                 np.asarray(b, dtype=np.float64), direction=direction)
    x, y = np.atleast_1d(np.asarray(x, dtype=np.float64)), np.atleast_1d(
        np.asarray(y, dtype=np.float64))
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise InputError("", "position", "a point lies where PROJ cannot convert it (outside "
                         "the CRS's domain?)")
    return x, y


# --- Earth-centred coordinates -----------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _ecef_transformer():
    from pyproj import Transformer

    return Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)


def ecef_from_geodetic(lat_deg, lon_deg, height_m) -> np.ndarray:
    """(N,) WGS84 latitudes, longitudes (degrees), ellipsoidal heights -> (N, 3) Earth-centred
    metres (EPSG:4978)."""
    lat, lon, height = _columns(lat_deg, lon_deg, height_m)
    x, y, z = _ecef_transformer().transform(lon, lat, height)
    return np.column_stack([x, y, z]).astype(np.float64)


def geodetic_from_ecef(points_ecef) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 3) Earth-centred metres -> (N,) latitudes, longitudes (degrees), heights."""
    from pyproj.enums import TransformDirection

    points = _points(points_ecef)
    lon, lat, height = _ecef_transformer().transform(
        points[:, 0], points[:, 1], points[:, 2], direction=TransformDirection.INVERSE)
    return (np.atleast_1d(np.asarray(lat, dtype=np.float64)),
            np.atleast_1d(np.asarray(lon, dtype=np.float64)),
            np.atleast_1d(np.asarray(height, dtype=np.float64)))


def enu_from_ecef_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """(3, 3) rotation taking Earth-centred vectors into the local east, north, up axes."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, sp, cp = math.sin(lon), math.cos(lon), math.sin(lat), math.cos(lat)
    return np.array([[-sl, cl, 0.0],
                     [-sp * cl, -sp * sl, cp],
                     [cp * cl, cp * sl, sp]])


@functools.lru_cache(maxsize=64)
def _enu_about(origin: GeoOrigin) -> tuple[np.ndarray, np.ndarray]:
    """(the origin in ECEF (3,), the enu-from-ecef rotation (3, 3)) of an ENU frame."""
    centre = ecef_from_geodetic(origin.lat_deg, origin.lon_deg, origin.alt_m)[0]
    return centre, enu_from_ecef_rotation(origin.lat_deg, origin.lon_deg)


def _columns(*arrays) -> tuple[np.ndarray, ...]:
    values = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=np.float64))
                                   for a in arrays))
    return tuple(np.ascontiguousarray(v.ravel()) for v in values)


def _points(points) -> np.ndarray:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim == 1:
        array = array.reshape(-1, 3)
    if array.ndim != 2 or array.shape[1] != 3:
        raise InputError("", "points", f"expected shape (N, 3), got {array.shape}")
    return array


# --- georeferences found beside a mesh ----------------------------------------------------

_UTM_HEADER = re.compile(r"WGS\s*84\s+UTM\s+(\d{1,2})\s*([NS])", re.IGNORECASE)
ODM_CRS_FILES = ("odm_georeferencing/proj.txt", "odm_orthophoto/odm_orthophoto.tif",
                 "odm_dem/dsm.tif", "odm_dem/dtm.tif")
"""Where an OpenDroneMap project also says its CRS, when coords.txt's first line is not one
nbvplan reads: ODM's proj.txt, then its orthophoto and elevation GeoTIFFs."""


def read_odm_georeference(path: str | os.PathLike) -> MeshFrame:
    """OpenDroneMap's ``odm_georeferencing/coords.txt``: the frame of its ``*_geo`` meshes.

    Line 1 names the CRS (``WGS84 UTM 32N``, or anything PROJ reads: ``EPSG:32632``, a PROJ
    string); where it is none of these, the CRS comes from the project's ``proj.txt``,
    orthophoto or DEM GeoTIFF (:data:`ODM_CRS_FILES`). Line 2 holds the easting and northing
    offsets that ODM subtracts from every coordinate of its georeferenced mesh. Later lines
    (photo positions) are not needed.

    Raises
    ------
    InputError
        Naming the file and ``file``, ``line 1`` or ``line 2``.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8-sig", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(source, "file", f"cannot read as text ({exc})") from None
    lines = text.splitlines()
    if len(lines) < 2:
        raise InputError(source, "file", "needs a coordinate-system line and an offset line")
    header = lines[0].strip()
    crs = _odm_crs(header, Path(path).parent.parent, source)
    parts = lines[1].split()
    try:
        offsets = [float(p) for p in parts[:2]]
    except ValueError:
        offsets = []
    if len(offsets) != 2 or not all(math.isfinite(v) for v in offsets):
        raise InputError(source, "line 2", f"expected 'easting northing', got {lines[1][:60]!r}")
    try:
        return MeshFrame.projected(crs, offsets)
    except InputError as error:
        raise InputError(source, "line 1", error.message) from None


def _odm_crs(header: str, project: Path, source: str) -> str:
    if match := _UTM_HEADER.fullmatch(header):
        zone, hemisphere = int(match.group(1)), match.group(2).upper()
        if not 1 <= zone <= 60:
            raise InputError(source, "line 1", f"UTM zone {zone} is not in 1..60")
        return f"EPSG:{(32600 if hemisphere == 'N' else 32700) + zone}"
    try:
        parse_crs(header, source, "line 1")
        return header
    except InputError as error:
        for name in ODM_CRS_FILES:
            crs = _crs_of_file(project / name)
            if crs is not None:
                return crs
        raise InputError(source, "line 1", f"{error.message} (and the project has no "
                         f"{', '.join(ODM_CRS_FILES)} that says its CRS)") from None


def _crs_of_file(path: Path) -> str | None:
    """The CRS a ``.prj``/``proj.txt`` (text) or a GeoTIFF (rasterio) says; None if none."""
    if not path.is_file():
        return None
    if path.suffix.lower() in (".tif", ".tiff"):
        import rasterio
        from rasterio.errors import RasterioError

        try:
            with rasterio.open(path) as dataset:
                return None if dataset.crs is None else dataset.crs.to_wkt()
        except (RasterioError, OSError):
            return None
    try:
        text = path.read_text(encoding="utf-8-sig").strip()
    except (OSError, UnicodeDecodeError):
        return None
    return text or None


def mesh_georeference(mesh_path: str | os.PathLike) -> MeshFrame | None:
    """The frame a mesh's files say it lies in, or None.

    - An OpenDroneMap mesh (``<project>/odm_texturing/*_geo.obj``, ``odm_meshing/...``): the
      CRS and offset of ``<project>/odm_georeferencing/coords.txt`` (:func:`read_odm_georeference`).
    - Any mesh with a ``.prj`` of the same stem beside it (``scene.ply`` + ``scene.prj``): that
      CRS (WKT, as GIS tools write it), unshifted.

    Raises InputError naming the file that says something nbvplan cannot use.
    """
    mesh = Path(mesh_path)
    for folder in (mesh.parent, mesh.parent.parent):
        coords = folder / "odm_georeferencing" / "coords.txt"
        if coords.is_file():
            return read_odm_georeference(coords)
    prj = mesh.with_suffix(".prj")
    text = _crs_of_file(prj)
    if text is not None:
        try:
            return MeshFrame.projected(text)
        except InputError as error:
            raise InputError(str(prj), "crs", error.message) from None
    return None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:200]
