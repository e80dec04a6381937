"""The paper's real-world mode end to end: geotagged photos around a forest, and ``select``
ranks the oblique photos that look under the crowns above nadir photos the grid already took."""

import csv
import math

import numpy as np
from camera_formats import dji_attributes, dji_xmp, write_dji_jpeg, write_dji_photo
from conftest import run

from nbvplan.io.cameras import CameraFile, CameraRecord, GeoOrigin, write_camera_file
from nbvplan.io.mesh import load_scene, write_ply
from nbvplan.sim import ForestConfig, default_intrinsics, generate_forest, initial_nadir_cameras

ORIGIN = GeoOrigin(47.0, 8.0, 500.0)
PHOTO_SIZE = (64, 48)


def write_photo(path, position_m, pitch_deg, yaw_deg, hfov_deg):
    write_dji_photo(path, position_m, pitch_deg, yaw_deg, hfov_deg, ORIGIN, PHOTO_SIZE)


def test_select_prefers_oblique_photos_to_redundant_nadir_ones(tmp_path):
    forest = generate_forest(ForestConfig(n_targets=0), np.random.default_rng(4))
    intrinsics = default_intrinsics()
    initial = initial_nadir_cameras(forest, intrinsics)
    mesh = tmp_path / "scene.ply"
    write_ply(mesh, forest.scene.vertices_m, forest.scene.faces,
              face_labels=forest.scene.face_labels)
    cameras = tmp_path / "cameras.json"
    write_camera_file(cameras, CameraFile(intrinsics, tuple(CameraRecord(c, "initial")
                                                            for c in initial), ORIGIN))
    photos = tmp_path / "photos"
    photos.mkdir()
    for i, camera in enumerate(initial[::6]):  # the grid's own nadir photos, taken again
        write_photo(photos / f"DJI_{i:04d}.JPG", camera.position_m, -90.0, 0.0,
                    intrinsics.hfov_deg)
    x0, y0, x1, y1 = forest.area_m
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    top = float(forest.scene.bounds_m[1, 2])
    for i, bearing in enumerate(range(0, 360, 60)):  # oblique photos from around the area
        direction = np.array([math.sin(math.radians(bearing)), math.cos(math.radians(bearing))])
        position = (*(centre - 28.0 * direction), top + 8.0)
        write_photo(photos / f"DJI_{100 + i:04d}.JPG", position, -35.0, bearing,
                    intrinsics.hfov_deg)

    out = tmp_path / "selection"
    result = run("select", mesh, "--cameras", cameras, "--candidates", photos, "--views", 6,
                 "--out", out)
    assert result.exit_code == 0, result.output
    with open(out / "ranking.csv", newline="") as handle:
        ranking = list(csv.DictReader(handle))
    assert [int(row["rank"]) for row in ranking] == [1, 2, 3, 4, 5, 6]
    oblique = [row["photo"] for row in ranking if int(row["photo"][4:8]) >= 100]
    assert len(oblique) == 6, ranking  # every oblique photo before any nadir one
    newly = [int(row["n_newly_seen"]) for row in ranking]
    assert min(newly) > 0
    # Coverage before and after, as coloured meshes and the side-by-side picture.
    before = load_scene(out / "coverage_initial.ply")
    assert before.n_faces == forest.scene.n_faces
    assert (out / "coverage.png").stat().st_size > 20_000
    assert "with the selected photos" in result.output


def test_photos_next_to_an_opendronemap_mesh_land_in_its_utm_grid_frame(tmp_path):
    from conftest import grid_plane

    from nbvplan.io.cameras import read_camera_file
    from nbvplan.io.frames import MeshFrame

    frame = MeshFrame.projected("EPSG:32632", (424000.0, 5207000.0))
    (tmp_path / "odm_georeferencing").mkdir()
    (tmp_path / "odm_georeferencing" / "coords.txt").write_text("WGS84 UTM 32N\n424000 5207000\n")
    photos = tmp_path / "images"
    photos.mkdir()
    spots = [(47.0, 8.0), (47.0002, 8.0003)]
    for i, (lat, lon) in enumerate(spots):
        xmp = dji_xmp(dji_attributes(lat, lon, 530.0, -90.0, 0.0, CalibratedFocalLength="45.7",
                                     CalibratedOpticalCenterX="32",
                                     CalibratedOpticalCenterY="24"))
        write_dji_jpeg(photos / f"DJI_{i:04d}.JPG", xmp, size=PHOTO_SIZE)
    import pyproj

    lat, lon = np.transpose(spots)
    easting, northing = pyproj.Transformer.from_crs(
        "EPSG:4326", "EPSG:32632", always_xy=True).transform(lon, lat)
    positions = np.column_stack([easting - 424000.0, northing - 5207000.0, [530.0, 530.0]])
    headings = -np.asarray(pyproj.Proj("EPSG:32632").get_factors(lon, lat).meridian_convergence)
    centre = positions[:, :2].mean(axis=0)
    (tmp_path / "odm_texturing").mkdir()
    mesh = tmp_path / "odm_texturing" / "odm_textured_model_geo.ply"
    vertices, faces = grid_plane(*(centre - 40), *(centre + 40), 4.0, z=500.0)
    write_ply(mesh, vertices, faces)

    out = tmp_path / "plan"
    result = run("plan", mesh, "--cameras", photos, "--views", 1, "--population", 6,
                 "--generations", 1, "--out", out)
    assert result.exit_code == 0, result.output
    plan = read_camera_file(out / "plan.json")
    assert plan.frame == frame  # recorded, so that export finds it
    initial = [r.camera for r in plan.cameras if r.role == "initial"]
    np.testing.assert_allclose([c.position_m for c in initial], positions, atol=1e-6)
    np.testing.assert_allclose([c.yaw_deg for c in initial], headings, atol=1e-7)
    assert abs(headings[0]) > 0.3  # grid north is not true north here: the turn was applied
