"""What every camera reader shares: rotations, our pose, pinhole focal, the camera file, geodesy.

Each reader (DJI photos, OpenSfM/ODM, COLMAP, Metashape, NeRF) converts its source's convention
to ours (docs/architecture.md: world ENU metres, camera frame OpenCV, pose = position + pitch +
yaw with roll 0) with these pieces and nowhere else:

- rotations: one quaternion and one axis-angle conversion, one projection onto the nearest
  rotation, and :func:`roll_free_camera`, the one place where a camera-from-world rotation
  becomes our pose (the nearest roll-free one; a warning when it is more than
  :data:`ROLL_WARNING_DEG` away);
- :func:`camera_file_from`: the cameras of one source as a :class:`CameraFile`;
- :class:`ConversionNotes`: changes made to many cameras (lens distortion ignored, fx != fy
  averaged), reported once per file;
- geodesy: centres and rotations in Earth-centred (ECEF) coordinates go into a *target frame*,
  either :class:`EnuFrame` (local ENU about a :class:`GeoOrigin`, exact) or
  :class:`UtmGridFrame` (a UTM zone's grid shifted by an offset: the frame of an OpenDroneMap
  ``*_geo`` mesh, described by ``odm_georeferencing/coords.txt``).

Problems with one camera of a source leave that camera out with a
:class:`SkippedCameraWarning`; a camera kept with a change (roll dropped, fx != fy averaged,
lens distortion ignored) gives a :class:`CameraConversionWarning`. Both name the file (and the
camera where it is one), so a command can print them one line each.

The UTM projection is our own (Krueger's series to fourth order in the third flattening, as
in Karney, "Transverse Mercator with an accuracy of a few nanometers", 2011): sub-millimetre
within a zone, about 80 lines, where a projection library would be a heavy dependency for one
function.
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d

from nbvplan.camera import Camera, Intrinsics, nearest_roll_free_pose
from nbvplan.checks import check_number, short_repr
from nbvplan.errors import InputError
from nbvplan.io.cameras import ROLES, CameraFile, CameraRecord, GeoOrigin

ROLL_WARNING_DEG = 1.0
"""A source camera more than this from the roll-free camera that replaces it (or, for DJI
photos, with a gimbal roll beyond this) is reported: our cameras have roll 0."""

FOCAL_MISMATCH = 1e-6
"""Relative difference between fx and fy above which their mean is used with a warning."""

NEAREST_ROTATION_TOLERANCE = 1e-4
"""Largest deviation of ``M @ M.T`` from the identity for a printed matrix still taken as a
rotation (text formats print 6 to 17 digits); it is then replaced by the nearest rotation."""


class SkippedCameraWarning(UserWarning):
    """Cameras or photos of a source that could not be used and were left out."""

    def __init__(self, message: str, count: int = 1):
        super().__init__(message)
        self.count = count
        """How many cameras this warning leaves out."""


class CameraConversionWarning(UserWarning):
    """A camera was kept, but part of it does not fit our model (roll, fx != fy, distortion)."""


def warn_skipped(error: InputError, count: int = 1) -> None:
    """Report ``count`` cameras or photos left out for ``error`` (naming file and field)."""
    what = "skipped" if count == 1 else f"{count} cameras skipped"
    warnings.warn(SkippedCameraWarning(f"{error}; {what}", count), stacklevel=2)


def warn_converted(source: str, where: str, message: str) -> None:
    """Report a camera kept with a change, naming the file and the camera."""
    text = ": ".join(part for part in (source, where, message) if part)
    warnings.warn(text, CameraConversionWarning, stacklevel=2)


def finite_number(value: object, field: str) -> float:
    """A JSON number as a finite float (booleans are not numbers); InputError otherwise."""
    return check_number(field, value)


def positive_integer(value: object, field: str) -> int:
    """A JSON number that is a whole number > 0 (``640.0`` counts), as an int."""
    number = finite_number(value, field)
    if number != int(number) or number <= 0:
        raise InputError("", field, f"must be a whole number > 0, got {short_repr(value)}")
    return int(number)


def located(error: InputError, source: str, where: str) -> InputError:
    """``error`` (from a validating constructor) naming ``source`` and ``where.field``; an
    error that already names its file is returned as it is."""
    if error.source:
        return error
    field = f"{where}.{error.field}" if where and error.field else (where or error.field)
    return InputError(source, field, error.message)


# --- rotations and our pose ----------------------------------------------------------------


def rotation_from_quaternion(quaternion_wxyz) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z), normalised here -> (3, 3) rotation matrix.

    Raises InputError (no source) when it is not 4 finite numbers with a non-zero norm.
    """
    q = np.asarray(quaternion_wxyz, dtype=np.float64)
    norm = float(np.linalg.norm(q)) if q.shape == (4,) and np.isfinite(q).all() else 0.0
    if norm < 1e-12:
        raise InputError("", "quaternion", "must be 4 finite numbers, not all 0")
    w, x, y, z = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotation_from_axis_angle(axis_angle) -> np.ndarray:
    """(3,) rotation vector (unit axis times angle in radians) -> (3, 3) matrix (Rodrigues)."""
    v = np.asarray(axis_angle, dtype=np.float64)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise InputError("", "rotation", "must be 3 finite numbers (axis times angle)")
    angle = float(np.linalg.norm(v))
    if angle < 1e-15:
        return np.eye(3)
    k = v / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * (cross @ cross)


