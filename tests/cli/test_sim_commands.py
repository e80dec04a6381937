"""The simulator's commands end to end: forest, render, simulate, demo."""

import json

import numpy as np
import pytest
from conftest import one_line_error
from PIL import Image
from shapely.geometry import Polygon
from typer.testing import CliRunner

from nbvplan.cli import app
from nbvplan.io.cameras import read_camera_file
from nbvplan.io.gis import read_segments
from nbvplan.io.mesh import load_scene
from nbvplan.sim.forest import generate_forest
from nbvplan.sim.forest_config import ForestConfig, island

ISLAND = ("--surround", 0, "--understory", "none")
"""The paper's world, for the tests of the study's machinery (smaller forests, faster)."""


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def forest_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("forest")
    result = run("forest", "--seed", 2, "--targets", 12, "--out", out)
    assert result.exit_code == 0, result.output
    return out


def test_forest_writes_scene_targets_cameras_and_pictures(forest_dir):
    names = sorted(p.name for p in forest_dir.iterdir())
    assert names == ["area.geojson", "cameras.json", "oblique.png", "reconstruction.ply",
                     "scene.ply", "targets.json", "targets.ply", "top.png"]
    scene = load_scene(forest_dir / "scene.ply")
    assert set(np.unique(scene.face_labels)) == {1, 2, 3}  # no target faces in the scene
    # What photogrammetry of the nadir photos recovers: a surface without labels, over the
    # ground and under the canopy's top.
    reconstruction = load_scene(forest_dir / "reconstruction.ply")
    assert reconstruction.face_labels is None
    low, high = scene.bounds_m
    assert reconstruction.bounds_m[0, 2] >= low[2] - 1e-6
    assert reconstruction.bounds_m[1, 2] <= high[2] + 1e-6
    targets = json.loads((forest_dir / "targets.json").read_text())
    assert len(targets["targets"]) == 12 and targets["seed"] == 2
    assert set(np.unique(load_scene(forest_dir / "targets.ply").face_labels)) == {4}
    cams = read_camera_file(forest_dir / "cameras.json")
    assert len(cams.cameras) == 36 and all(c.camera.pitch_deg == -90 for c in cams.cameras)
    top = np.asarray(Image.open(forest_dir / "top.png"))
    assert top.ndim == 3 and top.std() > 10  # a picture, not a flat colour
    # The forest goes on 20 m past the 30 m area; the nadir grid flies over the area only.
    assert targets["area_m"] == [0.0, 0.0, 30.0, 30.0]
    assert targets["extent_m"] == [-20.0, -20.0, 50.0, 50.0]
    ground = scene.vertices_m[np.unique(scene.faces[scene.face_labels == 1])]
    assert (ground[:, :2].min(axis=0) == -20.0).all() and (ground[:, :2].max(axis=0) == 50).all()
    xy = np.array([c.camera.position_m[:2] for c in cams.cameras])
    assert (xy > 0).all() and (xy < 30).all()


