"""What the camera readers share: rotations, roll, the camera file, UTM and ODM's grid frame;
and every format agreeing on the same cameras."""

import math
import warnings

import numpy as np
import pymap3d
import pytest
from camera_formats import (
    pose_of,
    write_colmap_binary,
    write_colmap_text,
    write_metashape,
    write_nerf,
    write_opensfm,
)

from nbvplan.camera import Camera, Intrinsics, rotation_cam_from_world
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import (
    CameraConversionWarning,
    EnuFrame,
    SkippedCameraWarning,
    UtmGridFrame,
    camera_file_from,
    ecef_from_enu,
    geodetic_from_utm,
    nearest_rotation,
    read_odm_georeference,
    roll_free_camera,
    rotation_from_axis_angle,
    rotation_from_quaternion,
    utm_from_geodetic,
)
from nbvplan.io.cameras import GeoOrigin
from nbvplan.io.colmap import read_colmap
from nbvplan.io.metashape import read_metashape
from nbvplan.io.nerf import read_nerf
from nbvplan.io.opensfm import read_opensfm

K = Intrinsics(640, 480, 500.0, 321.5, 238.25)

CAMERAS = [
    Camera((0.0, 0.0, 40.0), -90.0, 0.0, K, "nadir_yaw0.jpg"),
    Camera((12.0, -3.0, 25.0), -45.0, 90.0, K, "oblique_east.jpg"),
    Camera((-7.5, 20.0, 31.0), -89.99, -170.0, K, "near_nadir.jpg"),
    Camera((3.0, 4.0, 5.0), 10.0, 33.3, K, "up_a_little.jpg"),
    Camera((-40.0, -12.0, 18.0), -62.0, -101.0, K, "oblique_wsw.jpg"),
]


def read_every_format(tmp_path, poses):
    """The same poses written in each format and read back, by format name."""
    return {
        "colmap text": read_colmap(write_colmap_text(tmp_path / "txt", poses)),
        "colmap binary": read_colmap(write_colmap_binary(tmp_path / "bin", poses)),
        "opensfm": read_opensfm(write_opensfm(tmp_path / "osfm" / "reconstruction.json", poses)),
        "metashape": read_metashape(write_metashape(tmp_path / "cams.xml", poses)),
        "metashape scaled chunk": read_metashape(write_metashape(
            tmp_path / "cams_scaled.xml", poses, chunk_scale=2.5,
            chunk_rotation=rotation_from_axis_angle([0.3, -0.2, 1.1]),
            chunk_translation=np.array([1000.0, -250.0, 12.0]))),
        "nerf": read_nerf(write_nerf(tmp_path / "transforms.json", poses)),
    }


def test_the_same_cameras_read_from_every_format_agree_to_1e_6(tmp_path):
    poses = [pose_of(c) for c in CAMERAS]
    for kind, camera_file in read_every_format(tmp_path, poses).items():
        got = camera_file.all_cameras()
        assert [c.name for c in got] == [c.name for c in CAMERAS], kind
        for want, have in zip(CAMERAS, got, strict=True):
            assert have.position_m == pytest.approx(want.position_m, abs=1e-6), (kind, want.name)
            assert have.pitch_deg == pytest.approx(want.pitch_deg, abs=1e-6), (kind, want.name)
            assert math.remainder(have.yaw_deg - want.yaw_deg, 360) == pytest.approx(
                0.0, abs=1e-6), (kind, want.name)
            assert have.intrinsics.focal_px == pytest.approx(K.focal_px, rel=1e-9), kind
            assert (have.intrinsics.cx_px, have.intrinsics.cy_px) == pytest.approx(
                (K.cx_px, K.cy_px), abs=1e-9), kind
            assert have.rotation_cam_from_world == pytest.approx(
                want.rotation_cam_from_world, abs=1e-7), (kind, want.name)


def test_known_poses_in_every_format(tmp_path):
    """Nadir with yaw 0: image-up north. Pitch -45 with yaw 90: looks east and down."""
    poses = [pose_of(CAMERAS[0]), pose_of(CAMERAS[1])]
    for kind, camera_file in read_every_format(tmp_path, poses).items():
        nadir, oblique = camera_file.all_cameras()
        image_up = -nadir.rotation_cam_from_world[1]
        assert image_up == pytest.approx([0.0, 1.0, 0.0], abs=1e-9), kind
        assert nadir.forward_w == pytest.approx([0.0, 0.0, -1.0], abs=1e-9), kind
        assert oblique.forward_w == pytest.approx([math.sqrt(0.5), 0.0, -math.sqrt(0.5)],
                                                  abs=1e-9), kind


