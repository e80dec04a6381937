"""DJI drone photos (JPEG with EXIF and DJI's XMP) -> our cameras.

Per photo:

- position: latitude and longitude from the XMP's ``drone-dji:GpsLatitude`` and
  ``GpsLongitude`` (some firmware spells it ``GpsLongtitude``), else from the EXIF GPS tags;
  height from ``drone-dji:AbsoluteAltitude``, else EXIF ``GPSAltitude``. ``RelativeAltitude``
  (above the take-off point) is kept in the record's extra values as ``relative_altitude_m``
  but not used: a photogrammetry mesh of the same photos (ODM, Metashape) lies at the photos'
  absolute heights. A position of exactly (0, 0) means the drone had no GPS fix.
- orientation: ``drone-dji:GimbalPitchDegree``, ``GimbalYawDegree`` and ``GimbalRollDegree``,
  the camera's own angles (never the ``Flight*`` angles of the aircraft). DJI's gimbal pitch
  and yaw are ours (0 = horizon, -90 = nadir; degrees clockwise from north); a roll beyond
  :data:`~nbvplan.io.camera_conversion.ROLL_WARNING_DEG` is dropped with a warning.
- intrinsics, the first that the photo has: ``drone-dji:CalibratedFocalLength`` (pixels) with
  ``CalibratedOpticalCenterX``/``Y``; EXIF ``FocalLength`` (mm) times ``FocalPlaneXResolution``
  (pixels per ``FocalPlaneResolutionUnit``); EXIF ``FocalLengthIn35mmFilm``, scaled by the
  image diagonal against 35 mm film's (43.27 mm); the caller's intrinsics. The image size is
  the JPEG's.

Positions go into the caller's mesh frame (:class:`~nbvplan.io.frames.MeshFrame`: local ENU
about an origin, or a projected CRS such as an OpenDroneMap mesh's UTM grid), else into local
ENU about the first usable photo's position (in file-name order), through PROJ. The gimbal
heading is turned from true north to the frame's +y axis at each photo (the meridian
convergence: up to degrees in a UTM grid, 0.009 degrees per km in ENU); the gimbal pitch is
taken as it is (the local vertical turns by only 0.009 degrees per km).

The files are untrusted: only the JPEG's headers are read (never its pixels), and the XMP is
parsed with defusedxml with any DTD refused, so an entity bomb or an external entity is
rejected before anything is expanded or fetched. A photo that cannot be used (unreadable,
malformed XMP, no GPS, no gimbal angles, no focal length) is left out with a warning naming
it; a folder where none is usable is an error.
"""

from __future__ import annotations

import math
import os
import struct
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import ParseError

import defusedxml
import defusedxml.ElementTree
from PIL import ExifTags, Image

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import (
    ROLL_WARNING_DEG,
    camera_file_from,
    located,
    warn_converted,
    warn_skipped,
)
from nbvplan.io.cameras import CameraFile
from nbvplan.io.frames import GeoOrigin, MeshFrame

PHOTO_SUFFIXES = (".jpg", ".jpeg")
"""Photo files read from a folder (any letter case)."""

DJI_NAMESPACE_MARK = "drone-dji"
"""Part of the XML namespace of DJI's tags (``http://www.dji.com/drone-dji/1.0/``)."""

FILM_35MM_DIAGONAL_MM = math.hypot(36.0, 24.0)
"""The diagonal that a 35 mm-equivalent focal length refers to."""

_MM_PER_RESOLUTION_UNIT = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}
"""EXIF FocalPlaneResolutionUnit: inch (the default), centimetre, and the millimetre and
micrometre that some cameras write."""

_PILLOW_ERRORS = (OSError, ValueError, SyntaxError, struct.error, KeyError, IndexError,
                  TypeError, ZeroDivisionError, EOFError, Image.DecompressionBombError)
"""What Pillow raises on damaged or absurd headers; any of them makes a photo unusable, not
the run."""


@dataclass(frozen=True)
class DjiPhoto:
    """What one photo says about the camera that took it (geographic, not yet local)."""

    path: Path
    """The JPEG file."""
    lat_deg: float
    """WGS84 latitude of the camera, degrees."""
    lon_deg: float
    """WGS84 longitude of the camera, degrees."""
    alt_m: float
    """Absolute height of the camera, metres (as the drone reports it)."""
    relative_alt_m: float | None
    """Height above the take-off point, metres, when the photo has it."""
    pitch_deg: float
    """Gimbal pitch: 0 = horizon, -90 = nadir."""
    yaw_deg: float
    """Gimbal heading, degrees clockwise from north."""
    roll_deg: float
    """Gimbal roll, degrees (0 when the photo has none)."""
    intrinsics: Intrinsics
    """Pinhole intrinsics of the photo."""


