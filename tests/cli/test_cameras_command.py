"""``nbvplan cameras convert`` end to end: photos and a COLMAP model in, our camera file out."""

import geodesy
import pytest
from camera_formats import dji_attributes, dji_xmp, pose_of, write_colmap_text, write_dji_jpeg
from typer.testing import CliRunner

from nbvplan.camera import Camera, Intrinsics
from nbvplan.cli import app
from nbvplan.io.cameras import GeoOrigin, read_camera_file

ORIGIN = (47.3712, 8.5417, 410.0)


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture
def photos(tmp_path):
    """Two usable DJI photos and one without GPS."""
    folder = tmp_path / "flight"
    folder.mkdir()
    for name, (east, north, up), pitch, yaw in [("DJI_0001.JPG", (0, 0, 40), -90, 0),
                                                ("DJI_0002.JPG", (30, 5, 42), -45, 90)]:
        lat, lon, alt = geodesy.enu2geodetic(east, north, up, *ORIGIN)
        values = dji_attributes(lat, lon, alt, pitch, yaw, CalibratedFocalLength="50")
        write_dji_jpeg(folder / name, dji_xmp(values))
    no_gps = {k: v for k, v in dji_attributes(0, 0, 0, -90, 0).items()
              if not k.startswith("Gps")}
    write_dji_jpeg(folder / "DJI_0003.JPG", dji_xmp(no_gps))
    return folder


def test_convert_photos_writes_a_camera_file_and_a_one_line_summary(photos, tmp_path):
    out = tmp_path / "cams.json"
    result = run("cameras", "convert", photos, "--out", out, "--origin", ",".join(map(str, ORIGIN)),
                 "--role", "candidate")
    assert result.exit_code == 0, result.output
    assert f"dji: 2 cameras, 1 skipped; wrote {out}" in result.stdout
    assert len(result.stdout.strip().splitlines()) == 1
    # The skipped photo is one warning line on stderr, not a Python warning.
    (line,) = [ln for ln in result.stderr.splitlines() if "DJI_0003.JPG" in ln]
    assert line.startswith("warning:") and "no GPS position" in line
    assert "Warning" not in result.stderr
    camera_file = read_camera_file(out)
    assert camera_file.origin == GeoOrigin(*ORIGIN)
    assert [r.role for r in camera_file.cameras] == ["candidate", "candidate"]
    assert camera_file.cameras[1].camera.position_m == pytest.approx((30, 5, 42), abs=1e-4)


def test_convert_a_colmap_model_to_a_pose_csv(tmp_path):
    k = Intrinsics(64, 48, 50.0)
    cameras = [Camera((1.0, 2.0, 30.0), -90.0, 0.0, k, "a.jpg"),
               Camera((5.0, 2.0, 30.0), -60.0, 180.0, k, "b.jpg")]
    write_colmap_text(tmp_path / "sparse" / "0", [pose_of(c) for c in cameras])
    out = tmp_path / "poses.csv"
    result = run("cameras", "convert", tmp_path, "--out", out)
    assert result.exit_code == 0, result.output
    assert "colmap: 2 cameras, 0 skipped" in result.stdout
    back = read_camera_file(out, intrinsics=k)
    assert [c.name for c in back.all_cameras()] == ["a.jpg", "b.jpg"]


def test_photos_without_focal_length_take_the_camera_model(tmp_path):
    folder = tmp_path / "bare"
    folder.mkdir()
    write_dji_jpeg(folder / "a.jpg", dji_xmp(dji_attributes(47.0, 8.0, 500.0, -90, 0)))
    out = tmp_path / "cams.json"
    result = run("cameras", "convert", folder, "--out", out, "--camera-model", "64,48,80")
    assert result.exit_code == 0, result.output
    assert read_camera_file(out).intrinsics == Intrinsics.from_hfov(64, 48, 80.0)


def test_a_folder_where_nothing_is_usable_exits_2_with_a_clear_message(photos, tmp_path):
    for name in ("DJI_0001.JPG", "DJI_0002.JPG"):
        (photos / name).unlink()
    out = tmp_path / "cams.json"
    result = run("cameras", "convert", photos, "--out", out)
    assert result.exit_code == 2
    assert "DJI_0003.JPG" in result.stderr  # why the photo was left out
    assert f"error: {photos}: photos: none of the 1 photo(s) is usable" in result.stderr
    assert "Traceback" not in result.output
    assert not out.exists()


@pytest.mark.parametrize("args, message", [
    (["--origin", "47,8"], "--origin: expected 3 comma-separated numbers"),
    (["--origin", "95,8,0"], "--origin: lat_deg: must be within"),
    (["--camera-model", "64,48"], "--camera-model: expected 3"),
    (["--role", "planned"], "Invalid value for '--role'"),
])
def test_bad_options_exit_2(photos, tmp_path, args, message):
    result = run("cameras", "convert", photos, "--out", tmp_path / "c.json", *args)
    assert result.exit_code == 2
    assert message in result.output


def test_unknown_sources_and_outputs_exit_2(photos, tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    result = run("cameras", "convert", tmp_path / "notes.txt", "--out", tmp_path / "c.json")
    assert result.exit_code == 2
    assert "notes.txt: format: unknown camera source" in result.stderr
    result = run("cameras", "convert", photos, "--out", tmp_path / "c.yaml")
    assert result.exit_code == 2
    assert "c.yaml: --out: must end in .json or .csv" in result.stderr