def test_a_rolled_camera_is_kept_nearby_with_a_warning_naming_file_and_camera(tmp_path):
    camera = CAMERAS[1]
    with pytest.warns(CameraConversionWarning) as caught:
        camera_file = read_colmap(write_colmap_text(tmp_path, [pose_of(camera, roll_deg=7.0)]))
    assert any("images.txt: oblique_east.jpg: rolled" in str(w.message) for w in caught)
    (got,) = camera_file.all_cameras()
    angle = math.degrees(math.acos(float(got.forward_w @ camera.forward_w)))
    assert 0.1 < angle < 7.0


def test_a_nearly_nadir_photo_keeps_its_image_orientation_without_a_warning(tmp_path):
    """Photogrammetry tilts nadir photos a little; the image must not turn with the tilt."""
    nadir = CAMERAS[0].with_pose((0, 0, 40), -90.0, 30.0)
    tilt_east = rotation_from_axis_angle(np.radians([0.0, 0.3, 0.0]))
    tilted = pose_of(nadir)
    tilted = type(tilted)(tilted.name, tilted.rotation_cam_from_world @ tilt_east,
                          tilted.center_w, K)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (got,) = read_colmap(write_colmap_text(tmp_path, [tilted])).all_cameras()
    assert got.yaw_deg == pytest.approx(30.0, abs=0.01)
    assert got.pitch_deg == pytest.approx(-90.0, abs=0.31)
    image_up = -got.rotation_cam_from_world[1]
    assert math.degrees(math.atan2(image_up[0], image_up[1])) == pytest.approx(30.0, abs=0.01)