def read_dji_photo(path: str | os.PathLike,
                   fallback_intrinsics: Intrinsics | None = None) -> DjiPhoto:
    """Read the position, gimbal angles and intrinsics of one DJI photo.

    Parameters
    ----------
    path : a JPEG file
    fallback_intrinsics : used when the photo has no focal length; its size must be the photo's

    Raises
    ------
    InputError
        Naming the photo and the field (``file``, ``xmp``, ``GpsLatitude``,
        ``GimbalPitchDegree``, ``focal length``...) when the photo cannot be used.
    """
    source = str(path)
    try:
        with warnings.catch_warnings():
            # Pillow warns of decompression bombs on opening; the pixels are never decoded.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            image = Image.open(path)
        with image:
            if image.format != "JPEG":
                raise InputError(source, "file", f"not a JPEG ({image.format})")
            size = image.size
            xmp = image.info.get("xmp")
            exif = image.getexif()
            gps = dict(exif.get_ifd(ExifTags.IFD.GPSInfo))
            exif_tags = {**dict(exif), **dict(exif.get_ifd(ExifTags.IFD.Exif))}
    except InputError:
        raise
    except _PILLOW_ERRORS as exc:
        raise InputError(source, "file", f"cannot read as a JPEG ({_reason(exc)})") from None
    tags = _dji_tags(xmp, source)

    lat = _xmp_number(tags, ("GpsLatitude",), source)
    lon = _xmp_number(tags, ("GpsLongitude", "GpsLongtitude"), source)
    alt = _xmp_number(tags, ("AbsoluteAltitude",), source)
    exif_lat, exif_lon, exif_alt = _exif_position(gps, source)
    lat = exif_lat if lat is None else lat
    lon = exif_lon if lon is None else lon
    alt = exif_alt if alt is None else alt
    if lat is None or lon is None or (lat == 0.0 and lon == 0.0):
        raise InputError(source, "GpsLatitude", "no GPS position (neither XMP nor EXIF GPS)")
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
        raise InputError(source, "GpsLatitude", f"position out of range: {lat}, {lon}")
    if alt is None:
        raise InputError(source, "AbsoluteAltitude", "no height (neither XMP "
                         "AbsoluteAltitude nor EXIF GPSAltitude)")

    pitch = _xmp_number(tags, ("GimbalPitchDegree",), source)
    yaw = _xmp_number(tags, ("GimbalYawDegree",), source)
    if pitch is None or yaw is None:
        raise InputError(source, "GimbalPitchDegree",
                         "no gimbal angles (XMP drone-dji:GimbalPitchDegree/GimbalYawDegree)")
    roll = _xmp_number(tags, ("GimbalRollDegree",), source) or 0.0
    return DjiPhoto(Path(path), lat, lon, alt,
                    _xmp_number(tags, ("RelativeAltitude",), source), pitch, yaw, roll,
                    _intrinsics(tags, exif_tags, size, fallback_intrinsics, source))


def photo_paths(photos: str | os.PathLike | Sequence[str | os.PathLike]
                ) -> tuple[str, list[Path]]:
    """(source to name in errors, the JPEG files): a folder's JPEGs in name order, one file,
    or a list of files as given.

    Raises InputError for a missing path or a folder without JPEGs.
    """
    if isinstance(photos, str | os.PathLike):
        path = Path(photos)
        if path.is_dir():
            try:
                files = sorted(p for p in path.iterdir()
                               if p.suffix.lower() in PHOTO_SUFFIXES and p.is_file())
            except OSError as exc:
                raise InputError(str(path), "photos", f"cannot list the folder "
                                 f"({exc.strerror or exc})") from None
            if not files:
                raise InputError(str(path), "photos", "no JPEG photos (.jpg, .jpeg) in the folder")
            return str(path), files
        if not path.is_file():
            raise InputError(str(path), "file", "does not exist")
        return str(path), [path]
    files = [Path(p) for p in photos]
    if not files:
        raise InputError("", "photos", "no photos given")
    source = os.path.commonpath([str(p.absolute().parent) for p in files])
    return source, files


