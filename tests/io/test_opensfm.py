"""OpenSfM / OpenDroneMap reconstructions: frames (reference_lla, --origin, ODM's mesh grid),
camera models and malformed files."""

import json
import math
import warnings

import geodesy
import pytest
from camera_formats import assert_same_cameras, opensfm_reconstruction, pose_of, write_opensfm

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import CameraConversionWarning, SkippedCameraWarning
from nbvplan.io.cameras import GeoOrigin
from nbvplan.io.frames import MeshFrame
from nbvplan.io.opensfm import read_opensfm

K = Intrinsics(5472, 3648, 3650.0, 2740.0, 1820.5)
REFERENCE = (47.3712, 10.2, 420.0)
CAMERAS = [Camera((0.0, 0.0, 60.0), -90.0, 0.0, K, "DJI_0001.JPG"),
           Camera((80.0, -40.0, 45.0), -45.0, 90.0, K, "DJI_0002.JPG")]


def odm_project(tmp_path, poses, coords="WGS84 UTM 32N\n590000 5247000\n"):
    """An ODM project as ODM 2.x leaves it: the exact topocentric reconstruction, a
    reconstruction.json in the grid frame (here a decoy with other poses) and coords.txt."""
    opensfm = tmp_path / "opensfm"
    write_opensfm(opensfm / "reconstruction.topocentric.json", poses, REFERENCE)
    decoy = [pose_of(c.with_pose((1e5, 1e5, 0.0), -10.0, 10.0)) for c in CAMERAS]
    write_opensfm(opensfm / "reconstruction.json", decoy, REFERENCE)
    (tmp_path / "odm_georeferencing").mkdir()
    (tmp_path / "odm_georeferencing" / "coords.txt").write_text(coords)
    return tmp_path


def test_plain_opensfm_is_enu_about_reference_lla(tmp_path):
    path = write_opensfm(tmp_path / "reconstruction.json", [pose_of(c) for c in CAMERAS],
                         REFERENCE)
    camera_file = read_opensfm(path)
    assert camera_file.origin == GeoOrigin(*REFERENCE)
    assert_same_cameras(camera_file.all_cameras(), CAMERAS)
    nadir, oblique = camera_file.all_cameras()
    assert -nadir.rotation_cam_from_world[1] == pytest.approx([0, 1, 0], abs=1e-9)
    assert oblique.forward_w == pytest.approx([math.sqrt(0.5), 0, -math.sqrt(0.5)], abs=1e-9)


def test_a_given_origin_moves_the_cameras_exactly(tmp_path):
    path = write_opensfm(tmp_path / "reconstruction.json", [pose_of(c) for c in CAMERAS],
                         REFERENCE)
    origin = GeoOrigin(47.3705, 10.1990, 400.0)
    camera_file = read_opensfm(path, origin=origin)
    assert camera_file.origin == origin
    for want, got in zip(CAMERAS, camera_file.all_cameras(), strict=True):
        lla = geodesy.enu2geodetic(*want.position_m, *REFERENCE)
        expected = geodesy.geodetic2enu(*lla, origin.lat_deg, origin.lon_deg, origin.alt_m)
        assert got.position_m == pytest.approx(expected, abs=1e-6)
        # 100 m apart, the local verticals differ by only ~1e-3 degrees.
        assert got.forward_w == pytest.approx(want.forward_w, abs=1e-4)


def test_odm_project_cameras_land_in_the_mesh_grid_frame(tmp_path):
    import pyproj

    project = odm_project(tmp_path, [pose_of(c) for c in CAMERAS])
    utm = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    for path in (project, project / "opensfm", project / "opensfm" / "reconstruction.json"):
        camera_file = read_opensfm(path)
        assert camera_file.frame == MeshFrame.projected("EPSG:32632", (590000.0, 5247000.0))
        assert camera_file.origin is None  # the frame is a map grid, not ENU about a point
        for want, got in zip(CAMERAS, camera_file.all_cameras(), strict=True):
            lat, lon, height = geodesy.enu2geodetic(*want.position_m, *REFERENCE)
            x, y = utm.transform(lon, lat)
            assert got.position_m == pytest.approx((x - 590000.0, y - 5247000.0, height),
                                                   abs=1e-6)
            # Grid north is turned against true north by the convergence (~0.9 deg here).
            turn = -pyproj.Proj("EPSG:32632").get_factors(lon, lat).meridian_convergence
            assert math.remainder(got.yaw_deg - (want.yaw_deg + turn), 360) == pytest.approx(
                0.0, abs=1e-3)
            assert got.pitch_deg == pytest.approx(want.pitch_deg, abs=1e-2)


