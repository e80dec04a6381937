"""Telling a camera source's format from its path, and reading any of them the same way."""

import json

import pytest
from camera_formats import (
    assert_same_cameras,
    dji_attributes,
    dji_xmp,
    opensfm_reconstruction,
    pose_of,
    write_colmap_binary,
    write_colmap_text,
    write_dji_jpeg,
    write_metashape,
    write_nerf,
    write_opensfm,
)

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_sources import CAMERA_FORMATS, detect_camera_format, read_cameras
from nbvplan.io.cameras import CameraFile, CameraRecord, GeoOrigin, write_camera_file

K = Intrinsics(64, 48, 50.0)
CAMERAS = [Camera((1.0, 2.0, 30.0), -90.0, 0.0, K, "IMG_1.JPG"),
           Camera((8.0, -2.0, 25.0), -45.0, 90.0, K, "IMG_2.JPG")]
POSES = [pose_of(c) for c in CAMERAS]


@pytest.fixture
def sources(tmp_path):
    """One source of each format (and the forms of path each is known by) -> format."""
    paths = {}
    photos = tmp_path / "flight"
    photos.mkdir()
    values = dji_attributes(47.0, 8.0, 500.0, -90.0, 0.0, CalibratedFocalLength="50")
    write_dji_jpeg(photos / "DJI_0001.JPG", dji_xmp(values))
    paths[photos] = paths[photos / "DJI_0001.JPG"] = "dji"
    model = write_colmap_text(tmp_path / "colmap" / "sparse" / "0", POSES)
    paths[tmp_path / "colmap"] = paths[model] = paths[model / "images.txt"] = "colmap"
    paths[write_colmap_binary(tmp_path / "colmap_bin", POSES)] = "colmap"
    odm = tmp_path / "odm"
    recon = write_opensfm(odm / "opensfm" / "reconstruction.json", POSES, (47.0, 8.0, 500.0))
    paths[odm] = paths[odm / "opensfm"] = paths[recon] = "opensfm"
    other = tmp_path / "model.json"
    other.write_text(json.dumps([opensfm_reconstruction(POSES, None)]))
    paths[other] = "opensfm"
    nerf = tmp_path / "nerf"
    nerf.mkdir()
    paths[nerf] = paths[write_nerf(nerf / "transforms.json", POSES)] = "nerf"
    renamed = tmp_path / "poses.json"
    renamed.write_text((nerf / "transforms.json").read_text())
    paths[renamed] = "nerf"
    paths[write_metashape(tmp_path / "cameras.xml", POSES)] = "metashape"
    ours = tmp_path / "cams.json"
    write_camera_file(ours, CameraFile(K, tuple(CameraRecord(c, "initial") for c in CAMERAS)))
    paths[ours] = "nbvplan"
    pose_csv = tmp_path / "poses.csv"
    write_camera_file(pose_csv, CameraFile(K, tuple(CameraRecord(c, "initial")
                                                    for c in CAMERAS)))
    paths[pose_csv] = "nbvplan"
    return paths


def test_every_format_is_told_from_its_path(sources):
    assert set(sources.values()) == set(CAMERA_FORMATS)
    for path, kind in sources.items():
        assert detect_camera_format(path) == kind, path


def test_every_source_reads_to_the_same_cameras(sources):
    for path, kind in sources.items():
        camera_file = read_cameras(path, intrinsics=K, role="candidate")
        if kind == "dji":
            (camera,) = camera_file.all_cameras()
            assert (camera.name, camera.pitch_deg) == ("DJI_0001.JPG", -90.0)
            continue
        assert_same_cameras(camera_file.all_cameras(), CAMERAS)
        if kind != "nbvplan" or path.suffix == ".csv":
            assert {r.role for r in camera_file.cameras} == {"candidate"}, path


def test_a_given_origin_is_recorded_or_must_match_our_own_file(sources, tmp_path):
    origin = GeoOrigin(46.0, 7.0, 300.0)
    assert read_cameras(tmp_path / "colmap", origin=origin).origin == origin
    assert read_cameras(tmp_path / "cams.json", origin=origin).origin == origin
    placed = CameraFile(K, (CameraRecord(CAMERAS[0], "initial"),), GeoOrigin(1.0, 2.0, 3.0))
    write_camera_file(tmp_path / "placed.json", placed)
    assert read_cameras(tmp_path / "placed.json", origin=placed.origin) == placed
    with pytest.raises(InputError, match="placed.json: frame: the file's frame"):
        read_cameras(tmp_path / "placed.json", origin=origin)


def test_a_pose_csv_needs_a_camera_model(sources, tmp_path):
    with pytest.raises(InputError, match="poses.csv: intrinsics"):
        read_cameras(tmp_path / "poses.csv")


def test_unknown_or_missing_sources_name_the_path(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(InputError, match="notes.txt: format: unknown camera source"):
        detect_camera_format(tmp_path / "notes.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="empty: format: no cameras found in the folder"):
        read_cameras(tmp_path / "empty")
    with pytest.raises(InputError, match="nowhere: file: does not exist"):
        read_cameras(tmp_path / "nowhere")
    (tmp_path / "cameras.txt").write_text("")  # a COLMAP name, but no model beside it
    with pytest.raises(InputError, match="cameras.txt: format: unknown camera source"):
        detect_camera_format(tmp_path / "cameras.txt")