def read_dji_photos(photos: str | os.PathLike | Sequence[str | os.PathLike], *,
                    intrinsics: Intrinsics | None = None, role: str = "initial",
                    origin: GeoOrigin | None = None,
                    frame: MeshFrame | None = None) -> CameraFile:
    """Read a folder (or a list) of DJI photos into a camera file in a mesh frame, metres.

    Parameters
    ----------
    photos : a folder of JPEGs (not searched recursively), one JPEG, or a list of JPEGs
    intrinsics : for photos without a focal length (EXIF or DJI calibration)
    role : ``initial`` or ``candidate``, for every camera
    origin : put the photos in local ENU about this point; default the first usable photo's
        position
    frame : the mesh frame to put the photos in instead (e.g. the UTM grid of an
        OpenDroneMap mesh, so that photos and mesh share it); overrides ``origin``

    Returns
    -------
    CameraFile whose cameras are named by file name, with its ``frame`` set and extra values
    ``photo`` (the path) and, where known, ``relative_altitude_m``.

    Raises
    ------
    InputError
        ``<folder>: photos: ...`` when no photo is usable; each unusable photo is left out with
        a warning naming it.
    """
    source, files = photo_paths(photos)
    usable: list[DjiPhoto] = []
    for path in files:
        try:
            usable.append(read_dji_photo(path, intrinsics))
        except InputError as error:
            warn_skipped(error)
    if not usable:
        raise InputError(source, "photos", f"none of the {len(files)} photo(s) is usable "
                         "(see the warnings)")
    if frame is None:
        first = usable[0]
        frame = MeshFrame.enu(origin or GeoOrigin(first.lat_deg, first.lon_deg, first.alt_m))
    try:
        positions = frame.local_from_geodetic([p.lat_deg for p in usable],
                                              [p.lon_deg for p in usable],
                                              [p.alt_m for p in usable])
        headings = frame.local_headings_deg([p.yaw_deg for p in usable], positions)
    except InputError as error:
        raise InputError(source, "photos", f"cannot put the photos in {frame.describe()}: "
                         f"{error.message}") from None
    cameras, extras = [], []
    for photo, position, heading in zip(usable, positions, headings, strict=True):
        try:
            # A heading turned by the convergence may leave [-360, 360] by a hair.
            camera = Camera(position, photo.pitch_deg, math.remainder(heading, 360.0),
                            photo.intrinsics, photo.path.name)
        except InputError as error:
            warn_skipped(located(error, str(photo.path), ""))
            continue
        if abs(photo.roll_deg) > ROLL_WARNING_DEG:
            warn_converted(str(photo.path), "GimbalRollDegree", f"gimbal roll "
                           f"{photo.roll_deg:.1f} deg dropped (our cameras have roll 0)")
        cameras.append(camera)
        extra: dict[str, object] = {"photo": str(photo.path)}
        if photo.relative_alt_m is not None:
            extra["relative_altitude_m"] = photo.relative_alt_m
        extras.append(extra)
    if not cameras:
        raise InputError(source, "photos", f"none of the {len(files)} photo(s) is usable "
                         "(see the warnings)")
    return camera_file_from(cameras, role, frame, source, extras)


# --- XMP -----------------------------------------------------------------------------------


def _dji_tags(xmp: bytes | None, source: str) -> dict[str, str]:
    """DJI's XMP values by local name, from attributes or elements in its namespace."""
    if not xmp:
        return {}
    try:
        root = defusedxml.ElementTree.fromstring(bytes(xmp).rstrip(b"\x00 \t\r\n"),
                                                 forbid_dtd=True)
    except defusedxml.DefusedXmlException as exc:
        raise InputError(source, "xmp", f"refused: the XMP declares a DTD or entities "
                         f"({type(exc).__name__})") from None
    except (ParseError, ValueError) as exc:
        raise InputError(source, "xmp", f"malformed XMP ({_reason(exc)})") from None
    tags: dict[str, str] = {}
    for element in root.iter():
        if not isinstance(element.tag, str):
            continue
        for key, value in element.attrib.items():
            namespace, name = _split_name(key)
            if DJI_NAMESPACE_MARK in namespace:
                tags.setdefault(name, value.strip())
        namespace, name = _split_name(element.tag)
        if DJI_NAMESPACE_MARK in namespace and element.text and element.text.strip():
            tags.setdefault(name, element.text.strip())
    return tags


def _split_name(qualified: str) -> tuple[str, str]:
    """``{namespace}local`` -> (namespace, local)."""
    if qualified.startswith("{") and "}" in qualified:
        namespace, local = qualified[1:].split("}", 1)
        return namespace, local
    return "", qualified


def _xmp_number(tags: Mapping[str, str], names: Sequence[str], source: str) -> float | None:
    """The first of ``names`` present, as a finite float; None when none is present."""
    for name in names:
        if name in tags:
            try:
                value = float(tags[name])
            except ValueError:
                raise InputError(source, name, f"not a number: {tags[name][:30]!r}") from None
            if not math.isfinite(value):
                raise InputError(source, name, f"must be finite, got {tags[name][:30]!r}")
            return value
    return None