def test_reference_lla_json_beside_the_reconstruction(tmp_path):
    reconstruction = opensfm_reconstruction([pose_of(c) for c in CAMERAS], None)
    (tmp_path / "reconstruction.json").write_text(json.dumps([reconstruction]))
    (tmp_path / "reference_lla.json").write_text(json.dumps(
        {"latitude": REFERENCE[0], "longitude": REFERENCE[1], "altitude": REFERENCE[2]}))
    assert read_opensfm(tmp_path).origin == GeoOrigin(*REFERENCE)


def test_without_geotags_the_frame_is_kept_and_there_is_no_origin(tmp_path):
    path = write_opensfm(tmp_path / "reconstruction.json", [pose_of(c) for c in CAMERAS])
    camera_file = read_opensfm(path)
    assert camera_file.origin is None
    assert_same_cameras(camera_file.all_cameras(), CAMERAS)


def test_perspective_model_and_partial_reconstructions(tmp_path):
    first = opensfm_reconstruction([pose_of(CAMERAS[0])], REFERENCE)
    first["cameras"] = {"cam0": {"projection_type": "perspective", "width": 5472,
                                 "height": 3648, "focal": 0.6666, "k1": -0.01, "k2": 0.0}}
    partial = opensfm_reconstruction([pose_of(CAMERAS[1])], REFERENCE)
    path = tmp_path / "reconstruction.json"
    path.write_text(json.dumps([first, partial]))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        camera_file = read_opensfm(path)
    skipped = [w.message for w in caught if w.category is SkippedCameraWarning]
    assert len(skipped) == 1 and skipped[0].count == 1
    assert "only the first of 2" in str(skipped[0])
    (camera,) = camera_file.all_cameras()
    assert camera.intrinsics == Intrinsics(5472, 3648, 0.6666 * 5472)
    assert any(w.category is CameraConversionWarning and "lens distortion" in str(w.message)
               for w in caught)


def test_shots_of_a_fisheye_model_and_broken_shots_are_skipped(tmp_path):
    reconstruction = opensfm_reconstruction([pose_of(c) for c in CAMERAS], REFERENCE)
    reconstruction["cameras"]["cam1"]["projection_type"] = "fisheye"
    reconstruction["shots"]["broken.jpg"] = {"camera": "cam0", "rotation": [0, 0],
                                             "translation": [0, 0, 0]}
    path = tmp_path / "reconstruction.json"
    path.write_text(json.dumps([reconstruction]))
    with pytest.warns(SkippedCameraWarning) as caught:
        camera_file = read_opensfm(path)
    messages = [str(w.message) for w in caught]
    assert any("shots.broken.jpg.rotation: must be a list of 3" in m for m in messages)
    assert any("cameras.cam1.projection_type: 'fisheye' is not a pinhole model" in m
               for m in messages)
    assert [c.name for c in camera_file.all_cameras()] == ["DJI_0001.JPG"]


@pytest.mark.parametrize("text, field", [
    ("not json", "json"), ("42", "top level"), ('[{"cameras": {}}]', "shots"),
    ('[{"cameras": [], "shots": {"a": {}}}]', "cameras"),
    ('[{"shots": {"a": {}}, "reference_lla": {"latitude": 95, "longitude": 0, '
     '"altitude": 0}}]', "reference_lla.lat_deg"),
])
def test_malformed_reconstructions_name_the_file_and_field(tmp_path, text, field):
    path = tmp_path / "reconstruction.json"
    path.write_text(text)
    with pytest.raises(InputError) as caught:
        read_opensfm(path)
    assert caught.value.source == str(path)
    assert caught.value.field == field


def test_no_usable_shot_is_an_error_after_the_warnings(tmp_path):
    path = tmp_path / "reconstruction.json"
    path.write_text('[{"cameras": {}, "shots": {"a.jpg": {"rotation": [0, 0, 0], '
                    '"translation": [0, 0, 0], "camera": "x"}}}]')
    with pytest.raises(InputError, match="shots: no usable shot"):
        with pytest.warns(SkippedCameraWarning, match="shots.a.jpg.camera: unknown camera model"):
            read_opensfm(path)


def test_a_folder_without_a_reconstruction_is_refused(tmp_path):
    with pytest.raises(InputError, match="no reconstruction.json"):
        read_opensfm(tmp_path)


def test_odm_grid_frame_needs_a_usable_coords_file(tmp_path):
    project = odm_project(tmp_path, [pose_of(c) for c in CAMERAS], coords="garbage\n")
    with pytest.raises(InputError, match="coords.txt: file"):
        read_opensfm(project)