def nearest_rotation(matrix) -> np.ndarray:
    """The rotation nearest to a printed (3, 3) matrix that is one to within the tolerance.

    Raises InputError (no source) for a matrix that is not close to a proper rotation (a
    scaled, sheared or mirrored one).
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (3, 3) or not np.isfinite(m).all():
        raise InputError("", "rotation", "must be a finite 3x3 matrix")
    if (np.abs(m @ m.T - np.eye(3)).max() > NEAREST_ROTATION_TOLERANCE
            or np.linalg.det(m) <= 0):
        raise InputError("", "rotation", "is not a rotation (scaled, sheared or mirrored)")
    u, _, vt = np.linalg.svd(m)
    return u @ vt


def read_json_document(path: str | os.PathLike) -> object:
    """The parsed JSON of a third-party file (a BOM allowed); InputError naming the file."""
    source = str(path)
    try:
        return json.loads(Path(path).read_bytes().decode("utf-8-sig"))
    except OSError as exc:
        raise InputError(source, "file", f"cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise InputError(source, "file", "not UTF-8 text") from None
    except (ValueError, RecursionError) as exc:  # bad JSON, or nested or numbered absurdly
        raise InputError(source, "json", f"invalid JSON ({str(exc)[:80]})") from None


def roll_free_cameras(names, centers_w, rotations_world_from_cam, intrinsics,
                           source: str) -> list[Camera]:
    """Our cameras from world-from-camera rotations (OpenCV camera axes) and centres; a
    camera that cannot be converted is left out with a warning.

    Parameters
    ----------
    names : (N,) str; centers_w : (N, 3) metres, world frame
    rotations_world_from_cam : (N, 3, 3); intrinsics : (N,) Intrinsics
    """
    cameras: list[Camera] = []
    for name, center, rotation, k in zip(names, centers_w, rotations_world_from_cam,
                                         intrinsics, strict=True):
        try:
            cameras.append(roll_free_camera(rotation.T, center, k, name, source))
        except InputError as error:
            warn_skipped(error)
    return cameras


def roll_free_camera(rotation_cam_from_world, center_w, intrinsics: Intrinsics, name: str,
                         source: str) -> Camera:
    """Our camera from a camera-from-world rotation (OpenCV camera axes) and a centre.

    Parameters
    ----------
    rotation_cam_from_world : (3, 3) float, a rotation into the OpenCV camera frame
    center_w : (3,) float, metres, the target (world) frame
    intrinsics, name : of the camera
    source : the file, for the warning about roll and for errors

    The pose is the roll-free one nearest to the rotation
    (:func:`~nbvplan.camera.nearest_roll_free_pose`: it keeps a nearly nadir photo's image
    orientation, where merely dropping the roll would turn it). When that pose is more than
    :data:`ROLL_WARNING_DEG` from the source's camera, a :class:`CameraConversionWarning` says
    so. Raises InputError naming ``source`` and ``name``.
    """
    try:
        pitch_deg, yaw_deg, turn_deg = nearest_roll_free_pose(rotation_cam_from_world)
        camera = Camera(tuple(center_w), pitch_deg, yaw_deg, intrinsics, name)
    except InputError as error:
        raise located(error, source, name) from None
    if turn_deg > ROLL_WARNING_DEG:
        warn_converted(source, name, f"rolled: the nearest camera without roll (ours have none) "
                                     f"is turned by {turn_deg:.1f} deg from it")
    return camera


class ConversionNotes:
    """Changes made to many cameras of one file, each kind reported once, with a count."""

    def __init__(self, source: str):
        self.source = source
        self._counts: Counter[tuple[str, str]] = Counter()

    def add(self, note: str, unit: str = "camera") -> None:
        """Count one more ``unit`` (camera, camera model, sensor...) that ``note`` applies to."""
        self._counts[note, unit] += 1

    def report(self) -> None:
        """One :class:`CameraConversionWarning` per kind of note, naming the file."""
        for (note, unit), count in self._counts.items():
            warn_converted(self.source, f"{count} {unit}{'s' * (count != 1)}", note)


DISTORTION_IGNORED = "lens distortion ignored (our cameras are pinholes)"


def pinhole_focal_px(fx_px: float, fy_px: float, notes: ConversionNotes,
                     unit: str = "camera") -> float:
    """One focal length for our square-pixel pinhole: fx, or the mean of fx and fy (noted).

    Raises InputError (no source) unless both are finite and > 0.
    """
    if not all(math.isfinite(f) and f > 0 for f in (fx_px, fy_px)):
        raise InputError("", "focal", f"must be > 0, got fx={fx_px!r} fy={fy_px!r}")
    if abs(fx_px - fy_px) > FOCAL_MISMATCH * max(fx_px, fy_px):
        notes.add("fx != fy: their mean is the focal length (our pinhole has square pixels)",
                  unit)
        return 0.5 * (fx_px + fy_px)
    return fx_px


def camera_file_from(cameras: Sequence[Camera], role: str, origin: GeoOrigin | None,
                     source: str, extras: Sequence[Mapping[str, Any]] | None = None
                     ) -> CameraFile:
    """The usable cameras of one source as a camera file.

    The file's default intrinsics are the ones most cameras share (the first of them on a
    tie); the others carry their own. A camera whose name repeats an earlier one is left out
    with a warning (names identify photos in reports).

    Raises
    ------
    InputError
        ``source: cameras`` when no camera is usable, or a role that is not ``initial`` or
        ``candidate`` (planned cameras need a step and a fitness, which no source has).
    """
    if role not in ROLES or role == "planned":
        raise InputError(source, "role", f"must be initial or candidate, got {role!r}")
    extras = list(extras) if extras is not None else [{} for _ in cameras]
    records, names = [], set()
    for camera, extra in zip(cameras, extras, strict=True):
        if camera.name in names:
            warn_skipped(InputError(source, camera.name, "a camera of this name came before"))
            continue
        names.add(camera.name)
        records.append(CameraRecord(camera, role, extra=dict(extra)))
    if not records:
        raise InputError(source, "cameras", "no usable camera (see the warnings)")
    counts = Counter(record.camera.intrinsics for record in records)
    default = max(counts, key=lambda k: (counts[k], -_first_index(records, k)))
    return CameraFile(default, tuple(records), origin)


def _first_index(records: Sequence[CameraRecord], intrinsics: Intrinsics) -> int:
    return next(i for i, r in enumerate(records) if r.camera.intrinsics == intrinsics)


# --- geodesy: ECEF -> a target frame ---------------------------------------------------------

WGS84_SEMI_MAJOR_M = 6378137.0
WGS84_FLATTENING = 1.0 / 298.257223563


def enu_from_ecef_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """(3, 3) rotation taking ECEF vectors into the local east, north, up axes at a point."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, sp, cp = math.sin(lon), math.cos(lon), math.sin(lat), math.cos(lat)
    return np.array([[-sl, cl, 0.0],
                     [-sp * cl, -sp * sl, cp],
                     [cp * cl, cp * sl, sp]])


