"""Writers of third-party camera formats for tests: each writes a file from known poses.

They are written from the formats' own descriptions (not with our readers' code), so that a
reader tested on their output is tested against the format, not against itself.
"""

from __future__ import annotations

import io
import json
import math
import struct
from dataclasses import dataclass
from pathlib import Path

import geodesy
import numpy as np
import pytest
from PIL import ExifTags, Image

from nbvplan.camera import Camera, Intrinsics

DJI_NAMESPACE = "http://www.dji.com/drone-dji/1.0/"


@dataclass(frozen=True)
class Pose:
    """A camera as a third-party file holds it: a full rotation (roll allowed) and a centre."""

    name: str
    rotation_cam_from_world: np.ndarray
    """(3, 3), rows = the camera's right, down, forward axes in the world (OpenCV camera)."""
    center_w: np.ndarray
    intrinsics: Intrinsics


def pose_of(camera: Camera, roll_deg: float = 0.0) -> Pose:
    """The camera's pose, turned by ``roll_deg`` about its optical axis (right edge down)."""
    r = math.radians(roll_deg)
    roll = np.array([[math.cos(r), math.sin(r), 0.0], [-math.sin(r), math.cos(r), 0.0],
                     [0.0, 0.0, 1.0]])
    return Pose(camera.name, roll @ camera.rotation_cam_from_world, camera.center_w,
                camera.intrinsics)


def assert_same_cameras(got: list[Camera], want: list[Camera], abs_m: float = 1e-6,
                        abs_deg: float = 1e-6) -> None:
    """Same names, intrinsics and poses: positions to ``abs_m``, angles to ``abs_deg``."""
    assert [c.name for c in got] == [c.name for c in want]
    for have, expected in zip(got, want, strict=True):
        assert have.position_m == pytest.approx(expected.position_m, abs=abs_m), have.name
        assert have.pitch_deg == pytest.approx(expected.pitch_deg, abs=abs_deg), have.name
        assert math.remainder(have.yaw_deg - expected.yaw_deg, 360.0) == pytest.approx(
            0.0, abs=abs_deg), have.name
        assert have.intrinsics.width_px == expected.intrinsics.width_px
        assert have.intrinsics.height_px == expected.intrinsics.height_px
        for name in ("focal_px", "cx_px", "cy_px"):
            assert getattr(have.intrinsics, name) == pytest.approx(
                getattr(expected.intrinsics, name), rel=1e-9), (have.name, name)


