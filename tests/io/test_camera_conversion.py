"""What the camera readers share: rotations, roll, the camera file; and every format agreeing
on the same cameras (the frames themselves: test_frames.py)."""

import math
import warnings

import numpy as np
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
    SkippedCameraWarning,
    camera_file_from,
    nearest_rotation,
    roll_free_camera,
    rotation_from_axis_angle,
    rotation_from_quaternion,
)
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
