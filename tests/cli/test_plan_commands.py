"""The command line end to end on a tiny mesh, and every bad input it must refuse."""

import json

import numpy as np
import pytest
import trimesh
from conftest import FAST, K, run, toy_forest

from nbvplan.camera import Camera
from nbvplan.io.cameras import CameraFile, CameraRecord, read_camera_file, write_camera_file


def test_plan_end_to_end_and_replan_from_its_output(inputs, tmp_path):
    mesh, cams = inputs
    out = tmp_path / "out"
    result = run("plan", mesh, "--cameras", cams, "--views", 3, "--out", out, *FAST)
    assert result.exit_code == 0, result.output
    assert "nbv_03" in result.output
    plan = read_camera_file(out / "plan.json")
    roles = [r.role for r in plan.cameras]
    assert roles == ["initial"] * 4 + ["planned"] * 3
    assert [r.step for r in plan.cameras[4:]] == [1, 2, 3]
    assert all(r.extra["n_seen"] > 0 for r in plan.cameras[4:])
    assert len(plan.cameras[4].extra["history"]) == 4
    assert (out / "convergence.png").stat().st_size > 1000
    again = run("plan", mesh, "--cameras", out / "plan.json", "--views", 2, "--out",
                tmp_path / "more", *FAST)
    assert again.exit_code == 0, again.output
    more = read_camera_file(tmp_path / "more" / "plan.json")
    assert [r.step for r in more.cameras if r.role == "planned"] == [1, 2, 3, 4, 5]
    assert more.cameras[:7] == plan.cameras


def test_plan_is_reproducible_with_a_seed(inputs, tmp_path):
    mesh, cams = inputs
    texts = []
    for name, seed, threads in (("a", 3, 1), ("b", 3, 2), ("c", 4, 2)):
        result = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", tmp_path / name,
                     "--seed", seed, "--threads", threads, "--fitness", "geometry", *FAST)
        assert result.exit_code == 0, result.output
        texts.append((tmp_path / name / "plan.json").read_text())
    assert texts[0] == texts[1] != texts[2]


def test_plan_respects_bounds_options(inputs, tmp_path):
    mesh, cams = inputs
    result = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", tmp_path / "o",
                 "--area", "2,3,8,9", "--z-range", "10,12", "--pitch-range", "-60,-40",
                 "--roi", "ground", *FAST)
    assert result.exit_code == 0, result.output
    for record in read_camera_file(tmp_path / "o" / "plan.json").cameras[4:]:
        x, y, z = record.camera.position_m
        assert 2 <= x <= 8 and 3 <= y <= 9 and 10 <= z <= 12
        assert -60 <= record.camera.pitch_deg <= -40


def test_select_writes_plan_and_ranking(inputs, tmp_path):
    mesh, cams = inputs
    candidates = tmp_path / "cands.json"
    records = [CameraRecord(Camera((x, 10, 9), -40, yaw, K, name=f"photo_{i}.jpg"), "candidate")
               for i, (x, yaw) in enumerate([(-2, 90), (22, 270), (10, 0)])]
    write_camera_file(candidates, CameraFile(intrinsics=K, cameras=tuple(records)))
    result = run("select", mesh, "--cameras", cams, "--candidates", candidates, "--views", 2,
                 "--out", tmp_path / "sel")
    assert result.exit_code == 0, result.output
    ranking = (tmp_path / "sel" / "ranking.csv").read_text().splitlines()
    assert ranking[0] == "rank,photo,fitness,n_seen,n_newly_seen"
    assert len(ranking) == 3 and ranking[1].startswith("1,photo_")
    plan = read_camera_file(tmp_path / "sel" / "plan.json")
    assert [r.role for r in plan.cameras].count("planned") == 2


def test_coverage_writes_counts_and_colours(inputs, tmp_path):
    mesh, cams = inputs
    out = tmp_path / "coverage.ply"
    result = run("coverage", mesh, "--cameras", cams, "--out", out)
    assert result.exit_code == 0, result.output
    assert "seen by 0" in result.output
    loaded = trimesh.load(out, process=False)
    colours = np.asarray(loaded.visual.vertex_colors)
    assert colours.shape == (toy_forest().n_vertices, 4)
    counts = loaded.metadata["_ply_raw"]["vertex"]["data"]["camera_count"]
    assert counts.max() == 4 and counts.min() == 0


