"""COLMAP sparse models: a hand-made text model, binary round trips, and malformed models."""

import math
import struct

import pytest
from camera_formats import assert_same_cameras, pose_of, write_colmap_binary, write_colmap_text

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import CameraConversionWarning, SkippedCameraWarning
from nbvplan.io.cameras import GeoOrigin
from nbvplan.io.colmap import find_colmap_model, read_colmap

K = Intrinsics(4000, 3000, 2900.0, 2010.5, 1497.0)
NADIR = Camera((10.0, 20.0, 60.0), -90.0, 0.0, K, "DJI_0001.JPG")
OBLIQUE = Camera((-5.0, 2.0, 35.0), -45.0, 90.0, K, "DJI_0002.JPG")

# A nadir camera with yaw 0 is the world turned half a turn about x: R = diag(1, -1, -1),
# q = (0, 1, 0, 0), t = -R c. Pitch -45, yaw 90: R's rows (right, down, forward) are
# (0, -1, 0), (-a, 0, -a), (a, 0, -a) with a = sqrt(1/2), so t = -R c = (2, 30a, 40a) for
# c = (-5, 2, 35), and q = (cos 67.5, sin 67.5 * (1, -1, 1)/sqrt(3)...) as below. The second
# image has 2D points on its second line, the first an empty one, as COLMAP writes them.
HAND_MADE_CAMERAS = """\
# Camera list with one line of data per camera:
#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]
1 SIMPLE_RADIAL 4000 3000 2900 2010.5 1497 -0.012
"""
HAND_MADE_IMAGES = """\
# Image list with two lines of data per image:
#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME
#   POINTS2D[] as (X, Y, POINT3D_ID)
7 0 1 0 0 -10 20 60 1 flight 1/DJI_0001.JPG

8 0.2705980500730985 0.6532814824381883 -0.6532814824381883 0.2705980500730985 \
2.0 21.213203435596427 28.284271247461902 1 DJI_0002.JPG
1.5 2.5 -1 100.25 7.0 12
"""


def test_hand_made_text_model_gives_the_known_poses(tmp_path):
    (tmp_path / "cameras.txt").write_text(HAND_MADE_CAMERAS)
    (tmp_path / "images.txt").write_text(HAND_MADE_IMAGES)
    with pytest.warns(CameraConversionWarning, match="lens distortion ignored"):
        camera_file = read_colmap(tmp_path, role="candidate")
    nadir, oblique = camera_file.all_cameras()
    assert nadir.name == "flight 1/DJI_0001.JPG"  # names may hold spaces
    assert nadir.position_m == pytest.approx(NADIR.position_m)
    assert (nadir.pitch_deg, nadir.yaw_deg) == pytest.approx((-90.0, 0.0))
    assert -nadir.rotation_cam_from_world[1] == pytest.approx([0.0, 1.0, 0.0])  # image up: N
    assert oblique.forward_w == pytest.approx([math.sqrt(0.5), 0.0, -math.sqrt(0.5)])
    assert oblique.position_m == pytest.approx(OBLIQUE.position_m)
    assert camera_file.intrinsics == Intrinsics(4000, 3000, 2900.0, 2010.5, 1497.0)
    assert {r.role for r in camera_file.cameras} == {"candidate"}
    assert camera_file.origin is None


def test_text_and_binary_models_round_trip_and_binary_is_preferred(tmp_path):
    poses = [pose_of(NADIR), pose_of(OBLIQUE)]
    write_colmap_text(tmp_path / "sparse" / "0", poses)
    write_colmap_binary(tmp_path / "sparse" / "0", poses[:1])
    assert find_colmap_model(tmp_path) == (tmp_path / "sparse" / "0", "bin")
    assert len(read_colmap(tmp_path).cameras) == 1
    (tmp_path / "sparse" / "0" / "images.bin").unlink()
    text = read_colmap(tmp_path / "sparse" / "0" / "cameras.txt")
    assert_same_cameras(text.all_cameras(), [NADIR, OBLIQUE])


def test_origin_is_recorded_for_the_models_frame(tmp_path):
    origin = GeoOrigin(46.5, 7.9, 1200.0)
    camera_file = read_colmap(write_colmap_text(tmp_path, [pose_of(NADIR)]), origin=origin)
    assert camera_file.origin == origin
    assert_same_cameras(camera_file.all_cameras(), [NADIR])