def test_a_roll_below_one_degree_is_dropped_silently():
    rolled = pose_of(CAMERAS[4], roll_deg=0.9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        camera = roll_free_camera(rolled.rotation_cam_from_world, rolled.center_w, K, "c",
                                      "f")
    assert camera.forward_w == pytest.approx(CAMERAS[4].forward_w, abs=0.01)


def test_quaternion_and_axis_angle_give_the_rotation_they_describe():
    half = math.sqrt(0.5)
    # 90 degrees about z: x -> y.
    assert rotation_from_quaternion([half, 0, 0, half]) @ [1, 0, 0] == pytest.approx([0, 1, 0])
    assert rotation_from_axis_angle([0, 0, math.pi / 2]) @ [1, 0, 0] == pytest.approx([0, 1, 0])
    assert rotation_from_quaternion([2.0, 0, 0, 0]) == pytest.approx(np.eye(3))  # normalised
    assert rotation_from_axis_angle([0, 0, 0]) == pytest.approx(np.eye(3))
    with pytest.raises(InputError, match="quaternion"):
        rotation_from_quaternion([0, 0, 0, 0])


def test_nearest_rotation_cleans_printed_digits_and_refuses_a_scaled_matrix():
    exact = rotation_cam_from_world(-0.7, 2.1)
    printed = np.round(exact, 6)
    cleaned = nearest_rotation(printed)
    assert cleaned @ cleaned.T == pytest.approx(np.eye(3), abs=1e-12)
    assert cleaned == pytest.approx(exact, abs=2e-6)
    for bad in (1.1 * exact, exact @ np.diag([1, 1, -1])):
        with pytest.raises(InputError, match="not a rotation"):
            nearest_rotation(bad)


def test_camera_file_takes_the_most_common_intrinsics_and_skips_repeated_names():
    other = Intrinsics(320, 240, 250.0)
    cameras = [Camera((0, 0, 10), -90, 0, other, "a"), Camera((1, 0, 10), -90, 0, K, "b"),
               Camera((2, 0, 10), -90, 0, K, "c"), Camera((3, 0, 10), -90, 0, K, "a")]
    with pytest.warns(SkippedCameraWarning, match="src: a: a camera of this name came before"):
        camera_file = camera_file_from(cameras, "candidate", None, "src")
    assert camera_file.intrinsics == K
    assert [r.camera.name for r in camera_file.cameras] == ["a", "b", "c"]
    assert {r.role for r in camera_file.cameras} == {"candidate"}
    with pytest.raises(InputError, match="role"):
        camera_file_from(cameras[:1], "planned", None, "src")
    with pytest.raises(InputError, match="src: cameras: no usable camera"):
        camera_file_from([], "initial", None, "src")


# --- UTM ------------------------------------------------------------------------------------

# Published values (the `utm` package's tests), rounded to the metre.
KNOWN_UTM = [
    ((50.77535, 6.08389), (294409, 5628898, 32, True)),      # Aachen
    ((40.71435, -74.00597), (583960, 4507523, 18, True)),    # New York
    ((-41.28646, 174.77624), (313784, 5427057, 60, False)),  # Wellington
    ((-33.92487, 18.42406), (261878, 6243186, 34, False)),   # Cape Town
    ((64.83778, -147.71639), (466013, 7190568, 6, True)),    # Fairbanks
    ((56.79680, -5.00601), (377486, 6296562, 30, True)),     # Ben Nevis
]


@pytest.mark.parametrize("latlon, utm", KNOWN_UTM)
def test_utm_matches_published_coordinates(latlon, utm):
    easting, northing, zone, north = utm
    frame = UtmGridFrame(zone, north, 0.0, 0.0)
    x, y = frame.grid_from_geodetic(*latlon)
    assert (x, y) == pytest.approx((easting, northing), abs=0.5)
    lat, lon = frame.geodetic_from_grid(x, y)
    assert (lat, lon) == pytest.approx(latlon, abs=1e-10)


def test_utm_northing_on_the_central_meridian_is_the_scaled_meridian_arc():
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    for lat_deg in (1.0, 30.0, 47.5, 80.0):
        phi = np.linspace(0.0, math.radians(lat_deg), 20001)
        radius = a * (1 - e2) / (1 - e2 * np.sin(phi) ** 2) ** 1.5
        arc = float(np.sum((radius[1:] + radius[:-1]) / 2 * np.diff(phi)))  # trapezoids
        easting, northing = utm_from_geodetic(lat_deg, 9.0, 9.0)
        assert easting == pytest.approx(500000.0, abs=1e-9)
        assert northing == pytest.approx(0.9996 * arc, abs=1e-4)


def test_utm_round_trips_across_a_zone_in_both_hemispheres():
    rng = np.random.default_rng(5)
    lat, lon = rng.uniform(-80, 84, 500), rng.uniform(-3.5, 3.5, 500)
    for north in (True, False):
        easting, northing = utm_from_geodetic(lat, lon, 0.0, north)
        back_lat, back_lon = geodetic_from_utm(easting, northing, 0.0, north)
        assert np.abs(back_lat - lat).max() < 1e-10
        assert np.abs(back_lon - lon).max() < 1e-10


def test_grid_frame_positions_and_headings_match_a_direct_conversion():
    """Cameras ENU about a reference -> ODM's grid, checked against pymap3d + the projection."""
    reference = GeoOrigin(47.3712, 10.2, 420.0)  # 1.2 deg east of zone 32's central meridian
    reference_lla = (reference.lat_deg, reference.lon_deg, reference.alt_m)
    frame = UtmGridFrame(32, True, 590000.0, 5247000.0)
    cameras = [Camera((300.0, -200.0, 60.0), -35.0, 70.0, K, "a"),
               Camera((-150.0, 400.0, 45.0), -90.0, 0.0, K, "b")]
    centers = np.array([c.position_m for c in cameras])
    rotations = np.array([c.rotation_cam_from_world.T for c in cameras])
    grid_centers, grid_rotations = frame.from_ecef(*ecef_from_enu(centers, rotations, reference))
    for camera, center, rotation in zip(cameras, grid_centers, grid_rotations, strict=True):
        lat, lon, height = pymap3d.enu2geodetic(*camera.position_m, *reference_lla)
        x, y = frame.grid_from_geodetic(lat, lon)
        assert center == pytest.approx([x, y, height], abs=1e-6)

        def in_local_enu(vector_w, camera=camera, here=(lat, lon, height)):
            """A direction in the reference's ENU -> the same in ENU at the camera."""
            tip = pymap3d.enu2geodetic(*(camera.center_w + 10.0 * vector_w), *reference_lla)
            return np.array(pymap3d.geodetic2enu(*tip, *here)) / 10.0

        forward_grid = rotation[:, 2]
        assert forward_grid[2] == pytest.approx(in_local_enu(camera.forward_w)[2], abs=1e-9)
        # The heading: of the view, or at nadir of the image's top (-down).
        nadir = camera.pitch_deg < -89.0
        vector_w = -camera.rotation_cam_from_world[1] if nadir else camera.forward_w
        local = in_local_enu(vector_w)[:2]
        east, north = local / np.linalg.norm(local)  # one metre of it, put on the map
        step_lat, step_lon, _ = pymap3d.enu2geodetic(east, north, 0.0, lat, lon, height)
        x1, y1 = frame.grid_from_geodetic(step_lat, step_lon)
        grid_vector = -rotation[:, 1] if nadir else forward_grid
        got_heading = math.atan2(grid_vector[0], grid_vector[1])
        assert math.remainder(got_heading - math.atan2(x1 - x, y1 - y), 2 * math.pi) == \
            pytest.approx(0.0, abs=1e-7)
    # East of the central meridian true north points west of grid north, by about
    # atan(tan(dlon) sin(lat)): 0.9 degrees here.
    north_azimuth = math.degrees(frame.grid_azimuth_of_north_rad(47.3712, 10.2))
    assert -north_azimuth == pytest.approx(math.degrees(math.atan(
        math.tan(math.radians(1.2)) * math.sin(math.radians(47.3712)))), abs=0.01)


def test_enu_frame_carries_cameras_from_one_origin_to_another_exactly():
    first, second = GeoOrigin(-33.9, 18.4, 10.0), GeoOrigin(-33.901, 18.402, 35.0)
    camera = Camera((120.0, -80.0, 50.0), -50.0, -140.0, K, "c")
    centers, rotations = ecef_from_enu([camera.position_m], [camera.rotation_cam_from_world.T],
                                       first)
    moved_centers, moved_rotations = EnuFrame(second).from_ecef(centers, rotations)
    back_centers, back_rotations = EnuFrame(first).from_ecef(
        *ecef_from_enu(moved_centers, moved_rotations, second))
    assert back_centers[0] == pytest.approx(camera.position_m, abs=1e-6)
    assert back_rotations[0] == pytest.approx(camera.rotation_cam_from_world.T, abs=1e-12)
    expected = pymap3d.geodetic2enu(*pymap3d.enu2geodetic(*camera.position_m, -33.9, 18.4, 10.0),
                                    -33.901, 18.402, 35.0)
    assert moved_centers[0] == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("text, zone, north", [
    ("WGS84 UTM 32N\n590000 5247000\n1.0 2.0 3.0\n", 32, True),
    ("WGS84 UTM 7S\n 400000.5  8800000.25 \n", 7, False),
    ("EPSG:32733\n0 0\n", 33, False),
    ("+proj=utm +zone=18 +datum=WGS84 +units=m +no_defs\n583000 4507000\n", 18, True),
])
def test_odm_georeference_reads_zone_and_offset(tmp_path, text, zone, north):
    path = tmp_path / "coords.txt"
    path.write_text(text)
    frame = read_odm_georeference(path)
    assert (frame.zone, frame.north) == (zone, north)
    offset = [float(v) for v in text.splitlines()[1].split()]
    assert (frame.easting_offset_m, frame.northing_offset_m) == tuple(offset)


@pytest.mark.parametrize("text, field", [
    ("", "file"), ("WGS84 UTM 32N\n", "file"), ("NAD27 State Plane\n0 0\n", "line 1"),
    ("WGS84 UTM 61N\n0 0\n", "line 1.zone"), ("WGS84 UTM 32N\nabc def\n", "line 2"),
    ("WGS84 UTM 32N\n1 nan\n", "line 2"),
])
def test_odm_georeference_refuses_what_it_cannot_place(tmp_path, text, field):
    path = tmp_path / "coords.txt"
    path.write_text(text)
    with pytest.raises(InputError) as caught:
        read_odm_georeference(path)
    assert caught.value.source == str(path)
    assert caught.value.field == field