# --- EXIF ----------------------------------------------------------------------------------


def _exif_position(gps: Mapping[int, object], source: str
                   ) -> tuple[float | None, float | None, float | None]:
    """Latitude, longitude (degrees, signed by their references) and height from EXIF GPS."""
    lat = _degrees(gps.get(ExifTags.GPS.GPSLatitude), gps.get(ExifTags.GPS.GPSLatitudeRef),
                   "S", source, "GPSLatitude")
    lon = _degrees(gps.get(ExifTags.GPS.GPSLongitude), gps.get(ExifTags.GPS.GPSLongitudeRef),
                   "W", source, "GPSLongitude")
    alt = None
    if ExifTags.GPS.GPSAltitude in gps:
        alt = _exif_float(gps[ExifTags.GPS.GPSAltitude], source, "GPSAltitude")
        below_sea_level = gps.get(ExifTags.GPS.GPSAltitudeRef) in (1, b"\x01")
        alt = -alt if below_sea_level else alt
    return lat, lon, alt


def _degrees(dms: object, ref: object, negative_ref: str, source: str, field: str
             ) -> float | None:
    if dms is None:
        return None
    if not isinstance(dms, tuple | list) or len(dms) != 3:
        raise InputError(source, field, "must be degrees, minutes, seconds")
    d, m, s = (_exif_float(v, source, field) for v in dms)
    if isinstance(ref, bytes):
        ref = ref.decode("ascii", "replace")
    sign = -1.0 if str(ref).strip().upper().startswith(negative_ref) else 1.0
    return sign * (d + m / 60.0 + s / 3600.0)


def _exif_float(value: object, source: str, field: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError, ZeroDivisionError):
        raise InputError(source, field, f"not a number: {str(value)[:30]!r}") from None
    if not math.isfinite(number):
        raise InputError(source, field, "not a finite number")
    return number


# --- intrinsics ----------------------------------------------------------------------------


def _intrinsics(tags: Mapping[str, str], exif: Mapping[int, object], size: tuple[int, int],
                fallback: Intrinsics | None, source: str) -> Intrinsics:
    """The photo's pinhole from the first source it has (see the module docstring)."""
    width, height = size
    calibrated = _xmp_number(tags, ("CalibratedFocalLength",), source)
    if calibrated is not None:
        cx = _xmp_number(tags, ("CalibratedOpticalCenterX",), source)
        cy = _xmp_number(tags, ("CalibratedOpticalCenterY",), source)
        return _build(source, "CalibratedFocalLength",
                      lambda: Intrinsics(width, height, calibrated, cx, cy))
    focal_mm = exif.get(ExifTags.Base.FocalLength)
    x_resolution = exif.get(ExifTags.Base.FocalPlaneXResolution)
    if focal_mm is not None and x_resolution is not None:
        unit = exif.get(ExifTags.Base.FocalPlaneResolutionUnit, 2)
        if unit not in _MM_PER_RESOLUTION_UNIT:
            raise InputError(source, "FocalPlaneResolutionUnit", f"unknown unit {unit!r}")
        px_per_mm = (_exif_float(x_resolution, source, "FocalPlaneXResolution")
                     / _MM_PER_RESOLUTION_UNIT[unit])
        focal_px = _exif_float(focal_mm, source, "FocalLength") * px_per_mm
        return _build(source, "FocalLength", lambda: Intrinsics(width, height, focal_px))
    focal_35mm = exif.get(ExifTags.Base.FocalLengthIn35mmFilm)
    if focal_35mm:
        focal_px = (_exif_float(focal_35mm, source, "FocalLengthIn35mmFilm")
                    * math.hypot(width, height) / FILM_35MM_DIAGONAL_MM)
        return _build(source, "FocalLengthIn35mmFilm",
                      lambda: Intrinsics(width, height, focal_px))
    if fallback is None:
        raise InputError(source, "focal length", "none in the XMP or EXIF (give the camera "
                         "model: width, height and field of view)")
    if (fallback.width_px, fallback.height_px) != (width, height):
        raise InputError(source, "focal length", f"none in the photo, and the camera model's "
                         f"{fallback.width_px}x{fallback.height_px} px is not the photo's "
                         f"{width}x{height} px")
    return fallback


def _build(source: str, field: str, make) -> Intrinsics:
    try:
        return make()
    except InputError as error:
        raise InputError(source, field, f"{error.field}: {error.message}") from None


def _reason(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text[:80]