def test_fx_fy_mismatch_uses_the_mean_with_one_warning(tmp_path):
    write_colmap_text(tmp_path, [pose_of(NADIR)])
    (tmp_path / "cameras.txt").write_text("1 OPENCV 4000 3000 2890 2910 2000 1500 "
                                          "0.01 0 0 0\n")
    with pytest.warns(CameraConversionWarning) as caught:
        camera_file = read_colmap(tmp_path)
    messages = [str(w.message) for w in caught]
    assert any("fx != fy" in m and "cameras.txt" in m for m in messages)
    assert any("cameras.txt: 1 camera model: lens distortion ignored" in m for m in messages)
    assert camera_file.intrinsics.focal_px == pytest.approx(2900.0)


def test_images_of_a_fisheye_camera_are_skipped_with_one_warning(tmp_path):
    poses = [pose_of(NADIR), pose_of(OBLIQUE)]
    write_colmap_binary(tmp_path, poses, model="OPENCV_FISHEYE", extra_params=(0.1, 0, 0, 0))
    with pytest.raises(InputError, match="no usable camera"):
        with pytest.warns(SkippedCameraWarning) as caught:
            read_colmap(tmp_path)
    assert sum(w.message.count for w in caught) == 2
    assert all("OPENCV_FISHEYE is not a pinhole" in str(w.message) for w in caught)


def test_an_image_of_an_unknown_camera_is_skipped(tmp_path):
    write_colmap_text(tmp_path, [pose_of(NADIR), pose_of(OBLIQUE)])
    lines = (tmp_path / "images.txt").read_text().splitlines()
    lines[-2] = lines[-2].replace(" 2 DJI_0002.JPG", " 9 DJI_0002.JPG")
    (tmp_path / "images.txt").write_text("\n".join(lines) + "\n")
    with pytest.warns(SkippedCameraWarning, match="image 2: unknown camera id 9; skipped"):
        camera_file = read_colmap(tmp_path)
    assert [c.name for c in camera_file.all_cameras()] == ["DJI_0001.JPG"]


@pytest.mark.parametrize("cameras, images, field", [
    ("1 PINHOLE 4000 3000 2900 2900 2000\n", "", "line 1.PARAMS"),
    ("1 PINHOLE 4000 3000 2900 x 2000 1500\n", "", "line 1.PARAMS"),
    ("1 WEIRD 4000 3000 1\n", "", "line 1.MODEL"),
    ("1 PINHOLE 4000\n", "", "line 1"),
    ("1 SIMPLE_PINHOLE 4000 3000 2900 2000 1500\n", "1 1 0 0 0 0 0 0 1\n", "line 1"),
    ("1 SIMPLE_PINHOLE 4000 3000 2900 2000 1500\n", "1 1 0 0 0 0 nan 0 1 a.jpg\n", "line 1"),
])
def test_malformed_text_models_name_the_file_and_line(tmp_path, cameras, images, field):
    (tmp_path / "cameras.txt").write_text(cameras)
    (tmp_path / "images.txt").write_text(images)
    with pytest.raises(InputError) as caught:
        read_colmap(tmp_path)
    assert caught.value.field == field
    assert caught.value.source.endswith(".txt")


def test_truncated_or_padded_binary_models_are_refused(tmp_path):
    write_colmap_binary(tmp_path, [pose_of(NADIR), pose_of(OBLIQUE)])
    images = tmp_path / "images.bin"
    data = images.read_bytes()
    images.write_bytes(data[:-30])
    with pytest.raises(InputError, match="images.bin: bytes: (file ends early|.* cannot fit)"):
        read_colmap(tmp_path)
    images.write_bytes(data + b"\x00" * 3)
    with pytest.raises(InputError, match="bytes left over"):
        read_colmap(tmp_path)
    images.write_bytes(struct.pack("<Q", 10**12) + data[8:])
    with pytest.raises(InputError, match="cannot fit in the file"):
        read_colmap(tmp_path)
    images.write_bytes(data)
    cameras = tmp_path / "cameras.bin"
    cameras.write_bytes(struct.pack("<QiiQQ3d", 1, 1, 42, 4000, 3000, 2900.0, 2000.0, 1500.0))
    with pytest.raises(InputError, match="cameras.bin: camera 1: unknown model id 42"):
        read_colmap(tmp_path)


def test_a_folder_without_a_model_is_refused(tmp_path):
    (tmp_path / "cameras.txt").write_text("")
    assert find_colmap_model(tmp_path) is None
    with pytest.raises(InputError, match="no COLMAP model"):
        read_colmap(tmp_path)