def ecef_from_enu(centers_enu, rotations_enu_from_cam, origin: GeoOrigin
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Centres (N, 3) m and rotations (N, 3, 3) world-from-camera in ENU about ``origin`` ->
    the same in ECEF (metres, WGS84)."""
    centers = np.asarray(centers_enu, dtype=np.float64).reshape(-1, 3)
    x, y, z = pymap3d.enu2ecef(centers[:, 0], centers[:, 1], centers[:, 2],
                               origin.lat_deg, origin.lon_deg, origin.alt_m)
    ecef_from_enu_axes = enu_from_ecef_rotation(origin.lat_deg, origin.lon_deg).T
    rotations = ecef_from_enu_axes @ np.asarray(rotations_enu_from_cam, dtype=np.float64)
    return np.column_stack([x, y, z]), rotations


@dataclass(frozen=True)
class EnuFrame:
    """Target frame: local ENU (x east, y north, z up, metres) about a geographic origin."""

    origin: GeoOrigin
    """Where the frame's (0, 0, 0) is; written as the camera file's origin."""

    @property
    def geo_origin(self) -> GeoOrigin:
        """The camera file's origin for cameras in this frame."""
        return self.origin

    def from_geodetic(self, lat_deg, lon_deg, height_m, heading_deg
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(N,) geodetic positions and compass headings -> (N, 3) positions in this frame and
        (N,) headings against its +y (here the same: ENU's y is true north)."""
        o = self.origin
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, height_m, o.lat_deg, o.lon_deg,
                                       o.alt_m)
        return (np.column_stack([np.atleast_1d(e), np.atleast_1d(n), np.atleast_1d(u)]),
                np.atleast_1d(np.asarray(heading_deg, dtype=np.float64)))

    def from_ecef(self, centers_ecef, rotations_ecef_from_cam) -> tuple[np.ndarray, np.ndarray]:
        """ECEF centres (N, 3) and world-from-camera rotations (N, 3, 3) -> this frame."""
        centers = np.asarray(centers_ecef, dtype=np.float64).reshape(-1, 3)
        o = self.origin
        e, n, u = pymap3d.ecef2enu(centers[:, 0], centers[:, 1], centers[:, 2],
                                   o.lat_deg, o.lon_deg, o.alt_m)
        rotations = enu_from_ecef_rotation(o.lat_deg, o.lon_deg) @ np.asarray(
            rotations_ecef_from_cam, dtype=np.float64)
        return np.column_stack([e, n, u]), rotations


@dataclass(frozen=True)
class UtmGridFrame:
    """Target frame: a UTM zone's grid shifted by an offset, z = height (OpenDroneMap's frame).

    A point's coordinates are ``(easting - easting_offset_m, northing - northing_offset_m,
    height)``. Grid north differs from true north by the meridian convergence (up to a few
    degrees at a zone's edge) and grid distances by the scale factor (within 0.04 % inside a
    zone), so camera headings are turned into grid headings point by point.
    """

    zone: int
    """UTM zone number, 1..60."""
    north: bool
    """True for the northern hemisphere (false northing 0), False for the southern (1e7 m)."""
    easting_offset_m: float
    """Subtracted from eastings (ODM: the integer mean easting of its photos)."""
    northing_offset_m: float
    """Subtracted from northings."""

    def __post_init__(self) -> None:
        if (isinstance(self.zone, bool) or not isinstance(self.zone, int)
                or not 1 <= self.zone <= 60):
            raise InputError("", "zone", f"must be an integer in 1..60, got {self.zone!r}")
        for name in ("easting_offset_m", "northing_offset_m"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise InputError("", name, f"must be finite, got {value!r}")
            object.__setattr__(self, name, value)

    @property
    def central_meridian_deg(self) -> float:
        """Longitude of the zone's central meridian, degrees."""
        return 6.0 * self.zone - 183.0

    @property
    def geo_origin(self) -> GeoOrigin:
        """Latitude and longitude of the frame's (0, 0) and height 0, for the camera file.

        The frame is a map grid, not ENU about this point: a position converted back as ENU
        about it is off by the convergence and scale there (see the class docstring).
        """
        lat, lon = self.geodetic_from_grid(np.zeros(1), np.zeros(1))
        return GeoOrigin(float(lat[0]), float(lon[0]), 0.0)

    def grid_from_geodetic(self, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]:
        """(N,) latitudes and longitudes (degrees) -> (N,) grid x, y in metres (offset off)."""
        easting, northing = utm_from_geodetic(lat_deg, lon_deg, self.central_meridian_deg,
                                              self.north)
        return easting - self.easting_offset_m, northing - self.northing_offset_m

    def geodetic_from_grid(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """(N,) grid x, y in metres -> (N,) latitudes and longitudes in degrees."""
        return geodetic_from_utm(np.asarray(x_m, dtype=np.float64) + self.easting_offset_m,
                                 np.asarray(y_m, dtype=np.float64) + self.northing_offset_m,
                                 self.central_meridian_deg, self.north)

    def from_ecef(self, centers_ecef, rotations_ecef_from_cam) -> tuple[np.ndarray, np.ndarray]:
        """ECEF centres (N, 3) and world-from-camera rotations (N, 3, 3) -> this frame."""
        centers = np.asarray(centers_ecef, dtype=np.float64).reshape(-1, 3)
        lat, lon, height = pymap3d.ecef2geodetic(centers[:, 0], centers[:, 1], centers[:, 2])
        lat, lon, height = (np.atleast_1d(a) for a in (lat, lon, height))
        x, y = self.grid_from_geodetic(lat, lon)
        rotations = np.empty((len(centers), 3, 3))
        north_azimuth = self.grid_azimuth_of_north_rad(lat, lon)
        for i, rotation_ecef_from_cam in enumerate(np.asarray(rotations_ecef_from_cam)):
            # The projection is conformal: at a point the grid axes are the local east and
            # north turned clockwise by the grid azimuth of true north, with the same up.
            c, s = math.cos(north_azimuth[i]), math.sin(north_azimuth[i])
            grid_from_enu = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
            rotations[i] = (grid_from_enu @ enu_from_ecef_rotation(lat[i], lon[i])
                            @ rotation_ecef_from_cam)
        return np.column_stack([x, y, height]), rotations

    def from_geodetic(self, lat_deg, lon_deg, height_m, heading_deg
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(N,) geodetic positions and compass headings -> (N, 3) grid positions (z = height)
        and (N,) headings against grid north (turned by the convergence at each point)."""
        lat, lon, height, heading = (np.atleast_1d(np.asarray(a, dtype=np.float64))
                                     for a in (lat_deg, lon_deg, height_m, heading_deg))
        x, y = self.grid_from_geodetic(lat, lon)
        # A true azimuth is the grid azimuth of true north plus the angle from true north.
        grid_heading = heading + np.degrees(self.grid_azimuth_of_north_rad(lat, lon))
        return np.column_stack([x, y, height]), grid_heading

    def grid_azimuth_of_north_rad(self, lat_deg, lon_deg) -> np.ndarray:
        """(N,) angle from grid north clockwise to true north, radians: minus the meridian
        convergence (negative east of the central meridian in the northern hemisphere)."""
        lat = np.asarray(lat_deg, dtype=np.float64)
        lon = np.asarray(lon_deg, dtype=np.float64)
        step_deg = 1e-5  # about 1 m: the series is smooth, so a central difference is exact
        e1, n1 = utm_from_geodetic(lat - step_deg, lon, self.central_meridian_deg, self.north)
        e2, n2 = utm_from_geodetic(lat + step_deg, lon, self.central_meridian_deg, self.north)
        return np.arctan2(e2 - e1, n2 - n1)


def utm_from_geodetic(lat_deg, lon_deg, central_meridian_deg: float, north: bool = True
                      ) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 latitude/longitude (degrees) -> UTM easting, northing (metres).

    Krueger's series in the third flattening n to n^4 (Karney 2011, eqs. 7-9, 35): below a
    millimetre within 3000 km of the central meridian. Arrays of any shape.
    """
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    dlon = np.radians(np.asarray(lon_deg, dtype=np.float64) - central_meridian_deg)
    e = math.sqrt(WGS84_FLATTENING * (2.0 - WGS84_FLATTENING))
    tau = np.tan(lat)
    sigma = np.sinh(e * np.arctanh(e * tau / np.sqrt(1.0 + tau * tau)))
    tau_c = tau * np.sqrt(1.0 + sigma * sigma) - sigma * np.sqrt(1.0 + tau * tau)
    xi_c = np.arctan2(tau_c, np.cos(dlon))
    eta_c = np.arcsinh(np.sin(dlon) / np.sqrt(tau_c * tau_c + np.cos(dlon) ** 2))
    xi, eta = xi_c.copy(), eta_c.copy()
    for j, alpha in enumerate(_KRUEGER_ALPHA, start=1):
        xi += alpha * np.sin(2 * j * xi_c) * np.cosh(2 * j * eta_c)
        eta += alpha * np.cos(2 * j * xi_c) * np.sinh(2 * j * eta_c)
    scale = _UTM_K0 * _RECTIFYING_RADIUS_M
    return _UTM_FALSE_EASTING_M + scale * eta, (0.0 if north else 1e7) + scale * xi


def geodetic_from_utm(easting_m, northing_m, central_meridian_deg: float, north: bool = True
                      ) -> tuple[np.ndarray, np.ndarray]:
    """UTM easting, northing (metres) -> WGS84 latitude, longitude (degrees); the inverse of
    :func:`utm_from_geodetic` (Karney 2011, eqs. 36, 19-21, with Newton's method for the
    latitude)."""
    scale = _UTM_K0 * _RECTIFYING_RADIUS_M
    xi = (np.asarray(northing_m, dtype=np.float64) - (0.0 if north else 1e7)) / scale
    eta = (np.asarray(easting_m, dtype=np.float64) - _UTM_FALSE_EASTING_M) / scale
    xi_c, eta_c = xi.copy(), eta.copy()
    for j, beta in enumerate(_KRUEGER_BETA, start=1):
        xi_c -= beta * np.sin(2 * j * xi) * np.cosh(2 * j * eta)
        eta_c -= beta * np.cos(2 * j * xi) * np.sinh(2 * j * eta)
    tau_c = np.sin(xi_c) / np.sqrt(np.sinh(eta_c) ** 2 + np.cos(xi_c) ** 2)
    dlon = np.arctan2(np.sinh(eta_c), np.cos(xi_c))
    e2 = WGS84_FLATTENING * (2.0 - WGS84_FLATTENING)
    e = math.sqrt(e2)
    tau = tau_c / (1.0 - e2)
    for _ in range(5):  # Newton converges to machine precision in 2 to 3 steps
        sigma = np.sinh(e * np.arctanh(e * tau / np.sqrt(1.0 + tau * tau)))
        tau_i = tau * np.sqrt(1.0 + sigma * sigma) - sigma * np.sqrt(1.0 + tau * tau)
        slope = ((1.0 - e2) * np.sqrt(1.0 + tau_i * tau_i) * np.sqrt(1.0 + tau * tau)
                 / (1.0 + (1.0 - e2) * tau * tau))
        tau = tau + (tau_c - tau_i) / slope
    return np.degrees(np.arctan(tau)), central_meridian_deg + np.degrees(dlon)


_UTM_K0 = 0.9996
_UTM_FALSE_EASTING_M = 500000.0
_N3 = WGS84_FLATTENING / (2.0 - WGS84_FLATTENING)  # the third flattening
_RECTIFYING_RADIUS_M = WGS84_SEMI_MAJOR_M / (1.0 + _N3) * (1.0 + _N3 ** 2 / 4.0
                                                           + _N3 ** 4 / 64.0)
_KRUEGER_ALPHA = (
    _N3 / 2 - 2 * _N3 ** 2 / 3 + 5 * _N3 ** 3 / 16 + 41 * _N3 ** 4 / 180,
    13 * _N3 ** 2 / 48 - 3 * _N3 ** 3 / 5 + 557 * _N3 ** 4 / 1440,
    61 * _N3 ** 3 / 240 - 103 * _N3 ** 4 / 140,
    49561 * _N3 ** 4 / 161280,
)
_KRUEGER_BETA = (
    _N3 / 2 - 2 * _N3 ** 2 / 3 + 37 * _N3 ** 3 / 96 - _N3 ** 4 / 360,
    _N3 ** 2 / 48 + _N3 ** 3 / 15 - 437 * _N3 ** 4 / 1440,
    17 * _N3 ** 3 / 480 - 37 * _N3 ** 4 / 840,
    4397 * _N3 ** 4 / 161280,
)

_UTM_HEADER = re.compile(r"WGS84\s+UTM\s+(\d{1,2})\s*([NS])", re.IGNORECASE)
_UTM_EPSG = re.compile(r"EPSG:\s*(32[67])(\d{2})", re.IGNORECASE)
_UTM_PROJ = re.compile(r"\+proj=utm\b.*?\+zone=(\d{1,2})", re.IGNORECASE)


def read_odm_georeference(path: str | os.PathLike) -> UtmGridFrame:
    """OpenDroneMap's ``odm_georeferencing/coords.txt``: the frame of its ``*_geo`` meshes.

    Line 1 names the coordinate system (``WGS84 UTM 32N``; ``EPSG:326zz``/``327zz`` and a proj
    string ``+proj=utm +zone=zz [+south]`` are accepted too); line 2 holds the easting and
    northing offsets that ODM subtracts from every coordinate of its georeferenced mesh and
    point cloud. Later lines (photo positions) are not needed.

    Raises
    ------
    InputError
        Naming the file and ``line 1`` or ``line 2`` for anything else.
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
    if match := _UTM_HEADER.fullmatch(header):
        zone, north = int(match.group(1)), match.group(2).upper() == "N"
    elif match := _UTM_EPSG.fullmatch(header):
        zone, north = int(match.group(2)), match.group(1) == "326"
    elif (match := _UTM_PROJ.search(header)) and "wgs84" in header.lower().replace(" ", ""):
        zone, north = int(match.group(1)), "+south" not in header.lower()
    else:
        raise InputError(source, "line 1", f"unsupported coordinate system {header[:60]!r} "
                         "(expected WGS84 UTM, e.g. 'WGS84 UTM 32N')")
    parts = lines[1].split()
    try:
        offsets = [float(p) for p in parts[:2]]
    except ValueError:
        offsets = []
    if len(offsets) != 2 or not all(math.isfinite(v) for v in offsets):
        raise InputError(source, "line 2", f"expected 'easting northing', got {lines[1][:60]!r}")
    try:
        return UtmGridFrame(zone, north, offsets[0], offsets[1])
    except InputError as error:
        raise located(error, source, "line 1") from None