def test_forest_writes_its_search_area_where_its_cameras_say_it_lies(forest_dir):
    # area.geojson is the search area through the frame cameras.json records; --segments'
    # reader takes it as a polygon, in map coordinates the corners of [0, 30] x [0, 30].
    frame = read_camera_file(forest_dir / "cameras.json").frame
    assert frame is not None and frame.is_enu
    (segment,) = read_segments(forest_dir / "area.geojson", frame)
    assert segment.name == "search area"
    corners = frame.map_from_local([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0], [30.0, 30.0, 0.0],
                                    [0.0, 30.0, 0.0]])[:, :2]
    expected = Polygon(corners)
    assert segment.polygon.symmetric_difference(expected).area < 0.01   # m2, of 900
    document = json.loads((forest_dir / "area.geojson").read_text())
    assert document["nbvplan"]["area_m"] == [0.0, 0.0, 30.0, 30.0]
    ring = document["features"][0]["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and Polygon(ring).exterior.is_ccw   # RFC 7946

def test_forest_is_deterministic(tmp_path, forest_dir):
    result = run("forest", "--seed", 2, "--targets", 12, "--out", tmp_path)
    assert result.exit_code == 0
    for name in ("scene.ply", "targets.json", "cameras.json", "reconstruction.ply"):
        assert (tmp_path / name).read_bytes() == (forest_dir / name).read_bytes()


def test_forest_island_is_the_library_island_and_holds_the_same_stand(tmp_path, forest_dir):
    out = tmp_path / "island"
    result = run("forest", "--seed", 2, "--targets", 12, *ISLAND, "--out", out)
    assert result.exit_code == 0, result.output
    assert "(0 m of forest around it, understory none)" in " ".join(result.output.split())
    expected = generate_forest(island(ForestConfig(n_targets=12)), np.random.default_rng(2))
    scene = load_scene(out / "scene.ply")
    np.testing.assert_allclose(scene.vertices_m, expected.scene.vertices_m, atol=1e-6)
    np.testing.assert_array_equal(scene.faces, expected.scene.faces)
    assert json.loads((out / "targets.json").read_text())["extent_m"] == [0.0, 0.0, 30.0, 30.0]
    # The targets lie where they lie in the forest that goes on, bar the ground's roughness.
    here = json.loads((out / "targets.json").read_text())["targets"]
    there = json.loads((forest_dir / "targets.json").read_text())["targets"]
    for a, b in zip(here, there, strict=True):
        assert a["centre_m"][:2] == b["centre_m"][:2] and a["heading_deg"] == b["heading_deg"]
        assert a["posture"] == b["posture"]


@pytest.mark.parametrize(("args", "needle"), [
    (["--surround", "-5"], "--surround"),
    (["--surround", "nan"], "--surround"),
    (["--understory", "jungle"], "--understory"),
    (["--origin", "95,0,0"], "--origin"),
])
def test_forest_bad_world_options_write_nothing(tmp_path, args, needle):
    out = tmp_path / "f"
    one_line_error(run("forest", *args, "--out", out), needle)
    assert not out.exists()


def test_render_a_plan(forest_dir, tmp_path):
    plan_dir = tmp_path / "plan"
    result = run("plan", forest_dir / "scene.ply", "--cameras", forest_dir / "cameras.json",
                 "--views", 1, "--population", 6, "--generations", 1, "--exact",
                 "--out", plan_dir)
    assert result.exit_code == 0, result.output
    out = tmp_path / "renders"
    result = run("render", forest_dir / "scene.ply", "--cameras", plan_dir / "plan.json",
                 "--targets", forest_dir / "targets.ply", "--scale", 0.25, "--out", out)
    assert result.exit_code == 0, result.output
    image = Image.open(out / "nbv_01.png")
    assert image.size == (160, 120)
    named = run("render", forest_dir / "scene.ply", "--cameras", plan_dir / "plan.json",
                "--names", "init_00,nope", "--out", out)
    assert named.exit_code == 2 and "nope" in named.output


def test_simulate_writes_results_summary_and_figures(tmp_path):
    out = tmp_path / "study"
    result = run("simulate", "--runs", 2, "--views", 2, "--fitness", "visibility,random",
                 "--population", 6, "--generations", 1, "--jobs", 2, *ISLAND, "--exact",
                 "--out", out)
    assert result.exit_code == 0, result.output
    data = json.loads((out / "results.json").read_text())
    # The island is recorded as every study before the surround and the understory was.
    assert "surround_m" not in data["config"]["forest"]
    assert "shrub_cover" not in data["config"]["forest"]
    assert [r["run"] for r in data["runs"]] == [0, 1]
    # The default plans on the truth and on the reconstruction of the nadir photos.
    assert set(data["runs"][0]["methods"]) == {"visibility", "visibility on reconstruction",
                                               "random"}
    seen = data["runs"][0]["methods"]["visibility"]["targets_seen"]
    assert len(seen) == 3 and seen == sorted(seen)
    summary = (out / "summary.md").read_text()
    assert "| visibility |" in summary and "N = 2" in summary
    # The console shows the summary as written, "[min, max]" included (not read as markup).
    assert "mean [min, max]" in summary and "mean [min, max]" in result.output
    # targets_seen.png at the headline 4 px, targets_seen_1px.png at the paper's one pixel.
    for figure in ("targets_seen.png", "targets_seen_1px.png", "target_pixels.png",
                   "convergence_visibility.png", "alpha.png", "example_scene.png"):
        assert (out / figure).stat().st_size > 5000, figure

    # As if stopped after run 0: --resume runs only run 1 and ends with the same numbers.
    def measured(runs):
        return [{k: v for k, v in r.items() if k != "seconds"} | {"methods": {
            name: {k: v for k, v in m.items() if k != "seconds"}
            for name, m in r["methods"].items()}} for r in runs]

    cut = dict(data, runs=data["runs"][:1], complete=False)
    (out / "results.json").write_text(json.dumps(cut))
    args = ["simulate", "--runs", 2, "--views", 2, "--fitness", "visibility,random",
            "--population", 6, "--generations", 1, "--jobs", 2, *ISLAND, "--exact", "--out", out]
    resumed = run(*args, "--resume")
    assert resumed.exit_code == 0, resumed.output
    again = json.loads((out / "results.json").read_text())
    assert again["complete"] and measured(again["runs"]) == measured(data["runs"])
    assert again["runs"][0]["seconds"] == data["runs"][0]["seconds"]  # run 0 was not redone
    other = run(*args[:-3], "--out", out, "--resume")  # without --exact: another study
    assert other.exit_code == 2 and "other options" in other.output


@pytest.mark.parametrize(("args", "needle"), [
    (["--fitness", "visibility,teleport"], "teleport"),
    (["--runs", "0"], "--runs"),
    (["--scheduler", "tcp://127.0.0.1:9"], "--scheduler"),
    (["--model", "truth,dream"], "--model"),
    (["--model", "reconstruction", "--canopy", "foam"], "--canopy"),
    (["--crowns", "palm"], "--crowns"),
    (["--relief", "500"], "--relief"),
    (["--detect-extent", "4,1"], "--detect-extent"),
    (["--detect-extent", "four"], "--detect-extent"),
    (["--camera", "phantom"], "--camera"),
    (["--surround", "-1"], "--surround"),
    (["--understory", "thick"], "--understory"),
    (["--ceiling", "2999"], "--ceiling"),
    (["--ceiling", "many"], "--ceiling"),
])
def test_simulate_bad_input(tmp_path, args, needle):
    result = run("simulate", "--views", 1, "--runs", 1, "--population", 4, "--generations", 0,
                 "--out", tmp_path / "s", *args)
    assert result.exit_code == 2, result.output
    assert needle in result.output
    assert not (tmp_path / "s" / "results.json").exists()


def test_simulate_flies_the_perimeter_ring_and_heads_at_4_px(tmp_path):
    out = tmp_path / "study"
    result = run("simulate", "--runs", 1, "--views", 2, "--fitness", "perimeter-ring,visibility",
                 "--population", 4, "--generations", 0, *ISLAND, "--out", out)
    assert result.exit_code == 0, result.output
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["detect_extent_px"] == [1, 4] and data["config"]["flyable_only"]
    assert "ceiling_poses" not in data["config"] and "ceiling" not in data["runs"][0]
    ring = data["runs"][0]["methods"]["perimeter-ring"]
    assert [c["name"] for c in ring["cameras"]] == ["ring_01", "ring_02"]
    assert ring["unflyable_views"] == [] and len(ring["targets_detected"]["4"]) == 3
    summary = (out / "summary.md").read_text()
    assert summary.index("with at least 4 pixels") < summary.index("(one pixel: the paper's")
    assert "| perimeter-ring | 0.0 |" in summary      # no view it could not fly


def test_demo_end_to_end(tmp_path):
    # The demo's default world: the forest that goes on, with its understory.
    result = run("demo", "--views", 1, "--out", tmp_path / "demo")
    assert result.exit_code == 0, result.output
    config = json.loads((tmp_path / "demo" / "results.json").read_text())["config"]
    assert config["forest"]["surround_m"] == 20.0 and config["forest"]["shrub_cover"] == 0.25
    summary = (tmp_path / "demo" / "summary.md").read_text()
    for method in ("visibility", "geometry", "random", "nadir", "oblique-grid", "perimeter-ring",
                   "visibility on reconstruction", "ground-visibility on reconstruction"):
        assert f"| {method} |" in summary


def test_simulate_on_the_reconstruction_of_a_conifer_forest(tmp_path):
    out = tmp_path / "study"
    result = run("simulate", "--runs", 1, "--views", 2, "--fitness", "ground-visibility,random",
                 "--model", "truth,reconstruction", "--crowns", "conifer", "--crown-base",
                 "high", "--relief", 2, "--detect-extent", "1,4,25", "--pose-noise", "2,1.5",
                 "--population", 6,
                 "--generations", 1, "--out", out)
    assert result.exit_code == 0, result.output
    summary = (out / "summary.md").read_text()
    assert "| E = 1 | E = 4 | E = 25 |" in summary and "as flown" in summary
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["models"] == ["truth", "reconstruction"]
    assert data["config"]["forest"]["crown_shape_weights"] == [0.0, 1.0, 0.0]
    assert data["config"]["forest"]["terrain_relief_m"] == 2.0
    assert set(data["runs"][0]["methods"]) == {"ground-visibility", "random",
                                               "ground-visibility on reconstruction"}
    assert (out / "convergence_ground-visibility_on_reconstruction.png").is_file()


def test_a_thermal_study_and_forest(tmp_path):
    out = tmp_path / "study"
    result = run("simulate", "--runs", 1, "--views", 1, "--fitness", "visibility",
                 "--camera", "m30t-thermal", "--population", 4, "--generations", 0, *ISLAND,
                 "--out", out)
    assert result.exit_code == 0, result.output
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["camera"] == "m30t-thermal"
    forest = run("forest", "--seed", 1, "--targets", 3, "--camera", "m30t-thermal", *ISLAND,
                 "--out", tmp_path / "f")
    assert forest.exit_code == 0, forest.output
    intrinsics = read_camera_file(tmp_path / "f" / "cameras.json").intrinsics
    assert (intrinsics.width_px, intrinsics.height_px) == (640, 512)


def test_forest_kinds(tmp_path):
    result = run("forest", "--seed", 1, "--targets", 5, "--crowns", "broadleaf",
                 "--crown-base", "low", "--trees-per-ha", 450, "--understory", "light",
                 "--out", tmp_path / "f")
    assert result.exit_code == 0, result.output
    bad = run("forest", "--crown-base", "sky", "--out", tmp_path / "g")
    assert bad.exit_code == 2 and "--crown-base" in bad.output
