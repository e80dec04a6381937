"""NeRF / nerfstudio transforms.json: the OpenGL axes, where intrinsics come from, bad frames."""

import json
import math

import numpy as np
import pytest
from camera_formats import assert_same_cameras, pose_of, write_nerf
from PIL import Image

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import CameraConversionWarning, SkippedCameraWarning
from nbvplan.io.cameras import GeoOrigin
from nbvplan.io.nerf import read_nerf

K = Intrinsics(800, 600, 700.0, 401.0, 299.5)


def write(path, document):
    path.write_text(json.dumps(document))
    return path


def test_identity_camera_to_world_looks_down_with_image_up_north(tmp_path):
    """OpenGL camera axes: the identity looks along world -z with its y (image up) on +y."""
    path = write(tmp_path / "transforms.json", {
        "fl_x": 700.0, "fl_y": 700.0, "cx": 401.0, "cy": 299.5, "w": 800, "h": 600,
        "frames": [{"file_path": "images/frame_00001.png",
                    "transform_matrix": np.eye(4).tolist()}]})
    (camera,) = read_nerf(path).all_cameras()
    assert camera.name == "frame_00001.png"
    assert (camera.pitch_deg, camera.yaw_deg) == pytest.approx((-90.0, 0.0))
    assert -camera.rotation_cam_from_world[1] == pytest.approx([0, 1, 0])
    assert camera.intrinsics == K


def test_per_frame_intrinsics_override_the_files(tmp_path):
    cameras = [Camera((1.0, 2.0, 30.0), -45.0, 90.0, K, "a.png"),
               Camera((0.0, -5.0, 20.0), -70.0, -20.0, Intrinsics(400, 300, 350.0), "b.png")]
    path = write_nerf(tmp_path / "transforms.json", [pose_of(c) for c in cameras],
                      per_frame_intrinsics=True)
    document = json.loads(path.read_text())
    document.update(fl_x=1.0, w=10, h=10)  # top-level values the frames override
    write(path, document)
    origin = GeoOrigin(10.0, 20.0, 30.0)
    camera_file = read_nerf(tmp_path, origin=origin)
    assert_same_cameras(camera_file.all_cameras(), cameras)
    assert camera_file.origin == origin
    assert camera_file.all_cameras()[0].forward_w == pytest.approx(
        [math.sqrt(0.5), 0, -math.sqrt(0.5)])


def test_image_size_is_read_from_the_image_when_the_file_has_none(tmp_path):
    (tmp_path / "train").mkdir()
    Image.new("RGB", (80, 60)).save(tmp_path / "train" / "r_0.png")
    path = write(tmp_path / "transforms_train.json", {
        "camera_angle_x": 2 * math.atan(40 / 70),
        "frames": [{"file_path": "./train/r_0", "transform_matrix": np.eye(4).tolist()}]})
    (camera,) = read_nerf(path).all_cameras()
    assert camera.intrinsics == Intrinsics(80, 60, 70.0)


def test_frames_without_intrinsics_use_the_given_ones_or_are_skipped(tmp_path):
    path = write(tmp_path / "transforms.json", {"frames": [
        {"file_path": "missing.png", "transform_matrix": np.eye(4).tolist()}]})
    assert read_nerf(path, intrinsics=K).all_cameras()[0].intrinsics == K
    with pytest.raises(InputError, match="no usable camera"):
        with pytest.warns(SkippedCameraWarning, match=r"frames\[0\].intrinsics: no image size"):
            read_nerf(path)


def test_scaled_or_broken_frames_are_skipped_and_distortion_noted(tmp_path):
    scaled = np.eye(4)
    scaled[:3, :3] *= 2.0
    path = write(tmp_path / "transforms.json", {
        "fl_x": 700.0, "w": 800, "h": 600, "k1": 0.02, "frames": [
            {"file_path": "ok.png", "transform_matrix": np.eye(4).tolist()},
            {"file_path": "scaled.png", "transform_matrix": scaled.tolist()},
            {"file_path": "short.png", "transform_matrix": [[1, 0], [0, 1]]},
            {"file_path": "text.png", "transform_matrix": "identity"},
            "not a frame"]})
    with pytest.warns(UserWarning) as caught:
        camera_file = read_nerf(path)
    assert [c.name for c in camera_file.all_cameras()] == ["ok.png"]
    skipped = [str(w.message) for w in caught if w.category is SkippedCameraWarning]
    assert len(skipped) == 4
    assert r"frames[1].rotation: is not a rotation" in skipped[0]
    assert any(w.category is CameraConversionWarning and "1 frame: lens distortion" in
               str(w.message) for w in caught)


@pytest.mark.parametrize("document, field", [
    ({"camera_model": "OPENCV_FISHEYE", "frames": [{}]}, "camera_model"),
    ({"frames": []}, "frames"), ([1, 2], "top level"),
])
def test_files_that_cannot_be_cameras_are_refused(tmp_path, document, field):
    path = write(tmp_path / "transforms.json", document)
    with pytest.raises(InputError) as caught:
        read_nerf(path)
    assert (caught.value.source, caught.value.field) == (str(path), field)


def test_a_folder_without_transforms_is_refused(tmp_path):
    with pytest.raises(InputError, match="no transforms.json"):
        read_nerf(tmp_path)