def _bad_camera_file(tmp_path, mutate):
    data = {"intrinsics": {"width_px": 160, "height_px": 120, "hfov_deg": 70},
            "cameras": [{"name": "a", "position_m": [5, 5, 15], "pitch_deg": -90,
                         "yaw_deg": 0, "role": "initial"}]}
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data).replace('"NAN"', "NaN"))
    return path


BAD_CAMERAS = {
    "pitch 400": (lambda d: d["cameras"][0].update(pitch_deg=400), "pitch_deg"),
    "NaN position": (lambda d: d["cameras"][0].update(position_m=[5, "NAN", 15]), "position_m"),
    "missing yaw": (lambda d: d["cameras"][0].pop("yaw_deg"), "yaw_deg"),
    "zero fov": (lambda d: d["intrinsics"].update(hfov_deg=0), "hfov_deg"),
}


@pytest.mark.parametrize("case", sorted(BAD_CAMERAS))
def test_bad_camera_files_exit_2_with_one_line(inputs, tmp_path, case):
    mesh, _ = inputs
    mutate, field = BAD_CAMERAS[case]
    bad = _bad_camera_file(tmp_path, mutate)
    result = run("plan", mesh, "--cameras", bad, "--out", tmp_path / "out", *FAST)
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "bad.json" in lines[0] and field in lines[0]
    assert "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("args", "needle"), [
    (["--views", "0"], "--views"),
    (["--area", "1,2,3"], "--area"),
    (["--area", "5,0,1,1"], "--area"),
    (["--z-range", "nan,3"], "--z-range"),
    (["--pitch-range", "-100,0"], "pitch-range"),
    (["--population", "1"], "--population"),
    (["--search-vertices", "-1"], "--search-vertices"),
    (["--table-grid", "1"], "--table-grid"),
    (["--clearance", "-2"], "--floor-clearance"),
    (["--floor-clearance", "-2"], "--floor-clearance"),
    (["--unknown-clearance", "-1"], "--unknown-clearance"),
    (["--column-clearance", "nan"], "--column-clearance"),
    (["--column-clearance", "200"], "--column-clearance"),
    (["--robust", "-1,1"], "--robust"),
    (["--robust", "nan,1"], "--robust"),
    (["--robust", "2"], "--robust"),
    (["--robust", "1,2,3"], "--robust"),
    (["--robust", "2,1.5", "--robust-copies", "0"], "--robust-copies"),
])
def test_bad_options_exit_2(inputs, tmp_path, args, needle):
    mesh, cams = inputs
    result = run("plan", mesh, "--cameras", cams, "--out", tmp_path / "out", *args)
    assert result.exit_code == 2, result.output
    assert needle in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "out" / "plan.json").exists()


def test_bad_mesh_and_unwritable_out_exit_2(inputs, tmp_path):
    mesh, cams = inputs
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"\x00\xff" * 100)
    for args, needle in (([tmp_path / "missing.ply"], "missing.ply"), ([garbage], "garbage.ply")):
        result = run("plan", *args, "--cameras", cams, "--out", tmp_path / "o")
        assert result.exit_code == 2 and needle in result.output
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    result = run("plan", mesh, "--cameras", cams, "--out", blocker / "sub", *FAST)
    assert result.exit_code == 2 and "--out" in result.output
    result = run("coverage", mesh, "--cameras", cams, "--out", tmp_path / "cov.txt")
    assert result.exit_code == 2 and "--out" in result.output


def test_existing_outputs_survive_a_failed_run(inputs, tmp_path):
    mesh, cams = inputs
    out = tmp_path / "out"
    assert run("plan", mesh, "--cameras", cams, "--views", 1, "--out", out, *FAST).exit_code == 0
    before = (out / "plan.json").read_bytes()
    bad = _bad_camera_file(tmp_path, BAD_CAMERAS["pitch 400"][0])
    assert run("plan", mesh, "--cameras", bad, "--views", 1, "--out", out).exit_code == 2
    assert (out / "plan.json").read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.json", "convergence.png",
                                                     "plan.json"]


def test_pose_csv_needs_and_takes_a_camera_model(inputs, tmp_path):
    mesh, _ = inputs
    csv_path = tmp_path / "poses.csv"
    csv_path.write_text("name,x,y,z,pitch_deg,yaw_deg\na,5,5,15,-90,0\nb,15,15,15,-90,0\n")
    out = tmp_path / "cov.ply"
    missing = run("coverage", mesh, "--cameras", csv_path, "--out", out)
    assert missing.exit_code == 2 and "intrinsics" in missing.output
    bad = run("coverage", mesh, "--cameras", csv_path, "--out", out, "--camera-model", "160,120")
    assert bad.exit_code == 2 and "--camera-model" in bad.output
    ok = run("coverage", mesh, "--cameras", csv_path, "--out", out,
             "--camera-model", "160,120,70")
    assert ok.exit_code == 0, ok.output


