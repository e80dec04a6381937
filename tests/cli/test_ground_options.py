"""--ground and --canopy through plan, select and coverage: planning on a photogrammetry-like
reconstruction, and every bad ground input refused with one line."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from affine import Affine
from conftest import FAST, one_line_error, run

from nbvplan.ground import GroundModel
from nbvplan.io.cameras import CameraFile, CameraRecord, read_camera_file, write_camera_file
from nbvplan.io.mesh import load_scene, write_ply
from nbvplan.io.terrain import write_ground_raster
from nbvplan.scene import FaceLabel
from nbvplan.sim.forest import ForestConfig, generate_forest, initial_nadir_cameras
from nbvplan.sim.reconstruction import reconstruct


@pytest.fixture(scope="module")
def reconstructed(tmp_path_factory):
    """A small forest's reconstruction from its nadir grid, as files."""
    folder = tmp_path_factory.mktemp("rec")
    forest = generate_forest(ForestConfig(area_size_m=(16.0, 16.0), n_targets=0),
                             np.random.default_rng(4))
    initial = initial_nadir_cameras(forest)
    rec = reconstruct(forest.scene, initial)
    mesh, cams = folder / "reconstruction.ply", folder / "cams.json"
    write_ply(mesh, rec.vertices_m, rec.faces)
    write_camera_file(cams, CameraFile(intrinsics=initial[0].intrinsics,
                                       cameras=tuple(CameraRecord(c, "initial")
                                                     for c in initial)))
    return mesh, cams, forest


def test_plan_on_the_reconstruction_with_the_ground_model(reconstructed, tmp_path):
    mesh, cams, _ = reconstructed
    out = tmp_path / "plan"
    result = run("plan", mesh, "--cameras", cams, "--ground", "auto", "--canopy", "slab",
                 "--roi", "ground", "--views", 2, "--out", out, *FAST)
    assert result.exit_code == 0, result.output
    planned = [r for r in read_camera_file(out / "plan.json").cameras if r.role == "planned"]
    assert len(planned) == 2 and all(r.extra["n_newly_seen"] > 0 for r in planned)
    # The fitness counted the ground model's vertices, which the reconstruction lacks.
    assert "ROI vertices" in result.output


def test_coverage_with_the_ground_model_counts_the_ground(reconstructed, tmp_path):
    mesh, cams, _ = reconstructed
    out = tmp_path / "coverage.ply"
    result = run("coverage", mesh, "--cameras", cams, "--ground", "auto", "--out", out)
    assert result.exit_code == 0, result.output
    covered = load_scene(out)
    assert (covered.face_labels == FaceLabel.GROUND).any()
    assert covered.n_vertices > load_scene(mesh).n_vertices


def test_ground_from_a_dtm_geotiff_in_the_mesh_frame(reconstructed, tmp_path):
    mesh, cams, forest = reconstructed
    xs = np.arange(-2.0, 18.0, 0.5)
    heights = np.full((len(xs), len(xs)), float(forest.terrain.height_m(np.zeros((1, 2)))[0]))
    dtm = tmp_path / "dtm.tif"
    write_ground_raster(dtm, GroundModel((-2.0, -2.0), 0.5, heights), crs=None)
    out = tmp_path / "plan"
    result = run("plan", mesh, "--cameras", cams, "--ground", dtm, "--roi", "ground",
                 "--views", 1, "--out", out, *FAST)
    assert result.exit_code == 0, result.output


def test_bad_ground_inputs_exit_2_with_one_line(reconstructed, tmp_path):
    mesh, cams, _ = reconstructed
    out = tmp_path / "out"
    one_line_error(run("plan", mesh, "--cameras", cams, "--ground", tmp_path / "missing.tif",
                       "--out", out), "missing.tif", "--ground", "no such file")
    one_line_error(run("plan", mesh, "--cameras", cams, "--canopy", "slab", "--out", out),
                   "--canopy", "ground")
    broken = tmp_path / "broken.tif"
    broken.write_bytes(b"")
    one_line_error(run("plan", mesh, "--cameras", cams, "--ground", broken, "--out", out),
                   "broken.tif")
    nan_dtm = tmp_path / "nan.tif"
    with rasterio.open(nan_dtm, "w", driver="GTiff", width=4, height=4, count=1,
                       dtype="float64", transform=Affine(4.0, 0.0, 0.0, 0.0, -4.0, 16.0)) as dst:
        dst.write(np.full((1, 4, 4), np.nan))
    one_line_error(run("plan", mesh, "--cameras", cams, "--ground", nan_dtm, "--out", out),
                   "nan.tif", "heights")
    # A DTM far away from the mesh: it lies nowhere under it.
    far = tmp_path / "far.tif"
    write_ground_raster(far, GroundModel((5000.0, 5000.0), 1.0, np.zeros((4, 4))), crs=None)
    one_line_error(run("plan", mesh, "--cameras", cams, "--ground", far, "--out", out),
                   "far.tif", "nowhere under the mesh")
    assert not out.exists() or not any(out.iterdir())


def test_a_dtm_without_a_crs_beside_an_odm_mesh_is_refused(reconstructed, tmp_path):
    _, cams, _ = reconstructed
    project = tmp_path / "odm"
    (project / "odm_georeferencing").mkdir(parents=True)
    (project / "odm_texturing").mkdir()
    (project / "odm_georeferencing" / "coords.txt").write_text("WGS84 UTM 32N\n464000 5247000\n")
    mesh = project / "odm_texturing" / "odm_textured_model_geo.ply"
    mesh.write_bytes(reconstructed[0].read_bytes())
    dtm = tmp_path / "local.tif"
    write_ground_raster(dtm, GroundModel((0.0, 0.0), 1.0, np.zeros((16, 16))), crs=None)
    one_line_error(run("plan", mesh, "--cameras", cams, "--ground", dtm,
                       "--out", tmp_path / "out"), "local.tif", "crs")
