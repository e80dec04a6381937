"""One round of the field loop: plan, fly (poses perturbed as a drone flies them), read the
photos' poses back from their XMP, and plan the next views from what was really flown."""

from __future__ import annotations

import numpy as np
from camera_formats import write_dji_photo
from conftest import FAST, run

from nbvplan.io.cameras import (
    CameraFile,
    CameraRecord,
    GeoOrigin,
    read_camera_file,
    write_camera_file,
)
from nbvplan.io.mesh import write_ply
from nbvplan.pose_noise import perturbed_poses
from nbvplan.sim.forest import ForestConfig, generate_forest, initial_nadir_cameras

ORIGIN = GeoOrigin(47.0, 8.0, 500.0)


def test_plan_fly_read_back_and_plan_again(tmp_path):
    forest = generate_forest(ForestConfig(area_size_m=(16.0, 16.0), n_targets=0),
                             np.random.default_rng(2))
    initial = initial_nadir_cameras(forest)
    mesh, cameras = tmp_path / "scene.ply", tmp_path / "cameras.json"
    write_ply(mesh, forest.scene.vertices_m, forest.scene.faces,
              face_labels=forest.scene.face_labels)
    write_camera_file(cameras, CameraFile(initial[0].intrinsics,
                                          tuple(CameraRecord(c, "initial") for c in initial),
                                          ORIGIN))
    first = tmp_path / "first"
    assert run("plan", mesh, "--cameras", cameras, "--views", 3, "--out", first,
               *FAST).exit_code == 0
    planned = [r.camera for r in read_camera_file(first / "plan.json").cameras
               if r.role == "planned"]

    # Fly: each pose off by 2 m and 1.5 degrees (the study's noise model), one photo each.
    flown = perturbed_poses(planned, np.random.default_rng(5).standard_normal((3, 5)), 2.0, 1.5)
    photos = tmp_path / "flight"
    photos.mkdir()
    for i, camera in enumerate(flown):
        write_dji_photo(photos / f"DJI_{i:04d}.JPG", camera.position_m, camera.pitch_deg,
                        camera.yaw_deg, camera.intrinsics.hfov_deg, ORIGIN)

    second = tmp_path / "second"
    result = run("plan", mesh, "--cameras", cameras, "--cameras", photos, "--views", 2,
                 "--out", second, *FAST)
    assert result.exit_code == 0, result.output
    records = read_camera_file(second / "plan.json").cameras
    placed = {r.camera.name: r.camera for r in records if r.role == "initial"}
    # The photos count as placed, where the drone really was (read back through the XMP).
    assert len(placed) == len(initial) + 3
    for i, camera in enumerate(flown):
        photo = placed[f"DJI_{i:04d}.JPG"]  # a photo is named by its file
        np.testing.assert_allclose(photo.position_m, camera.position_m, atol=0.01)
        assert abs(photo.pitch_deg - camera.pitch_deg) < 0.01
    new = [r for r in records if r.role == "planned"]
    assert len(new) == 2
    # The same photo folder twice is one source too many: its names are taken.
    again = run("plan", mesh, "--cameras", cameras, "--cameras", photos, "--cameras", photos,
                "--views", 1, "--out", tmp_path / "third", *FAST)
    assert again.exit_code == 2 and "already" in again.output
