"""``--max-gsd CM`` end to end: plan, select, coverage and simulate count under the rule, bad
values exit 2 with one line, and resume refuses a changed limit."""

import csv

import numpy as np
import pytest
import trimesh
from conftest import FAST, K, run, toy_forest

from nbvplan.camera import Camera
from nbvplan.coverage import view_counts
from nbvplan.io.cameras import CameraFile, CameraRecord, read_camera_file, write_camera_file
from nbvplan.visibility import VertexVisibility

LIMIT_CM = 11.0
"""Between the toy's nadir footprints on the tree tops (9.6 cm, 11 m below the grid) and on
the ground (13.1 cm, 15 m below): the rule keeps the one and drops the other."""


def test_plan_counts_under_the_rule_and_records_it(inputs, tmp_path):
    mesh, cams = inputs
    out = tmp_path / "out"
    result = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", out,
                 "--max-gsd", LIMIT_CM, *FAST)
    assert result.exit_code == 0, result.output
    scene = toy_forest()
    ruled = VertexVisibility(scene, max_gsd_m=LIMIT_CM / 100)
    initial = [r.camera for r in read_camera_file(cams).cameras]
    placed = read_camera_file(out / "plan.json").cameras[len(initial):]
    counts = ruled.view_counts(initial)
    assert f"seen by the initial cameras: {np.count_nonzero(counts)};" in result.output
    assert np.count_nonzero(counts) < np.count_nonzero(VertexVisibility(scene).view_counts(
        initial))
    for record in placed:
        assert record.extra["max_gsd_cm"] == LIMIT_CM
        assert record.extra["n_seen"] == len(ruled.visible(record.camera))
    # Without the rule plan.json says nothing of it.
    free = run("plan", mesh, "--cameras", cams, "--views", 1, "--out", tmp_path / "free", *FAST)
    assert free.exit_code == 0, free.output
    assert "max_gsd_cm" not in (tmp_path / "free" / "plan.json").read_text()


def test_coverage_and_select_count_under_the_rule(inputs, tmp_path):
    mesh, cams = inputs
    scene = toy_forest()
    initial = [r.camera for r in read_camera_file(cams).cameras]
    out = tmp_path / "coverage.ply"
    result = run("coverage", mesh, "--cameras", cams, "--out", out, "--max-gsd", LIMIT_CM)
    assert result.exit_code == 0, result.output
    counts = trimesh.load(out, process=False).metadata["_ply_raw"]["vertex"]["data"][
        "camera_count"]
    expected = view_counts(scene, initial, max_gsd_m=LIMIT_CM / 100)
    np.testing.assert_array_equal(counts, expected)
    assert expected.sum() < view_counts(scene, initial).sum()
    candidates = tmp_path / "cands.json"
    records = [CameraRecord(Camera((x, 10, 9), -40, yaw, K, name=f"photo_{i}.jpg"), "candidate")
               for i, (x, yaw) in enumerate([(-2, 90), (22, 270), (10, 0)])]
    write_camera_file(candidates, CameraFile(intrinsics=K, cameras=tuple(records)))
    picked = run("select", mesh, "--cameras", cams, "--candidates", candidates, "--views", 2,
                 "--out", tmp_path / "sel", "--max-gsd", LIMIT_CM)
    assert picked.exit_code == 0, picked.output
    ruled = VertexVisibility(scene, max_gsd_m=LIMIT_CM / 100)
    by_name = {r.camera.name: r.camera for r in records}
    with open(tmp_path / "sel" / "ranking.csv", newline="") as handle:
        for row in csv.DictReader(handle):
            assert int(row["n_seen"]) == len(ruled.visible(by_name[row["photo"]]))
    selected = trimesh.load(tmp_path / "sel" / "coverage_selected.ply", process=False)
    chosen = [by_name[r.camera.name] for r in read_camera_file(
        tmp_path / "sel" / "plan.json").cameras if r.role == "planned"]
    np.testing.assert_array_equal(
        selected.metadata["_ply_raw"]["vertex"]["data"]["camera_count"],
        view_counts(scene, initial + chosen, max_gsd_m=LIMIT_CM / 100))


@pytest.mark.parametrize("value", ["0", "-3", "nan", "inf"])
@pytest.mark.parametrize("command", ["plan", "select", "coverage", "simulate"])
def test_a_bad_max_gsd_exits_2_with_one_line(inputs, tmp_path, command, value):
    mesh, cams = inputs
    out = tmp_path / "out"
    args = {"plan": ["plan", mesh, "--cameras", cams, "--out", out],
            "select": ["select", mesh, "--cameras", cams, "--candidates", cams, "--out", out],
            "coverage": ["coverage", mesh, "--cameras", cams, "--out", tmp_path / "c.ply"],
            "simulate": ["simulate", "--runs", 1, "--out", out]}[command]
    result = run(*args, "--max-gsd", value)
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "--max-gsd" in lines[0] and "Traceback" not in result.output
    assert not out.exists() and not (tmp_path / "c.ply").exists()


def test_resume_refuses_a_changed_max_gsd(inputs, tmp_path):
    mesh, cams = inputs
    out = tmp_path / "out"
    base = ["plan", mesh, "--cameras", cams, "--views", 1, "--out", out, *FAST]
    assert run(*base, "--max-gsd", LIMIT_CM).exit_code == 0
    for other in (["--max-gsd", 12], []):
        refused = run(*base, "--resume", *other)
        assert refused.exit_code == 2 and "other inputs or options" in refused.output
    assert run(*base, "--resume", "--max-gsd", LIMIT_CM).exit_code == 0


def test_the_report_counts_coverage_under_the_plans_rule(inputs, tmp_path):
    from nbvplan.coverage import coverage_shares

    mesh, cams = inputs
    out = tmp_path / "out"
    result = run("plan", mesh, "--cameras", cams, "--views", 1, "--out", out,
                 "--max-gsd", LIMIT_CM, *FAST)
    assert result.exit_code == 0, result.output
    page = tmp_path / "report.html"
    result = run("report", out, "--mesh", mesh, "--out", page)
    assert result.exit_code == 0, result.output
    text = page.read_text()
    assert f"at most {LIMIT_CM:g} cm" in text
    initial = [r.camera for r in read_camera_file(cams).cameras]
    ruled = coverage_shares(VertexVisibility(toy_forest(), max_gsd_m=LIMIT_CM / 100)
                            .view_counts(initial))
    free = coverage_shares(VertexVisibility(toy_forest()).view_counts(initial))
    # The "initial only" row: seen by 0 cameras, under the rule and not without it.
    assert f"<td>initial only</td><td>{100 * ruled['0']:.1f} %</td>" in text
    assert f"{100 * ruled['0']:.1f}" != f"{100 * free['0']:.1f}"
