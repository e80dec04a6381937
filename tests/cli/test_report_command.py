"""``nbvplan report`` end to end on a tiny plan, select and simulate folder, and bad input."""

import base64
import inspect
import json
import shutil
from io import BytesIO

import numpy as np
import pytest
from conftest import one_line_error, toy_forest, write_toy_inputs
from PIL import Image
from typer.testing import CliRunner

from nbvplan.camera import Camera, Intrinsics
from nbvplan.cli import app
from nbvplan.io.cameras import CameraFile, CameraRecord, read_camera_file, write_camera_file
from nbvplan.io.study_file import read_results_json, read_study_config
from nbvplan.report.html import DEFAULT_MAX_FACES
from nbvplan.scene import FaceLabel
from nbvplan.sim.render import LABEL_RGB
from nbvplan.sim.study import make_forest

K = Intrinsics.from_hfov(160, 120, 70.0)
FAST = ["--population", "4", "--generations", "1"]


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def page_data(path) -> dict:
    """The JSON the viewer reads, from a written report."""
    text = path.read_text(encoding="utf-8")
    return json.loads(text.split('id="nbvplan-data">', 1)[1].split("</script>", 1)[0])


@pytest.fixture(scope="module")
def toy_inputs(tmp_path_factory):
    return write_toy_inputs(tmp_path_factory.mktemp("toy"), intrinsics=K)


@pytest.fixture(scope="module")
def plan_folder(toy_inputs, tmp_path_factory):
    mesh, cameras = toy_inputs
    out = tmp_path_factory.mktemp("plan") / "plan"
    result = run("plan", mesh, "--cameras", cameras, "--views", 2, "--out", out, *FAST)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def study_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "study"
    result = run("simulate", "--runs", 1, "--views", 1, "--population", 4, "--generations", 0,
                 "--fitness", "visibility,random", "--model", "truth", "--out", out)
    assert result.exit_code == 0, result.output
    return out


def test_report_of_a_plan_folder(toy_inputs, plan_folder, tmp_path):
    mesh, _ = toy_inputs
    out = tmp_path / "report.html"
    result = run("report", plan_folder, "--mesh", mesh, "--out", out)
    assert result.exit_code == 0, result.output
    assert f"wrote {out}" in result.output
    data = page_data(out)
    plan = read_camera_file(plan_folder / "plan.json")
    assert [c["name"] for c in data["cameras"]] == [r.camera.name for r in plan.cameras]
    assert data["mesh"]["faceCount"] == toy_forest().n_faces
    planned = [c for c in data["cameras"] if c["role"] == "planned"]
    for embedded, record in zip(planned, plan.cameras[4:], strict=True):
        fields = dict(embedded["fields"])
        assert fields["newly seen vertices"] == f"{record.extra['n_newly_seen']:,}"
        assert fields["x"] == f"{record.camera.position_m[0]:.2f} m"
        assert embedded["render"] is not None  # the toy mesh has labels: a simulator scene
    (view_set,) = data["viewSets"]
    assert len(view_set["route"]) == 2 + 4  # home, climb point, 2 views, climb point, home
    text = out.read_text()
    assert "convergence.png" in text and "Flight route" in text


def test_report_of_a_select_folder_shows_the_ranking(toy_inputs, tmp_path):
    mesh, cameras = toy_inputs
    candidates = tmp_path / "candidates.json"
    records = [CameraRecord(Camera((x, 10, 9), -40, yaw, K, name=f"photo_{i}.jpg"), "candidate")
               for i, (x, yaw) in enumerate([(-2, 90), (22, 270), (10, 0)])]
    write_camera_file(candidates, CameraFile(intrinsics=K, cameras=tuple(records)))
    folder = tmp_path / "selection"
    result = run("select", mesh, "--cameras", cameras, "--candidates", candidates, "--views", 2,
                 "--out", folder)
    assert result.exit_code == 0, result.output
    out = tmp_path / "report.html"
    result = run("report", folder, "--mesh", mesh, "--out", out, "--max-faces", 100)
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert "Ranked photos" in text and "<th>n_newly_seen</th>" in text
    ranked = (folder / "ranking.csv").read_text().splitlines()[1].split(",")[1]
    assert f"<td>{ranked}</td>" in text
    assert page_data(out)["mesh"]["faceCount"] <= 100


