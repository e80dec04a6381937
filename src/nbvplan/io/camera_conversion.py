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
- geodesy: centres and rotations go between a source's frame, Earth-centred (ECEF)
  coordinates and the target frame, a :class:`~nbvplan.io.frames.MeshFrame` (local ENU about
  an origin, or a projected CRS less an offset such as an OpenDroneMap ``*_geo`` mesh's), all
  through PROJ in :mod:`nbvplan.io.frames`.

Problems with one camera of a source leave that camera out with a
:class:`SkippedCameraWarning`; a camera kept with a change (roll dropped, fx != fy averaged,
lens distortion ignored) gives a :class:`CameraConversionWarning`. Both name the file (and the
camera where it is one), so a command can print them one line each.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nbvplan.camera import Camera, Intrinsics, nearest_roll_free_pose
from nbvplan.checks import check_number, short_repr
from nbvplan.errors import InputError
from nbvplan.io.cameras import ROLES, CameraFile, CameraRecord
from nbvplan.io.frames import (  # noqa: F401 - re-exported for the readers
    GeoOrigin,
    MeshFrame,
    enu_from_ecef_rotation,
    read_odm_georeference,
)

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


def camera_file_from(cameras: Sequence[Camera], role: str, frame: MeshFrame | None,
                     source: str, extras: Sequence[Mapping[str, Any]] | None = None
                     ) -> CameraFile:
    """The usable cameras of one source as a camera file in ``frame`` (None: unknown).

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
    return CameraFile(default, tuple(records), frame=frame)


def _first_index(records: Sequence[CameraRecord], intrinsics: Intrinsics) -> int:
    return next(i for i, r in enumerate(records) if r.camera.intrinsics == intrinsics)


# --- geodesy -------------------------------------------------------------------------------


def ecef_from_enu(centers_enu, rotations_enu_from_cam, origin: GeoOrigin
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Centres (N, 3) m and rotations (N, 3, 3) world-from-camera in ENU about ``origin`` ->
    the same in ECEF (metres, WGS84), through :class:`~nbvplan.io.frames.MeshFrame`."""
    return MeshFrame.enu(origin).ecef_from_local(centers_enu, rotations_enu_from_cam)