def quaternion_wxyz(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> unit quaternion (w, x, y, z), w >= 0 (Shepperd's method)."""
    m = rotation
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0] * 4
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.array(q)
    return q if q[0] >= 0 else -q


def axis_angle(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> rotation vector (axis times angle), through the quaternion."""
    w, *xyz = quaternion_wxyz(rotation)
    xyz = np.array(xyz)
    sin_half = float(np.linalg.norm(xyz))
    if sin_half < 1e-15:
        return np.zeros(3)
    angle = 2.0 * math.atan2(sin_half, w)
    return xyz / sin_half * angle


# --- COLMAP --------------------------------------------------------------------------------


def write_colmap_text(folder: Path, poses: list[Pose], model: str = "PINHOLE",
                      extra_params: tuple[float, ...] = ()) -> Path:
    """cameras.txt (one camera per pose) and images.txt (empty points lines), full precision."""
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["# Camera list with one line of data per camera:", "#   CAMERA_ID, MODEL, ..."]
    for i, pose in enumerate(poses, start=1):
        k = pose.intrinsics
        focal = [k.focal_px] if model.startswith("SIMPLE") or model == "RADIAL" else [
            k.focal_px, k.focal_px]
        params = [*focal, k.cx_px, k.cy_px, *extra_params]
        lines.append(f"{i} {model} {k.width_px} {k.height_px} " + _numbers(params))
    (folder / "cameras.txt").write_text("\n".join(lines) + "\n")
    lines = ["# Image list with two lines of data per image:", "#   IMAGE_ID, QW, ..."]
    for i, pose in enumerate(poses, start=1):
        q = quaternion_wxyz(pose.rotation_cam_from_world)
        t = -pose.rotation_cam_from_world @ pose.center_w
        lines.append(f"{i} " + _numbers([*q, *t]) + f" {i} {pose.name}")
        lines.append("")  # no 2D points
    (folder / "images.txt").write_text("\n".join(lines) + "\n")
    return folder


COLMAP_MODEL_IDS = {"SIMPLE_PINHOLE": 0, "PINHOLE": 1, "SIMPLE_RADIAL": 2, "OPENCV": 4,
                    "OPENCV_FISHEYE": 5}


def write_colmap_binary(folder: Path, poses: list[Pose], model: str = "PINHOLE",
                        extra_params: tuple[float, ...] = ()) -> Path:
    """cameras.bin and images.bin as COLMAP writes them (little-endian), two 2D points each."""
    folder.mkdir(parents=True, exist_ok=True)
    data = struct.pack("<Q", len(poses))
    for i, pose in enumerate(poses, start=1):
        k = pose.intrinsics
        focal = [k.focal_px] if model.startswith("SIMPLE") else [k.focal_px, k.focal_px]
        params = [*focal, k.cx_px, k.cy_px, *extra_params]
        data += struct.pack("<iiQQ", i, COLMAP_MODEL_IDS[model], k.width_px, k.height_px)
        data += struct.pack(f"<{len(params)}d", *params)
    (folder / "cameras.bin").write_bytes(data)
    data = struct.pack("<Q", len(poses))
    for i, pose in enumerate(poses, start=1):
        q = quaternion_wxyz(pose.rotation_cam_from_world)
        t = -pose.rotation_cam_from_world @ pose.center_w
        data += struct.pack("<i7di", i, *q, *t, i) + pose.name.encode() + b"\x00"
        data += struct.pack("<Q", 2) + struct.pack("<ddq", 10.0, 20.0, -1) * 2
    (folder / "images.bin").write_bytes(data)
    return folder


# --- OpenSfM -------------------------------------------------------------------------------


def opensfm_reconstruction(poses: list[Pose], reference: tuple[float, float, float] | None
                           ) -> dict:
    """One OpenSfM reconstruction: a perspective camera model per pose, shots world-to-camera."""
    cameras, shots = {}, {}
    for i, pose in enumerate(poses):
        k = pose.intrinsics
        size = max(k.width_px, k.height_px)
        cameras[f"cam{i}"] = {"projection_type": "brown", "width": k.width_px,
                              "height": k.height_px, "focal_x": k.focal_px / size,
                              "focal_y": k.focal_px / size,
                              "c_x": (k.cx_px - k.width_px / 2) / size,
                              "c_y": (k.cy_px - k.height_px / 2) / size,
                              "k1": 0.0, "k2": 0.0, "k3": 0.0, "p1": 0.0, "p2": 0.0}
        shots[pose.name] = {"camera": f"cam{i}",
                            "rotation": axis_angle(pose.rotation_cam_from_world).tolist(),
                            "translation": (-pose.rotation_cam_from_world
                                            @ pose.center_w).tolist()}
    reconstruction = {"cameras": cameras, "shots": shots, "points": {}}
    if reference is not None:
        reconstruction["reference_lla"] = dict(zip(("latitude", "longitude", "altitude"),
                                                   reference, strict=True))
    return reconstruction


def write_opensfm(path: Path, poses: list[Pose],
                  reference: tuple[float, float, float] | None = None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([opensfm_reconstruction(poses, reference)]))
    return path


# --- Metashape -----------------------------------------------------------------------------


def write_metashape(path: Path, poses: list[Pose], *, chunk_scale: float = 1.0,
                    chunk_rotation: np.ndarray | None = None,
                    chunk_translation: np.ndarray | None = None,
                    ecef_origin: tuple[float, float, float] | None = None) -> Path:
    """A camera export with one sensor per pose. The chunk similarity maps chunk -> world;
    with ``ecef_origin`` the world is Earth-centred and the poses are ENU about that point."""
    turn = np.eye(3) if chunk_rotation is None else chunk_rotation
    shift = np.zeros(3) if chunk_translation is None else chunk_translation
    sensors, cameras = [], []
    for i, pose in enumerate(poses):
        k = pose.intrinsics
        sensors.append(
            f'<sensor id="{i}" label="s{i}" type="frame">'
            f'<resolution width="{k.width_px}" height="{k.height_px}"/>'
            f'<calibration type="frame" class="adjusted">'
            f'<resolution width="{k.width_px}" height="{k.height_px}"/>'
            f"<f>{k.focal_px!r}</f><cx>{k.cx_px - k.width_px / 2!r}</cx>"
            f"<cy>{k.cy_px - k.height_px / 2!r}</cy></calibration></sensor>")
        world_from_cam = pose.rotation_cam_from_world.T
        center = pose.center_w
        if ecef_origin is not None:
            lat0, lon0, h0 = ecef_origin
            center = np.array(geodesy.enu2ecef(*center, lat0, lon0, h0))
            world_from_cam = np.column_stack([geodesy.enu2uvw(*column, lat0, lon0)
                                              for column in world_from_cam.T])
        chunk_from_cam = turn.T @ world_from_cam
        chunk_center = turn.T @ (center - shift) / chunk_scale
        matrix = np.eye(4)
        matrix[:3, :3], matrix[:3, 3] = chunk_from_cam, chunk_center
        numbers = " ".join(repr(float(v)) for v in matrix.ravel())
        cameras.append(f'<camera id="{i}" sensor_id="{i}" label="{pose.name}">'
                       f"<transform>{numbers}</transform></camera>")
    reference = ('<reference>GEOGCS["WGS 84",DATUM["World Geodetic System 1984"]]</reference>'
                 if ecef_origin is not None else '<reference>LOCAL_CS["Local Coordinates"]'
                 "</reference>")
    transform = (f"<transform><rotation>{' '.join(repr(float(v)) for v in turn.ravel())}"
                 f"</rotation><translation>{' '.join(repr(float(v)) for v in shift)}"
                 f"</translation><scale>{chunk_scale!r}</scale></transform>")
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<document version="1.5.0">'
                    f'<chunk label="Chunk 1"><sensors>{"".join(sensors)}</sensors>'
                    f'<cameras><group id="0" label="flight">{"".join(cameras)}</group>'
                    f"</cameras>{reference}{transform}</chunk></document>\n")
    return path


# --- NeRF ----------------------------------------------------------------------------------


def write_nerf(path: Path, poses: list[Pose], per_frame_intrinsics: bool = False) -> Path:
    """transforms.json: camera-to-world in OpenGL camera axes (y up, z backward)."""
    frames = []
    for pose in poses:
        world_from_gl = pose.rotation_cam_from_world.T @ np.diag([1.0, -1.0, -1.0])
        matrix = np.eye(4)
        matrix[:3, :3], matrix[:3, 3] = world_from_gl, pose.center_w
        frame = {"file_path": f"./images/{pose.name}", "transform_matrix": matrix.tolist()}
        if per_frame_intrinsics:
            k = pose.intrinsics
            frame.update(fl_x=k.focal_px, fl_y=k.focal_px, cx=k.cx_px, cy=k.cy_px,
                         w=k.width_px, h=k.height_px)
        frames.append(frame)
    document: dict = {"camera_model": "OPENCV", "frames": frames}
    if not per_frame_intrinsics:
        k = poses[0].intrinsics
        document.update(camera_angle_x=2 * math.atan(k.width_px / (2 * k.focal_px)),
                        w=k.width_px, h=k.height_px, cx=k.cx_px, cy=k.cy_px)
    path.write_text(json.dumps(document))
    return path


# --- DJI photos ----------------------------------------------------------------------------


def dji_xmp(attributes: dict[str, object]) -> bytes:
    """An XMP packet with DJI's values as attributes of rdf:Description, as DJI writes it."""
    values = " ".join(f'drone-dji:{key}="{value}"' for key, value in attributes.items())
    return (
        '<?xpacket begin="\ufeff" id="W5M0MpCehiHzreSzNTczkc9d"?>'
        '<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF '
        'xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">'
        f'<rdf:Description rdf:about="DJI" xmlns:drone-dji="{DJI_NAMESPACE}" {values}/>'
        '</rdf:RDF></x:xmpmeta><?xpacket end="w"?>').encode()


def dji_attributes(lat: float, lon: float, alt: float, pitch: float, yaw: float,
                   roll: float = 0.0, **more: object) -> dict[str, object]:
    """DJI's XMP values for a pose; ``more`` adds or overrides keys."""
    values: dict[str, object] = {
        "GpsLatitude": f"{lat:.10f}", "GpsLongitude": f"{lon:+.10f}",
        "AbsoluteAltitude": f"{alt:+.6f}", "RelativeAltitude": "+50.000",
        "GimbalRollDegree": f"{roll:+.2f}", "GimbalYawDegree": f"{yaw:+.2f}",
        "GimbalPitchDegree": f"{pitch:+.2f}",
        # The aircraft's own angles, which must not be used for the camera.
        "FlightRollDegree": "+5.00", "FlightYawDegree": "+123.00", "FlightPitchDegree": "-7.00",
    }
    values.update(more)
    return values


def write_dji_jpeg(path: Path, xmp: bytes | None, *, size: tuple[int, int] = (64, 48),
                   gps: tuple[float, float, float] | None = None,
                   focal_mm: float | None = None, focal_35mm: int | None = None,
                   focal_plane_px_per_mm: float | None = None) -> Path:
    """A small JPEG with optional EXIF GPS/focal tags and an XMP packet in its own APP1."""
    exif = Image.Exif()
    if gps is not None:
        lat, lon, alt = gps
        ifd = exif.get_ifd(ExifTags.IFD.GPSInfo)
        ifd[ExifTags.GPS.GPSLatitudeRef] = "N" if lat >= 0 else "S"
        ifd[ExifTags.GPS.GPSLatitude] = _dms(abs(lat))
        ifd[ExifTags.GPS.GPSLongitudeRef] = "E" if lon >= 0 else "W"
        ifd[ExifTags.GPS.GPSLongitude] = _dms(abs(lon))
        ifd[ExifTags.GPS.GPSAltitudeRef] = b"\x00" if alt >= 0 else b"\x01"
        ifd[ExifTags.GPS.GPSAltitude] = abs(alt)
    ifd = exif.get_ifd(ExifTags.IFD.Exif)
    if focal_mm is not None:
        ifd[ExifTags.Base.FocalLength] = focal_mm
    if focal_35mm is not None:
        ifd[ExifTags.Base.FocalLengthIn35mmFilm] = focal_35mm
    if focal_plane_px_per_mm is not None:
        ifd[ExifTags.Base.FocalPlaneXResolution] = focal_plane_px_per_mm
        ifd[ExifTags.Base.FocalPlaneResolutionUnit] = 4  # millimetres
    buffer = io.BytesIO()
    Image.new("RGB", size, (40, 90, 40)).save(buffer, "JPEG", exif=exif)
    data = buffer.getvalue()
    if xmp is not None:
        payload = b"http://ns.adobe.com/xap/1.0/\x00" + xmp
        segment = b"\xff\xe1" + struct.pack(">H", len(payload) + 2) + payload
        data = data[:2] + segment + data[2:]  # right after the start-of-image marker
    path.write_bytes(data)
    return path


def _numbers(values) -> str:
    """Numbers as text at full precision (the shortest repr that reads back exactly)."""
    return " ".join(repr(float(v)) for v in values)


def _dms(degrees: float) -> tuple[float, float, float]:
    d = math.floor(degrees)
    m = math.floor((degrees - d) * 60)
    return float(d), float(m), (degrees - d - m / 60) * 3600


def write_dji_photo(path: Path, position_m, pitch_deg: float, yaw_deg: float, hfov_deg: float,
                    origin, size: tuple[int, int] = (64, 48)) -> None:
    """A DJI-style JPEG whose XMP says it was taken at ``position_m`` (local ENU about the
    GeoOrigin ``origin``) with that gimbal pitch and compass yaw, by a camera of that
    horizontal field of view (CalibratedFocalLength and optical centre for ``size``)."""
    lat, lon, height = geodesy.enu2geodetic(*position_m, origin.lat_deg, origin.lon_deg,
                                            origin.alt_m)
    width, image_height = size
    focal_px = width / 2 / math.tan(math.radians(hfov_deg) / 2)
    xmp = dji_xmp(dji_attributes(lat, lon, height, pitch_deg, yaw_deg,
                                 CalibratedFocalLength=f"{focal_px:.6f}",
                                 CalibratedOpticalCenterX=f"{width / 2:.3f}",
                                 CalibratedOpticalCenterY=f"{image_height / 2:.3f}"))
    write_dji_jpeg(path, xmp, size=size)