def test_report_of_a_study_folder(study_folder, tmp_path):
    out = tmp_path / "study.html"
    result = run("report", study_folder, "--out", out)
    assert result.exit_code == 0, result.output
    data = page_data(out)
    results = json.loads((study_folder / "results.json").read_text())
    run0 = results["runs"][0]
    assert [s["name"] for s in data["viewSets"]] == ["visibility", "random"]
    names = [c["name"] for c in data["cameras"]]
    assert names == ([c["name"] for c in run0["initial_cameras"]]
                     + [c["name"] for m in run0["methods"].values() for c in m["cameras"]])
    # The regenerated forest, cut to the page's face limit where it is larger (today's
    # default forest goes on past its area: some 277 000 faces).
    faces = data["mesh"]["faceCount"]
    if run0["n_faces"] <= DEFAULT_MAX_FACES:
        assert faces == run0["n_faces"]
    else:  # vertex clustering lands just under the limit
        assert 0.5 * DEFAULT_MAX_FACES < faces <= DEFAULT_MAX_FACES
    assert all(c["render"] for c in data["cameras"])
    # The renders show the regenerated forest with its targets: the view that saw the most
    # target pixels has red target pixels in its image.
    best = int(np.argmax([sum(row) for row in run0["initial_pixels"]]))
    image = np.asarray(Image.open(BytesIO(base64.b64decode(data["cameras"][best]["render"]))))
    target_rgb = LABEL_RGB[FaceLabel.TARGET].astype(int)
    reddish = np.abs(image.astype(int) - target_rgb).sum(axis=2) < 120
    assert reddish.any()
    fields = dict(data["cameras"][-2]["fields"])  # the visibility view: fitness and new vertices
    assert "fitness" in fields and int(fields["newly seen vertices"].replace(",", "")) >= 0
    text = out.read_text()
    assert "Study summary" in text and "<td>visibility</td>" in text
    for figure in study_folder.glob("*.png"):
        assert f"<figcaption>{figure.name}</figcaption>" in text


def test_default_face_limit_is_the_report_modules():
    from nbvplan.cli.report import report
    from nbvplan.report.html import DEFAULT_MAX_FACES

    assert inspect.signature(report).parameters["max_faces"].default == DEFAULT_MAX_FACES


def test_study_config_is_rebuilt_exactly(study_folder):
    config = read_study_config(study_folder / "results.json")
    (run0,) = read_results_json(study_folder / "results.json", config)
    assert make_forest(config, 0).scene.n_faces == run0.n_faces


def test_bad_input_is_one_line_and_exit_2(toy_inputs, plan_folder, study_folder, tmp_path):
    mesh, _ = toy_inputs
    out = tmp_path / "r.html"
    one_line_error(run("report", plan_folder, "--out", out), str(plan_folder), "--mesh")
    one_line_error(run("report", tmp_path / "missing", "--out", out), "missing", "not a folder")
    empty = tmp_path / "empty"
    empty.mkdir()
    one_line_error(run("report", empty, "--out", out), str(empty), "plan.json", "results.json")
    one_line_error(run("report", plan_folder, "--mesh", mesh, "--out", tmp_path),
                   "--out", "folder")
    one_line_error(run("report", plan_folder, "--mesh", mesh, "--out", out, "--max-faces", 0),
                   "--max-faces")
    one_line_error(run("report", plan_folder, "--mesh", mesh, "--out", out, "--seed", -1),
                   "--seed")
    one_line_error(run("report", plan_folder, "--mesh", mesh, "--out", out, "--home", "1,2,3,4"),
                   "--home")
    one_line_error(run("report", plan_folder, "--mesh", tmp_path / "none.ply", "--out", out),
                   "none.ply")
    broken = tmp_path / "broken"
    shutil.copytree(study_folder, broken)
    results = json.loads((broken / "results.json").read_text())
    results["config"]["forest"]["trunk_sides"] = 1
    (broken / "results.json").write_text(json.dumps(results))
    one_line_error(run("report", broken, "--out", out), "results.json", "config.trunk_sides")
    (broken / "results.json").write_text("{")
    one_line_error(run("report", broken, "--out", out), "results.json")
    garbled = tmp_path / "garbled"
    shutil.copytree(plan_folder, garbled)
    (garbled / "ranking.csv").write_bytes(b"\xff\xfe\x00rank")
    one_line_error(run("report", garbled, "--mesh", mesh, "--out", out), "ranking.csv", "UTF-8")
    assert not out.exists()
