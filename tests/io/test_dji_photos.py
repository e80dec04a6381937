"""DJI photos: JPEGs written here with EXIF GPS and DJI's XMP, read back as cameras."""

import math
import struct
import time
import warnings

import geodesy
import pytest
from camera_formats import DJI_NAMESPACE, dji_attributes, dji_xmp, write_dji_jpeg

from nbvplan.camera import Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import CameraConversionWarning, SkippedCameraWarning
from nbvplan.io.cameras import GeoOrigin, read_camera_file, write_camera_file
from nbvplan.io.dji_photos import read_dji_photo, read_dji_photos

ORIGIN = GeoOrigin(47.3712, 8.5417, 410.0)
CALIBRATION = {"CalibratedFocalLength": "52.5", "CalibratedOpticalCenterX": "32.5",
               "CalibratedOpticalCenterY": "23.75"}


def vars_(origin):
    """(lat, lon, alt) of a GeoOrigin, for pymap3d's arguments."""
    return origin.lat_deg, origin.lon_deg, origin.alt_m


def photo_at(folder, name, east, north, up, pitch, yaw, roll=0.0, **more):
    """A DJI photo taken at a known ENU position about ORIGIN."""
    lat, lon, alt = geodesy.enu2geodetic(east, north, up, *vars_(ORIGIN))
    values = dji_attributes(lat, lon, alt, pitch, yaw, roll, **CALIBRATION)
    values.update(more)
    return write_dji_jpeg(folder / name, dji_xmp(values))


def recorded(read):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = read()
    return result, [(w.category, str(w.message)) for w in caught]


def test_positions_round_trip_through_lat_lon_and_the_first_photo_is_the_origin(tmp_path):
    photo_at(tmp_path, "DJI_0002.JPG", 35.0, -20.0, 42.0, -45.0, 90.0)
    photo_at(tmp_path, "DJI_0001.JPG", 5.0, 10.0, 40.0, -90.0, 0.0)
    camera_file = read_dji_photos(tmp_path, origin=ORIGIN)
    first, second = camera_file.all_cameras()
    assert (first.name, second.name) == ("DJI_0001.JPG", "DJI_0002.JPG")
    assert first.position_m == pytest.approx((5.0, 10.0, 40.0), abs=1e-4)
    assert second.position_m == pytest.approx((35.0, -20.0, 42.0), abs=1e-4)
    assert camera_file.origin == ORIGIN
    # Without an origin, the first photo (in name order) is it.
    own = read_dji_photos(tmp_path)
    assert own.all_cameras()[0].position_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    expected = geodesy.geodetic2enu(*geodesy.enu2geodetic(35.0, -20.0, 42.0, *vars_(ORIGIN)),
                                    own.origin.lat_deg, own.origin.lon_deg, own.origin.alt_m)
    assert own.all_cameras()[1].position_m == pytest.approx(expected, abs=1e-4)


def test_gimbal_angles_are_the_pose_and_the_flight_angles_are_not(tmp_path):
    photo_at(tmp_path, "a.jpg", 0, 0, 40, -90.0, 0.0)
    photo_at(tmp_path, "b.jpg", 0, 0, 40, -45.0, 90.0)
    nadir, oblique = read_dji_photos(tmp_path).all_cameras()
    assert -nadir.rotation_cam_from_world[1] == pytest.approx([0, 1, 0], abs=1e-9)  # up: north
    assert nadir.forward_w == pytest.approx([0, 0, -1])
    assert oblique.forward_w == pytest.approx([math.sqrt(0.5), 0, -math.sqrt(0.5)])
    assert oblique.pitch_deg == -45.0
    assert oblique.yaw_deg == pytest.approx(90.0, abs=1e-9)  # at the origin: true north


def test_records_keep_the_photo_and_its_relative_altitude_and_round_trip(tmp_path):
    photo_at(tmp_path, "DJI_0001.JPG", 0, 0, 40, -90.0, 12.5)
    camera_file = read_dji_photos(tmp_path, role="candidate")
    (record,) = camera_file.cameras
    assert record.role == "candidate"
    assert record.extra["photo"] == str(tmp_path / "DJI_0001.JPG")
    assert record.extra["relative_altitude_m"] == 50.0
    assert record.camera.intrinsics == Intrinsics(64, 48, 52.5, 32.5, 23.75)
    write_camera_file(tmp_path / "cams.json", camera_file)
    assert read_camera_file(tmp_path / "cams.json") == camera_file


