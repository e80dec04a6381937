"""``plan --robust`` and ``simulate --robust`` end to end on tiny inputs, and bad values."""

import json

from conftest import FAST, run

from nbvplan.io.cameras import read_camera_file


def test_plan_robust_end_to_end_reproducible_and_recorded(inputs, tmp_path):
    mesh, cams = inputs
    texts = []
    for name, threads in (("a", 1), ("b", 2)):
        result = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", tmp_path / name,
                     "--robust", "2,1.5", "--robust-copies", 3, "--seed", 3, "--threads",
                     threads, *FAST)
        assert result.exit_code == 0, result.output
        texts.append((tmp_path / name / "plan.json").read_text())
    assert texts[0] == texts[1]
    planned = [r for r in read_camera_file(tmp_path / "a" / "plan.json").cameras
               if r.role == "planned"]
    for record in planned:
        robust = record.extra["robust"]
        assert (robust["sigma_m"], robust["sigma_deg"], robust["copies"]) == (2.0, 1.5, 3)
        assert robust["mean_fitness"] > 0
    # The options are in the fingerprint: a plain run does not resume a robust one.
    again = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", tmp_path / "a",
                "--seed", 3, "--resume", *FAST)
    assert again.exit_code == 2 and "other inputs or options" in again.output, again.output


def test_simulate_compares_robust_and_plain_plans(tmp_path):
    out = tmp_path / "study"
    result = run("simulate", "--runs", 1, "--views", 1, "--fitness", "visibility,random",
                 "--pose-noise", "2,1.5", "--robust", "2,1.5", "--robust-copies", 2,
                 "--population", 4, "--generations", 0, "--model", "truth", "--out", out)
    assert result.exit_code == 0, result.output
    summary = (out / "summary.md").read_text()
    assert "| visibility-robust |" in summary and "Plain against robust" in summary
    # The study's own document speaks of the errors, not of the option that set them.
    assert "pose errors of 2 m and 1.5 degrees, 2 copies" in summary
    assert "| visibility | 1 |" in summary
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["robust"] == [2.0, 1.5] and data["config"]["robust_copies"] == 2
    methods = data["runs"][0]["methods"]
    assert set(methods) == {"visibility", "random", "visibility-robust"}
    assert len(methods["visibility-robust"]["targets_seen_flown"]) == 2
    refused = run("simulate", "--runs", 1, "--fitness", "random", "--robust", "2,1.5",
                  "--out", tmp_path / "s")
    assert refused.exit_code == 2 and "--robust" in refused.output, refused.output
