"""plan and select --prior: recorded in plan.json, in the resume fingerprint, bad input refused."""

import json

import numpy as np
import pytest
import rasterio
from conftest import FAST, K, one_line_error, run
from rasterio.transform import Affine

from nbvplan.camera import Camera
from nbvplan.io.cameras import CameraFile, CameraRecord, write_camera_file
from nbvplan.io.frames import GeoOrigin, MeshFrame

ORIGIN = "47.37,8.54,410"
FRAME = MeshFrame.enu(GeoOrigin(47.37, 8.54, 410.0))
RINGS = "3,6,9,12"


def ipp_at(x: float, y: float) -> str:
    """``ipp:LAT,LON`` of the mesh point (x, y) in the ENU frame about ORIGIN."""
    lat, lon, _ = FRAME.geodetic_from_local(np.array([[x, y, 0.0]]))
    return f"ipp:{float(lat[0])!r},{float(lon[0])!r}"


def write_prior(path, value_at=lambda x, y: 1.0, shift_m=(0.0, 0.0), crs="EPSG:32632"):
    """A 1 m raster over the toy forest (20 m x 20 m) and 2 m around it, in its UTM zone;
    ``value_at`` of each cell's centre (x, y in the mesh frame, near enough)."""
    easting, northing = FRAME.map_from_local(np.array([[shift_m[0], 20.0 + shift_m[1], 0]]))[0]
    values = np.array([[value_at(c - 1.5, 21.5 - r) for c in range(24)] for r in range(24)])
    with rasterio.open(path, "w", driver="GTiff", width=24, height=24, count=1,
                       dtype="float64", crs=crs, nodata=None,
                       transform=Affine(1.0, 0, easting - 2, 0, -1.0, northing + 2)) as out:
        out.write(values, 1)
    return path


def planned_priors(path):
    cameras = json.loads(path.read_text())["cameras"]
    return [c.get("prior") for c in cameras if c.get("role") == "planned"]


def test_plan_records_the_prior_and_resume_refuses_another(inputs, tmp_path):
    mesh, cams = inputs
    out = tmp_path / "plan"
    args = ["plan", mesh, "--cameras", cams, "--views", 2, *FAST, "--origin", ORIGIN]
    result = run(*args, "--prior", ipp_at(15, 15), "--prior-rings", RINGS, "--out", out)
    assert result.exit_code == 0, result.output
    (first, second) = planned_priors(out / "plan.json")
    assert first == second and first["kind"] == "ipp rings"
    assert first["rings_m"] == [3.0, 6.0, 9.0, 12.0]
    other = run(*args, "--prior", ipp_at(5, 5), "--prior-rings", RINGS, "--out", out,
                "--resume")
    assert other.exit_code == 2 and "other inputs or options" in other.output
    again = run(*args, "--prior", ipp_at(15, 15), "--prior-rings", RINGS, "--out", out,
                "--resume")
    assert again.exit_code == 0, again.output


def test_plan_records_the_discount_and_resume_refuses_another(inputs, tmp_path):
    mesh, cams = inputs
    out = tmp_path / "plan"
    args = ["plan", mesh, "--cameras", cams, "--views", 1, *FAST, "--origin", ORIGIN,
            "--prior", ipp_at(15, 15), "--prior-rings", RINGS, "--out", out]
    result = run(*args)
    assert result.exit_code == 0, result.output
    (record,) = planned_priors(out / "plan.json")
    assert (record["discount"], record["p_view"]) == ("detection", 0.5)
    for other in (["--prior-discount", "alpha"], ["--p-view", "0.2"]):
        refused = run(*args, *other, "--resume")
        assert refused.exit_code == 2 and "other inputs or options" in refused.output
    alpha = tmp_path / "alpha"
    result = run(*args[:-1], alpha, "--prior-discount", "alpha")
    assert result.exit_code == 0, result.output
    (record,) = planned_priors(alpha / "plan.json")
    assert record["discount"] == "alpha" and "p_view" not in record


@pytest.mark.parametrize("command", ["plan", "select"])
@pytest.mark.parametrize("option, needles", [
    (["--p-view", "0"], ["--p-view"]), (["--p-view", "1.5"], ["--p-view"]),
    (["--p-view", "nan"], ["--p-view"])])
def test_bad_p_view_with_a_prior_is_one_line_and_writes_nothing(inputs, tmp_path, command,
                                                                option, needles):
    mesh, cams = inputs
    out = tmp_path / "nothing"
    extra = ["--candidates", cams] if command == "select" else [*FAST]
    result = run(command, mesh, "--cameras", cams, *extra, "--views", 1, "--origin", ORIGIN,
                 "--prior", ipp_at(15, 15), "--prior-rings", RINGS, *option, "--out", out)
    one_line_error(result, *needles)
    assert not out.exists()


def test_simulate_refuses_a_bad_p_view_in_one_line(tmp_path):
    out = tmp_path / "nothing"
    result = run("simulate", "--runs", "1", "--prior-rings", RINGS, "--p-view", "0",
                 "--out", out)
    one_line_error(result, "--p-view")
    assert not out.exists()


@pytest.mark.parametrize("command", ["plan", "select", "simulate"])
def test_an_unknown_prior_discount_exits_2(inputs, tmp_path, command):
    mesh, cams = inputs
    args = {"plan": ["plan", mesh, "--cameras", cams, *FAST],
            "select": ["select", mesh, "--cameras", cams, "--candidates", cams],
            "simulate": ["simulate", "--runs", "1"]}[command]
    out = tmp_path / "nothing"
    result = run(*args, "--prior-discount", "koopman", "--out", out)
    assert result.exit_code == 2 and "--prior-discount" in result.output, result.output
    assert not out.exists()