def test_misspelt_longitude_and_xmp_values_as_elements(tmp_path):
    lat, lon, alt = geodesy.enu2geodetic(10.0, 0.0, 30.0, *vars_(ORIGIN))
    values = dji_attributes(lat, lon, alt, -60.0, 45.0, **CALIBRATION)
    values["GpsLongtitude"] = values.pop("GpsLongitude")
    write_dji_jpeg(tmp_path / "misspelt.jpg", dji_xmp(values))
    elements = "".join(f"<drone-dji:{k}>{v}</drone-dji:{k}>" for k, v in values.items())
    xmp = ('<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf='
           '"http://www.w3.org/1999/02/22-rdf-syntax-ns#"><rdf:Description '
           f'xmlns:drone-dji="{DJI_NAMESPACE}">{elements}</rdf:Description></rdf:RDF>'
           '</x:xmpmeta>').encode()
    write_dji_jpeg(tmp_path / "elements.jpg", xmp)
    for camera in read_dji_photos(tmp_path, origin=ORIGIN).all_cameras():
        assert camera.position_m == pytest.approx((10.0, 0.0, 30.0), abs=1e-4), camera.name
        assert camera.pitch_deg == -60.0
        # 10 m east of the origin, true north is 1e-4 degrees off the frame's +y.
        assert camera.yaw_deg == pytest.approx(45.0, abs=2e-4)


def test_exif_gps_when_the_xmp_has_no_position_in_both_hemispheres(tmp_path):
    for name, (lat, lon, alt) in {"sw.jpg": (-33.92487, -68.84405, -12.5),
                                  "ne.jpg": (64.83778, 147.71639, 880.0)}.items():
        values = dji_attributes(0, 0, 0, -90.0, 0.0, **CALIBRATION)
        for key in ("GpsLatitude", "GpsLongitude", "AbsoluteAltitude"):
            del values[key]
        write_dji_jpeg(tmp_path / name, dji_xmp(values), gps=(lat, lon, alt))
        photo = read_dji_photo(tmp_path / name)
        assert (photo.lat_deg, photo.lon_deg) == pytest.approx((lat, lon), abs=1e-9)
        assert photo.alt_m == pytest.approx(alt, abs=1e-6)


def test_intrinsics_from_calibration_exif_focal_plane_35mm_or_the_camera_model(tmp_path):
    base = dji_attributes(47.0, 8.0, 500.0, -90.0, 0.0)
    write_dji_jpeg(tmp_path / "plane.jpg", dji_xmp(base), focal_mm=4.5,
                   focal_plane_px_per_mm=12.0)
    assert read_dji_photo(tmp_path / "plane.jpg").intrinsics.focal_px == pytest.approx(54.0)
    write_dji_jpeg(tmp_path / "film.jpg", dji_xmp(base), focal_35mm=24)
    assert read_dji_photo(tmp_path / "film.jpg").intrinsics.focal_px == pytest.approx(
        24 * math.hypot(64, 48) / math.hypot(36, 24))
    write_dji_jpeg(tmp_path / "bare.jpg", dji_xmp(base))
    model = Intrinsics.from_hfov(64, 48, 80.0)
    assert read_dji_photo(tmp_path / "bare.jpg", model).intrinsics == model
    with pytest.raises(InputError, match="bare.jpg: focal length: none in the XMP or EXIF"):
        read_dji_photo(tmp_path / "bare.jpg")
    with pytest.raises(InputError, match="camera model's 640x480 px is not the photo's 64x48"):
        read_dji_photo(tmp_path / "bare.jpg", Intrinsics.from_hfov(640, 480, 80.0))


def test_unusable_photos_are_skipped_with_a_warning_naming_each(tmp_path):
    photo_at(tmp_path, "good.jpg", 0, 0, 40, -90.0, 0.0)
    good = dji_attributes(47.0, 8.0, 500.0, -90.0, 0.0, **CALIBRATION)
    write_dji_jpeg(tmp_path / "malformed.jpg", b"<x:xmpmeta><rdf:RDF></x:xmpmeta>")
    no_gps = {k: v for k, v in good.items() if not k.startswith("Gps")}
    write_dji_jpeg(tmp_path / "no_gps.jpg", dji_xmp(no_gps))
    no_fix = dict(good, GpsLatitude="0.000000", GpsLongitude="0.000000")
    write_dji_jpeg(tmp_path / "no_fix.jpg", dji_xmp(no_fix))
    no_gimbal = {k: v for k, v in good.items() if not k.startswith("Gimbal")}
    write_dji_jpeg(tmp_path / "no_gimbal.jpg", dji_xmp(no_gimbal))  # Flight* angles only
    write_dji_jpeg(tmp_path / "no_xmp.jpg", None, gps=(47.0, 8.0, 500.0), focal_35mm=24)
    write_dji_jpeg(tmp_path / "bad_number.jpg", dji_xmp(dict(good, GimbalPitchDegree="abc")))
    write_dji_jpeg(tmp_path / "too_steep.jpg", dji_xmp(dict(good, GimbalPitchDegree="-120")))
    (tmp_path / "not_a_photo.jpg").write_text("hello")
    huge = bytearray(photo_at(tmp_path, "huge.jpg", 0, 0, 40, -90.0, 0.0).read_bytes())
    frame = huge.index(b"\xff\xc0")  # start of frame: length, precision, height, width
    huge[frame + 5:frame + 9] = struct.pack(">HH", 65000, 65000)
    (tmp_path / "huge.jpg").write_bytes(bytes(huge))
    (tmp_path / "notes.txt").write_text("not a photo, not even looked at")

    camera_file, messages = recorded(lambda: read_dji_photos(tmp_path))
    assert [c.name for c in camera_file.all_cameras()] == ["good.jpg"]
    skipped = {m.split(": ")[0].rsplit("/", 1)[-1]: m for c, m in messages
               if c is SkippedCameraWarning}
    assert set(skipped) == {"malformed.jpg", "no_gps.jpg", "no_fix.jpg", "no_gimbal.jpg",
                            "no_xmp.jpg", "bad_number.jpg", "too_steep.jpg",
                            "not_a_photo.jpg", "huge.jpg"}
    assert "xmp: malformed XMP" in skipped["malformed.jpg"]
    assert "no GPS position" in skipped["no_gps.jpg"]
    assert "no GPS position" in skipped["no_fix.jpg"]
    assert "no gimbal angles" in skipped["no_gimbal.jpg"]
    assert "no gimbal angles" in skipped["no_xmp.jpg"]
    assert "GimbalPitchDegree: not a number" in skipped["bad_number.jpg"]
    assert "pitch_deg: must be a number in [-90, 90]" in skipped["too_steep.jpg"]
    assert "file: cannot read as a JPEG" in skipped["not_a_photo.jpg"]
    assert "exceeds limit" in skipped["huge.jpg"]
    assert all(m.endswith("; skipped") for m in skipped.values())