def test_new_views_never_reuse_a_camera_name(inputs, tmp_path):
    mesh, _ = inputs
    cams = tmp_path / "flown.json"
    # The team flew a plan and relabelled its views as initial, keeping their names.
    records = [CameraRecord(Camera((x, 10.0, 15.0), -90, 0, K, name=f"nbv_0{i + 1}"), "initial")
               for i, x in enumerate((5.0, 15.0))]
    write_camera_file(cams, CameraFile(intrinsics=K, cameras=tuple(records)))
    result = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", tmp_path / "o", *FAST)
    assert result.exit_code == 0, result.output
    names = [r.camera.name for r in read_camera_file(tmp_path / "o" / "plan.json").cameras]
    assert names == ["nbv_01", "nbv_02", "nbv_01_1", "nbv_02_1"]


@pytest.mark.parametrize(("args", "needle"), [
    (["--seed", "-1"], "--seed"),
    (["--margin", "1e308"], "--margin"),
    (["--z-range", "0,1e300"], "--z-range"),
])
def test_out_of_range_numbers_exit_2_before_loading(inputs, tmp_path, args, needle):
    _, cams = inputs
    result = run("plan", tmp_path / "not-read.ply", "--cameras", cams, "--out", tmp_path / "o",
                 *args)
    assert result.exit_code == 2, result.output
    assert needle in result.output and "not-read.ply" not in result.output


def test_select_leaves_out_candidates_that_are_placed_already(inputs, tmp_path):
    mesh, cams = inputs
    placed = read_camera_file(cams).cameras
    candidates = tmp_path / "cands.json"
    oblique = CameraRecord(Camera((-2, 10, 9), -40, 90, K, name="photo_9.jpg"), "candidate")
    write_camera_file(candidates, CameraFile(intrinsics=K, cameras=(*placed, oblique)))
    result = run("select", mesh, "--cameras", cams, "--candidates", candidates, "--views", 3,
                 "--out", tmp_path / "sel")
    assert result.exit_code == 0, result.output
    assert "left out" in result.output
    ranking = (tmp_path / "sel" / "ranking.csv").read_text().splitlines()
    assert len(ranking) == 2 and "photo_9.jpg" in ranking[1]


def test_table_grid_reaches_the_planner_and_the_fingerprint(inputs, tmp_path):
    from nbvplan.planner_config import PlannerConfig
    from nbvplan.runs.plan import PlanOptions

    options = PlanOptions()
    assert options.planner_config().table_grid is None  # the planner chooses
    # The fingerprint holds the grid the search uses, so that a 16-bin checkpoint is never
    # continued with 32, and giving the grid the planner chooses is the same plan.
    assert options.fingerprint_options(16)["planner"]["table_grid"] == 16
    assert options.fingerprint_options(None)["planner"]["table_grid"] is None  # no table
    given = PlanOptions(planner=PlannerConfig(table_grid=32))
    assert given.fingerprint_options(32) == options.fingerprint_options(32)
    assert given.planner_config().table_grid == 32
    mesh, cams = inputs
    out = tmp_path / "out"
    first = run("plan", mesh, "--cameras", cams, "--views", 1, "--out", out, "--table-grid", 8,
                *FAST)
    assert first.exit_code == 0, first.output
    assert "search: table (8 bins a side)" in first.output
    # The same folder resumed with another grid (16, chosen above the trees) is refused.
    again = run("plan", mesh, "--cameras", cams, "--views", 1, "--out", out, "--resume", *FAST)
    assert again.exit_code == 2, again.output
    # Below the toy's 4 m tree tops the planner chooses 32; giving 32 is the same plan.
    low = ["plan", mesh, "--cameras", cams, "--views", 1, "--out", tmp_path / "low",
           "--z-range", "3,12", *FAST]
    chosen = run(*low)
    assert chosen.exit_code == 0, chosen.output
    assert "search: table (32 bins a side)" in chosen.output
    assert run(*low, "--table-grid", 32, "--resume").exit_code == 0
    assert run(*low, "--table-grid", 16, "--resume").exit_code == 2