def test_a_raster_prior_is_recorded_by_its_hash_and_a_changed_raster_is_refused(
        inputs, tmp_path):
    mesh, cams = inputs
    raster = write_prior(tmp_path / "prior.tif", lambda x, y: float(x > 10))
    out = tmp_path / "plan"
    args = ["plan", mesh, "--cameras", cams, "--views", 1, *FAST, "--origin", ORIGIN,
            "--prior", raster, "--out", out]
    result = run(*args)
    assert result.exit_code == 0, result.output
    (record,) = planned_priors(out / "plan.json")
    assert record["kind"] == "raster" and record["file"] == "prior.tif"
    assert len(record["sha256"]) == 64
    write_prior(raster, lambda x, y: float(x < 10))
    other = run(*args, "--resume")
    assert other.exit_code == 2 and "other inputs or options" in other.output


def test_select_takes_the_prior(inputs, tmp_path):
    mesh, cams = inputs
    candidates = tmp_path / "candidates.json"
    records = [CameraRecord(Camera((x, 10.0, 12.0), -60.0, yaw, K, name=f"c{i}"),
                            "candidate")
               for i, (x, yaw) in enumerate([(-5.0, 90.0), (25.0, 270.0)])]
    write_camera_file(candidates, CameraFile(intrinsics=K, cameras=tuple(records)))
    picks = {}
    for side, x in (("east", 18.0), ("west", 2.0)):
        out = tmp_path / side
        result = run("select", mesh, "--cameras", cams, "--candidates", candidates,
                     "--views", 1, "--origin", ORIGIN, "--prior", ipp_at(x, 10.0),
                     "--prior-rings", "1,2,3,4", "--out", out)
        assert result.exit_code == 0, result.output
        cameras = json.loads((out / "plan.json").read_text())["cameras"]
        (pick,) = [c for c in cameras if c.get("role") == "planned"]
        assert pick["prior"]["kind"] == "ipp rings"
        picks[side] = pick["name"]
    # Each candidate looks down at the side it stands by (10 m out at pitch -60 from 12 m up):
    # the one by the likely side is picked.
    assert picks == {"east": "c1", "west": "c0"}


@pytest.mark.parametrize("options, needles", [
    (["--prior", "ipp:47.37", "--prior-rings", RINGS], ["--prior", "ipp:LAT,LON"]),
    (["--prior", "ipp:91,8.54", "--prior-rings", RINGS], ["--prior", "latitude"]),
    (["--prior", "ipp:47.37,190", "--prior-rings", RINGS], ["--prior", "longitude"]),
    (["--prior", "ipp:47.37,8.54", "--prior-rings", "3,2,9,12"], ["--prior-rings",
                                                                  "increasing"]),
    (["--prior", "ipp:47.37,8.54", "--prior-rings", "3,6,9"], ["--prior-rings"]),
    (["--prior", "ipp:47.37,8.54"], ["--prior-rings", "R25,R50,R75,R95"]),
    (["--prior-rings", RINGS], ["--prior-rings", "--prior ipp"]),
    (["--prior", "ipp:47.40,8.54", "--prior-rings", RINGS], ["--prior", "does not overlap"]),
])
def test_bad_ipp_priors_are_one_line_and_write_nothing(inputs, tmp_path, options,
                                                       needles):
    mesh, cams = inputs
    out = tmp_path / "nothing"
    result = run("plan", mesh, "--cameras", cams, "--views", 1, *FAST, "--origin", ORIGIN,
                 *options, "--out", out)
    one_line_error(result, *needles)
    assert not out.exists()


@pytest.mark.parametrize("case, needles", [
    ("no frame", ["prior.tif", "--origin"]),
    ("no crs", ["prior.tif", "crs"]),
    ("elsewhere", ["prior.tif", "does not overlap"]),
    ("all zero", ["prior.tif", "values"]),
    ("negative", ["prior.tif", "values"]),
    ("zero on the mesh", ["prior.tif", "0 at every vertex"]),
    ("missing", ["prior.tif", "file"]),
])
def test_bad_raster_priors_are_one_line_and_write_nothing(inputs, tmp_path, case,
                                                          needles):
    mesh, cams = inputs
    path = tmp_path / "prior.tif"
    frame = ["--origin", ORIGIN]
    if case == "no frame":
        write_prior(path)
        frame = []
        needles = ["prior.tif", "--origin"]
    elif case == "no crs":
        write_prior(path, crs=None)
    elif case == "elsewhere":
        write_prior(path, shift_m=(0.0, 3000.0))
    elif case == "all zero":
        write_prior(path, lambda x, y: 0.0)
    elif case == "negative":
        write_prior(path, lambda x, y: -1.0 if x < 1 else 1.0)
    elif case == "zero on the mesh":
        # Only the raster's outer cells, beyond the 20 m mesh, hold weight.
        write_prior(path, lambda x, y: float(x > 21 or y < -1))
    out = tmp_path / "nothing"
    for command in (["plan", mesh, "--cameras", cams, "--views", 1, *FAST],
                    ["select", mesh, "--cameras", cams, "--candidates", cams, "--views", 1]):
        result = run(*command, *frame, "--prior", path, "--out", out)
        one_line_error(result, *needles)
        assert not out.exists()