BOMB = (b'<?xml version="1.0"?><!DOCTYPE x:xmpmeta [<!ENTITY a "aaaaaaaaaaaaaaaaaaaaaaaaaaaa">'
        + b"".join(b'<!ENTITY %s "%s">' % (chr(98 + i).encode(), (b"&%s;" % chr(97 + i)
                                                                    .encode()) * 30)
                   for i in range(8))
        + b']><x:xmpmeta xmlns:x="adobe:ns:meta/">&i;</x:xmpmeta>')
EXTERNAL = (b'<?xml version="1.0"?><!DOCTYPE x:xmpmeta [<!ENTITY e SYSTEM '
            b'"file:///etc/passwd">]><x:xmpmeta xmlns:x="adobe:ns:meta/">&e;</x:xmpmeta>')


@pytest.mark.parametrize("xmp", [BOMB, EXTERNAL], ids=["entity bomb", "external entity"])
def test_hostile_xmp_is_refused_fast_and_the_photo_skipped(tmp_path, xmp):
    photo_at(tmp_path, "good.jpg", 0, 0, 40, -90.0, 0.0)
    write_dji_jpeg(tmp_path / "evil.jpg", xmp, gps=(47.0, 8.0, 500.0))
    start = time.perf_counter()
    camera_file, messages = recorded(lambda: read_dji_photos(tmp_path))
    assert time.perf_counter() - start < 2.0
    assert [c.name for c in camera_file.all_cameras()] == ["good.jpg"]
    (message,) = [m for c, m in messages if c is SkippedCameraWarning]
    assert "evil.jpg: xmp: refused: the XMP declares a DTD or entities" in message
    assert "root:" not in message  # nothing of /etc/passwd was read


def test_a_gimbal_roll_is_dropped_with_a_warning(tmp_path):
    photo_at(tmp_path, "rolled.jpg", 0, 0, 40, -30.0, 10.0, roll=4.0)
    photo_at(tmp_path, "level.jpg", 0, 0, 40, -30.0, 10.0, roll=0.5)
    camera_file, messages = recorded(lambda: read_dji_photos(tmp_path))
    assert len(camera_file.cameras) == 2
    rolled = [m for c, m in messages if c is CameraConversionWarning]
    assert len(rolled) == 1
    assert "rolled.jpg: GimbalRollDegree: gimbal roll 4.0 deg dropped" in rolled[0]


def test_nothing_usable_or_no_photos_is_an_error_naming_the_folder(tmp_path):
    write_dji_jpeg(tmp_path / "no_xmp.jpg", None)
    with pytest.raises(InputError) as caught, pytest.warns(SkippedCameraWarning):
        read_dji_photos(tmp_path)
    assert (caught.value.source, caught.value.field) == (str(tmp_path), "photos")
    assert "none of the 1 photo(s) is usable" in caught.value.message
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="empty: photos: no JPEG photos"):
        read_dji_photos(empty)
    with pytest.raises(InputError, match="does not exist"):
        read_dji_photos(tmp_path / "nowhere")


def test_a_list_of_photos_from_two_folders(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = photo_at(tmp_path / "a", "DJI_0001.JPG", 0, 0, 40, -90.0, 0.0)
    second = photo_at(tmp_path / "b", "DJI_0002.JPG", 10, 0, 40, -90.0, 0.0)
    camera_file = read_dji_photos([first, second], origin=ORIGIN)
    assert [c.name for c in camera_file.all_cameras()] == ["DJI_0001.JPG", "DJI_0002.JPG"]
    same_name = photo_at(tmp_path / "b", "DJI_0001.JPG", 20, 0, 40, -90.0, 0.0)
    with pytest.warns(SkippedCameraWarning, match="DJI_0001.JPG: a camera of this name"):
        assert len(read_dji_photos([first, same_name]).cameras) == 1
