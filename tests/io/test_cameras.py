"""Camera files: JSON and CSV round trips, the schema, a golden file, and every bad input."""

from __future__ import annotations

import copy
import json
import math
import struct
from pathlib import Path
from types import MappingProxyType

import jsonschema
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.cameras import (
    CSV_COLUMNS,
    CameraFile,
    CameraRecord,
    GeoOrigin,
    camera_file_schema,
    read_camera_file,
    write_camera_file,
)

GOLDEN_JSON = """\
{
  "intrinsics": {"width_px": 640, "height_px": 480, "hfov_deg": 90.0},
  "origin": {"lat_deg": 47.1, "lon_deg": 8.5, "alt_m": 410.0},
  "cameras": [
    {"name": "init_00", "position_m": [0, 0, 30], "pitch_deg": -90, "yaw_deg": 0,
     "role": "initial"},
    {"name": "nbv_01", "position_m": [4.5, -2.25, 25.0], "pitch_deg": -45, "yaw_deg": 90,
     "role": "planned", "step": 1, "fitness": 1234.5, "n_seen": 812,
     "newly_seen": [1, 2, 3], "notes": {"optimiser": "ea", "generations": 20}},
    {"name": "cand_07", "position_m": [1.0, 2.0, 3.0], "pitch_deg": 0.0, "yaw_deg": -360,
     "role": "candidate",
     "intrinsics": {"width_px": 100, "height_px": 50, "focal_px": 80.0, "cx_px": 49.5}}
  ]
}
"""


def awkward_file() -> CameraFile:
    """A camera file whose floats have no short decimal form, with every optional part."""
    default = Intrinsics(4000, 3000, 2952.7777777777783, cx_px=1999.25)
    other = Intrinsics.from_hfov(1920, 1080, 83.0)
    return CameraFile(
        intrinsics=default,
        origin=GeoOrigin(47.123456789012345, -8.5 / 3.0, 409.99999999999994),
        cameras=(
            CameraRecord(Camera((5e6 + 0.1, 0.1 + 0.2, 1.0 / 3.0), -90.0, 0.0, default,
                                "init_00"), "initial"),
            CameraRecord(Camera((-2.5e-17, 1e300, 2.0 ** -1074), -44.99999999999999,
                                359.99999999999994, default, "nbv_01"), "planned", step=1,
                         fitness=1234.5678901234567,
                         extra={"n_seen": 812, "newly_seen": [1, 2, [3.25, None]],
                                "notes": {"ok": True, "label": "ä ✓"}}),
            CameraRecord(Camera((1.0, 2.0, 3.0), 12.5, -360.0, other, "cand,\"quoted\""),
                         "candidate", extra={"score": np.float32(0.5), "k": np.int64(7)}),
        ),
    )


def float_bits(values) -> list[int]:
    return [struct.unpack("<q", struct.pack("<d", float(v)))[0] for v in values]


# --- round trips ---------------------------------------------------------------------------


def test_json_round_trip_is_exact(tmp_path):
    original = awkward_file()
    path = tmp_path / "cams.json"
    write_camera_file(path, original)
    again = read_camera_file(path)
    assert again == original
    for before, after in zip(original.cameras, again.cameras, strict=True):
        assert float_bits(after.camera.position_m) == float_bits(before.camera.position_m)
        assert after.camera.intrinsics == before.camera.intrinsics
        assert dict(after.extra) == dict(before.extra)
    assert again.origin == original.origin


def test_json_rewrite_is_byte_identical(tmp_path):
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    write_camera_file(first, awkward_file())
    write_camera_file(second, read_camera_file(first))
    assert first.read_bytes() == second.read_bytes()
    assert first.read_text("utf-8").startswith('{\n  "intrinsics"')  # indent 2


def test_csv_round_trip_is_exact(tmp_path):
    source = awkward_file()
    intrinsics = source.intrinsics
    poses = CameraFile(intrinsics, tuple(
        CameraRecord(record.camera.with_pose(record.camera.position_m, record.camera.pitch_deg,
                                             record.camera.yaw_deg), "initial")
        for record in source.cameras[:2]) + (
        CameraRecord(Camera((1, 2, 3), 0, 0, intrinsics, 'odd, "name"'), "initial"),))
    path = tmp_path / "poses.csv"
    write_camera_file(path, poses)
    assert path.read_text("utf-8").splitlines()[0] == ",".join(CSV_COLUMNS)
    again = read_camera_file(path, intrinsics=intrinsics)
    assert again == poses
    for before, after in zip(poses.all_cameras(), again.all_cameras(), strict=True):
        assert float_bits(after.position_m) == float_bits(before.position_m)


def test_csv_role_is_given_by_the_caller(tmp_path):
    path = tmp_path / "poses.csv"
    path.write_text("name,x,y,z,pitch_deg,yaw_deg\nc1,1,2,3,-30,45\n\nc2,4,5,6,-60,-45\n")
    cameras = read_camera_file(path, intrinsics=Intrinsics(100, 100, 50.0), role="candidate")
    assert [record.role for record in cameras.cameras] == ["candidate", "candidate"]
    assert cameras.cameras_with_role("candidate")[1].position_m == (4.0, 5.0, 6.0)
    assert cameras.cameras_with_role("initial") == []


def test_csv_write_refuses_per_camera_intrinsics(tmp_path):
    with pytest.raises(InputError) as info:
        write_camera_file(tmp_path / "poses.csv", awkward_file())
    assert info.value.field == "cameras[2].intrinsics"
    assert not (tmp_path / "poses.csv").exists()


def test_written_file_validates_against_schema(tmp_path):
    path = tmp_path / "cams.json"
    write_camera_file(path, awkward_file())
    schema = camera_file_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(json.loads(path.read_text("utf-8")), schema,
                        cls=jsonschema.Draft202012Validator)
    jsonschema.validate(json.loads(GOLDEN_JSON), schema, cls=jsonschema.Draft202012Validator)


def test_golden_file(tmp_path):
    path = tmp_path / "golden.json"
    path.write_text(GOLDEN_JSON, encoding="utf-8")
    cameras = read_camera_file(path)
    # hfov 90 degrees over 640 px: focal = 320 / tan(45 degrees).
    assert cameras.intrinsics.focal_px == pytest.approx(320.0, rel=1e-15)
    assert (cameras.intrinsics.cx_px, cameras.intrinsics.cy_px) == (320.0, 240.0)
    assert cameras.origin == GeoOrigin(47.1, 8.5, 410.0)
    init, planned, candidate = cameras.cameras
    assert (init.role, init.step, init.fitness, dict(init.extra)) == ("initial", None, None, {})
    np.testing.assert_allclose(init.camera.forward_w, [0.0, 0.0, -1.0], atol=1e-15)
    assert planned.camera.position_m == (4.5, -2.25, 25.0)
    assert (planned.step, planned.fitness) == (1, 1234.5)
    assert planned.extra["n_seen"] == 812
    assert planned.extra["newly_seen"] == (1, 2, 3)
    assert planned.extra["notes"]["generations"] == 20
    # yaw 90 = east: at pitch -45 the camera looks east and down.
    np.testing.assert_allclose(planned.camera.forward_w,
                               [math.sqrt(0.5), 0.0, -math.sqrt(0.5)], atol=1e-15)
    assert candidate.camera.intrinsics == Intrinsics(100, 50, 80.0, cx_px=49.5, cy_px=25.0)
    assert candidate.camera.yaw_deg == -360.0
    assert [c.name for c in cameras.cameras_with_role("planned")] == ["nbv_01"]
    assert [c.name for c in cameras.all_cameras()] == ["init_00", "nbv_01", "cand_07"]
    # Extra values are written back where they were.
    out = tmp_path / "again.json"
    write_camera_file(out, cameras)
    written = json.loads(out.read_text("utf-8"))["cameras"][1]
    assert written["newly_seen"] == [1, 2, 3]
    assert written["notes"] == {"optimiser": "ea", "generations": 20}


# --- dataclasses ---------------------------------------------------------------------------


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"lat_deg": 90.5, "lon_deg": 0, "alt_m": 0}, "lat_deg"),
    ({"lat_deg": -91, "lon_deg": 0, "alt_m": 0}, "lat_deg"),
    ({"lat_deg": 0, "lon_deg": 180.01, "alt_m": 0}, "lon_deg"),
    ({"lat_deg": 0, "lon_deg": -181, "alt_m": 0}, "lon_deg"),
    ({"lat_deg": 0, "lon_deg": 0, "alt_m": math.inf}, "alt_m"),
    ({"lat_deg": math.nan, "lon_deg": 0, "alt_m": 0}, "lat_deg"),
    ({"lat_deg": "47", "lon_deg": 0, "alt_m": 0}, "lat_deg"),
    ({"lat_deg": 0, "lon_deg": True, "alt_m": 0}, "lon_deg"),
])
def test_geo_origin_ranges(kwargs, field):
    with pytest.raises(InputError) as info:
        GeoOrigin(**kwargs)
    assert info.value.field == field


def test_geo_origin_accepts_the_limits():
    assert GeoOrigin(-90, 180, -400).lat_deg == -90.0


@pytest.fixture
def cam() -> Camera:
    return Camera((0.0, 0.0, 10.0), -90.0, 0.0, Intrinsics(64, 48, 40.0), "c0")


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"role": "planned"}, "step"),
    ({"role": "planned", "step": 1}, "fitness"),
    ({"role": "planned", "step": 0, "fitness": 1.0}, "step"),
    ({"role": "planned", "step": 1.5, "fitness": 1.0}, "step"),
    ({"role": "planned", "step": 1, "fitness": math.nan}, "fitness"),
    ({"role": "initial", "step": True}, "step"),
    ({"role": "survey"}, "role"),
    ({"role": "initial", "extra": {"name": "x"}}, "extra.name"),
    ({"role": "initial", "extra": {"a": [1, math.inf]}}, "extra.a[1]"),
    ({"role": "initial", "extra": {"a": {1: 2}}}, "extra.a"),
    ({"role": "initial", "extra": {"a": object()}}, "extra.a"),
    ({"role": "initial", "extra": [("a", 1)]}, "extra"),
])
def test_camera_record_validation(cam, kwargs, field):
    with pytest.raises(InputError) as info:
        CameraRecord(cam, **kwargs)
    assert info.value.field == field


def test_camera_record_is_frozen_and_hashable(cam):
    source = {"n_seen": np.int64(3), "per_step": [np.float64(0.5)]}
    record = CameraRecord(cam, "planned", step=np.int64(2), fitness=np.float32(1.5), extra=source)
    source["n_seen"] = 99
    assert record.extra == {"n_seen": 3, "per_step": (0.5,)}
    assert type(record.extra["n_seen"]) is int and type(record.step) is int
    assert isinstance(record.extra, MappingProxyType)
    with pytest.raises(TypeError):
        record.extra["n_seen"] = 4
    assert hash(record) == hash(CameraRecord(cam, "planned", 2, 1.5, {"other": 1}))


def test_camera_file_validation(cam):
    with pytest.raises(InputError, match="at least one"):
        CameraFile(cam.intrinsics, ())
    twin = CameraRecord(cam, "initial")
    with pytest.raises(InputError) as info:
        CameraFile(cam.intrinsics, (twin, twin))
    assert info.value.field == "cameras[1].name"
    unnamed = CameraRecord(cam.with_pose((0, 0, 1), 0, 0, name=""), "initial")
    with pytest.raises(InputError) as info:
        CameraFile(cam.intrinsics, [unnamed])
    assert info.value.field == "cameras[0].name"
    with pytest.raises(InputError):
        CameraFile(cam.intrinsics, [twin]).cameras_with_role("nbv")


# --- bad JSON input ------------------------------------------------------------------------


def base_document() -> dict:
    return {
        "intrinsics": {"width_px": 640, "height_px": 480, "hfov_deg": 70.0},
        "origin": {"lat_deg": 47.1, "lon_deg": 8.5, "alt_m": 410.0},
        "cameras": [
            {"name": "init_00", "position_m": [0.0, 0.0, 30.0], "pitch_deg": -90.0,
             "yaw_deg": 0.0, "role": "initial"},
            {"name": "nbv_01", "position_m": [1.0, 2.0, 25.0], "pitch_deg": -45.0,
             "yaw_deg": 90.0, "role": "planned", "step": 1, "fitness": 10.5,
             "intrinsics": {"width_px": 320, "height_px": 240, "focal_px": 300.0}},
        ],
    }


def mutated(change) -> str:
    document = copy.deepcopy(base_document())
    change(document)
    return json.dumps(document)  # allow_nan: NaN and Infinity literals reach the reader


def setter(*keys_and_value):
    *keys, value = keys_and_value

    def change(document):
        target = document
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value
    return change


def deleter(*keys):
    def change(document):
        target = document
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]
    return change


C0 = ("cameras", 0)
C1 = ("cameras", 1)
BAD_JSON = [
    # (id, file content (str or bytes), field)
    ("not-utf8", b'{"intrinsics": "\xff\xfe"}', "file"),
    ("latin1", '{"cameras": [{"name": "Bäume"}]}'.encode("latin-1"), "file"),
    ("binary-garbage", bytes(range(256)) * 4, "file"),
    ("nul-bytes", b"\x00" * 64, "json"),
    ("empty-file", b"", "json"),
    ("invalid-json", '{"intrinsics": {},\n "cameras": [,]}', "json"),
    ("trailing-comma", '{"cameras": [1, 2,]}', "json"),
    ("deep-nesting", "[" * 100_000 + "]" * 100_000, "json"),
    ("huge-int-literal", '{"cameras": ' + "9" * 5000 + "}", "json"),
    ("top-level-list", "[]", "top level"),
    ("top-level-string", '"cameras"', "top level"),
    ("top-level-null", "null", "top level"),
    ("missing-intrinsics", mutated(deleter("intrinsics")), "intrinsics"),
    ("missing-cameras", mutated(deleter("cameras")), "cameras"),
    ("unknown-top-key", mutated(setter("camera", [])), "camera"),
    ("intrinsics-list", mutated(setter("intrinsics", [640, 480])), "intrinsics"),
    ("intrinsics-unknown-key", mutated(setter("intrinsics", "hfov", 70)), "intrinsics.hfov"),
    ("hfov-zero", mutated(setter("intrinsics", "hfov_deg", 0)), "intrinsics.hfov_deg"),
    ("hfov-negative", mutated(setter("intrinsics", "hfov_deg", -10.0)), "intrinsics.hfov_deg"),
    ("hfov-180", mutated(setter("intrinsics", "hfov_deg", 180)), "intrinsics.hfov_deg"),
    ("hfov-200", mutated(setter("intrinsics", "hfov_deg", 200.0)), "intrinsics.hfov_deg"),
    ("hfov-nan", mutated(setter("intrinsics", "hfov_deg", math.nan)), "intrinsics.hfov_deg"),
    ("hfov-string", mutated(setter("intrinsics", "hfov_deg", "70")), "intrinsics.hfov_deg"),
    ("hfov-and-focal", mutated(setter("intrinsics", "focal_px", 500.0)), "intrinsics.hfov_deg"),
    ("neither-hfov-nor-focal", mutated(deleter("intrinsics", "hfov_deg")),
     "intrinsics.hfov_deg"),
    ("focal-zero", mutated(setter(*C1, "intrinsics", "focal_px", 0)),
     "cameras[1].intrinsics.focal_px"),
    ("focal-negative", mutated(setter(*C1, "intrinsics", "focal_px", -300.0)),
     "cameras[1].intrinsics.focal_px"),
    ("cx-string", mutated(setter(*C1, "intrinsics", "cx_px", "mid")),
     "cameras[1].intrinsics.cx_px"),
    ("width-zero", mutated(setter("intrinsics", "width_px", 0)), "intrinsics.width_px"),
    ("width-negative", mutated(setter("intrinsics", "width_px", -640)), "intrinsics.width_px"),
    ("width-fraction", mutated(setter("intrinsics", "width_px", 640.5)), "intrinsics.width_px"),
    ("width-string", mutated(setter("intrinsics", "width_px", "640")), "intrinsics.width_px"),
    ("width-bool", mutated(setter("intrinsics", "width_px", True)), "intrinsics.width_px"),
    ("width-missing", mutated(deleter("intrinsics", "width_px")), "intrinsics.width_px"),
    ("width-huge", mutated(setter("intrinsics", "width_px", 10 ** 400)), "intrinsics.width_px"),
    ("width-huge-float", mutated(setter("intrinsics", "width_px", 1e300)), "intrinsics.width_px"),
    ("hfov-subnormal", mutated(setter("intrinsics", "hfov_deg", 5e-324)), "intrinsics.hfov_deg"),
    ("height-zero", mutated(setter("intrinsics", "height_px", 0)), "intrinsics.height_px"),
    ("height-fraction", mutated(setter(*C1, "intrinsics", "height_px", 0.5)),
     "cameras[1].intrinsics.height_px"),
    ("origin-list", mutated(setter("origin", [47.1, 8.5, 410.0])), "origin"),
    ("origin-null", mutated(setter("origin", None)), "origin"),
    ("origin-lat", mutated(setter("origin", "lat_deg", 91.0)), "origin.lat_deg"),
    ("origin-lon", mutated(setter("origin", "lon_deg", -180.5)), "origin.lon_deg"),
    ("origin-alt-nan", mutated(setter("origin", "alt_m", math.nan)), "origin.alt_m"),
    ("origin-alt-missing", mutated(deleter("origin", "alt_m")), "origin.alt_m"),
    ("origin-unknown-key", mutated(setter("origin", "datum", "WGS84")), "origin.datum"),
    ("cameras-empty", mutated(setter("cameras", [])), "cameras"),
    ("cameras-object", mutated(setter("cameras", {"init_00": {}})), "cameras"),
    ("camera-not-object", mutated(setter("cameras", 0, "init_00")), "cameras[0]"),
    ("name-missing", mutated(deleter(*C0, "name")), "cameras[0].name"),
    ("name-empty", mutated(setter(*C0, "name", "")), "cameras[0].name"),
    ("name-number", mutated(setter(*C0, "name", 7)), "cameras[0].name"),
    ("duplicate-names-with-newline", mutated(lambda d: [c.update(name="a\nb") for c in
                                                        d["cameras"]]), "cameras[1].name"),
    ("unknown-key-with-newline", mutated(setter("x\ny", 1)), "'x\\ny'"),
    ("position-deeply-nested",
     mutated(setter(*C0, "position_m", json.loads("[" * 900 + "]" * 900))),
     "cameras[0].position_m"),
    ("duplicate-names", mutated(setter(*C1, "name", "init_00")), "cameras[1].name"),
    ("position-missing", mutated(deleter(*C0, "position_m")), "cameras[0].position_m"),
    ("position-two", mutated(setter(*C0, "position_m", [1.0, 2.0])), "cameras[0].position_m"),
    ("position-four", mutated(setter(*C0, "position_m", [1, 2, 3, 4])), "cameras[0].position_m"),
    ("position-string", mutated(setter(*C0, "position_m", "1,2,3")), "cameras[0].position_m"),
    ("position-object", mutated(setter(*C0, "position_m", {"x": 1})), "cameras[0].position_m"),
    ("position-element-string", mutated(setter(*C0, "position_m", ["1", 2, 3])),
     "cameras[0].position_m[0]"),
    ("position-element-null", mutated(setter(*C0, "position_m", [1, None, 3])),
     "cameras[0].position_m[1]"),
    ("position-nan", mutated(setter(*C0, "position_m", [1, 2, math.nan])),
     "cameras[0].position_m[2]"),
    ("position-infinity", mutated(setter(*C0, "position_m", [-math.inf, 2, 3])),
     "cameras[0].position_m[0]"),
    ("position-overflow", mutated(setter(*C0, "position_m", [0, 0, 0])).replace(
        "[0, 0, 0]", "[0, 0, 1e999]"), "cameras[0].position_m[2]"),
    ("pitch-string", mutated(setter(*C0, "pitch_deg", "-90")), "cameras[0].pitch_deg"),
    ("pitch-bool", mutated(setter(*C0, "pitch_deg", False)), "cameras[0].pitch_deg"),
    ("pitch-null", mutated(setter(*C0, "pitch_deg", None)), "cameras[0].pitch_deg"),
    ("pitch-below", mutated(setter(*C0, "pitch_deg", -90.5)), "cameras[0].pitch_deg"),
    ("pitch-above", mutated(setter(*C0, "pitch_deg", 91)), "cameras[0].pitch_deg"),
    ("pitch-nan", mutated(setter(*C0, "pitch_deg", math.nan)), "cameras[0].pitch_deg"),
    ("pitch-huge-int", mutated(setter(*C0, "pitch_deg", 10 ** 400)), "cameras[0].pitch_deg"),
    ("pitch-missing", mutated(deleter(*C0, "pitch_deg")), "cameras[0].pitch_deg"),
    ("yaw-above", mutated(setter(*C0, "yaw_deg", 360.5)), "cameras[0].yaw_deg"),
    ("yaw-below", mutated(setter(*C0, "yaw_deg", -361)), "cameras[0].yaw_deg"),
    ("yaw-bool", mutated(setter(*C0, "yaw_deg", True)), "cameras[0].yaw_deg"),
    ("yaw-infinity", mutated(setter(*C0, "yaw_deg", math.inf)), "cameras[0].yaw_deg"),
    ("role-missing", mutated(deleter(*C0, "role")), "cameras[0].role"),
    ("role-unknown", mutated(setter(*C0, "role", "survey")), "cameras[0].role"),
    ("role-list", mutated(setter(*C0, "role", ["initial"])), "cameras[0].role"),
    ("planned-no-step", mutated(deleter(*C1, "step")), "cameras[1].step"),
    ("planned-no-fitness", mutated(deleter(*C1, "fitness")), "cameras[1].fitness"),
    ("step-zero", mutated(setter(*C1, "step", 0)), "cameras[1].step"),
    ("step-fraction", mutated(setter(*C1, "step", 1.5)), "cameras[1].step"),
    ("step-string", mutated(setter(*C1, "step", "1")), "cameras[1].step"),
    ("step-null", mutated(setter(*C1, "step", None)), "cameras[1].step"),
    ("fitness-nan", mutated(setter(*C1, "fitness", math.nan)), "cameras[1].fitness"),
    ("fitness-string", mutated(setter(*C1, "fitness", "high")), "cameras[1].fitness"),
    ("initial-step-negative", mutated(setter(*C0, "step", -1)), "cameras[0].step"),
    ("camera-intrinsics-list", mutated(setter(*C1, "intrinsics", [])), "cameras[1].intrinsics"),
    ("extra-nan", mutated(setter(*C0, "n_seen", math.nan)), "cameras[0].n_seen"),
    ("extra-nested-infinity", mutated(setter(*C0, "stats", {"gain": [1, math.inf]})),
     "cameras[0].stats.gain[1]"),
    ("extra-too-deep", mutated(setter(*C0, "deep", json.loads("[" * 40 + "]" * 40))),
     "cameras[0].deep"),
]


def write_content(path, content):
    """Write a test case's content, text (UTF-8) or bytes, and return the path."""
    if isinstance(content, str):
        path.write_text(content, encoding="utf-8")
    else:
        path.write_bytes(content)
    return path


@pytest.mark.parametrize(("content", "field"), [case[1:] for case in BAD_JSON],
                         ids=[case[0] for case in BAD_JSON])
def test_bad_json_is_an_input_error_naming_file_and_field(tmp_path, content, field):
    path = write_content(tmp_path / "cams.json", content)
    with pytest.raises(InputError) as info:
        read_camera_file(path)
    error = info.value
    assert error.source == str(path)
    assert error.field.startswith(field), error
    assert str(path) in str(error) and field in str(error)
    assert "\n" not in str(error)


def test_bad_json_reports_line_and_column(tmp_path):
    path = tmp_path / "cams.json"
    path.write_text('{\n  "intrinsics": {},\n  "cameras": [,]\n}\n')
    with pytest.raises(InputError, match="line 3, column 15"):
        read_camera_file(path)


# These the schema can express; a file the reader refuses for them, the schema refuses too.
SCHEMA_SHOULD_REJECT = {
    "missing-intrinsics", "missing-cameras", "unknown-top-key", "intrinsics-unknown-key",
    "hfov-zero", "hfov-180", "hfov-string", "hfov-and-focal", "neither-hfov-nor-focal",
    "focal-zero", "width-zero", "width-fraction", "width-bool", "origin-lat", "origin-lon",
    "origin-alt-missing", "cameras-empty", "name-empty", "position-two", "position-four",
    "position-element-string", "pitch-string", "pitch-below", "pitch-above", "yaw-above",
    "role-unknown", "planned-no-step", "planned-no-fitness", "step-zero", "step-fraction",
    "step-null", "fitness-string", "origin-null", "top-level-list",
}


@pytest.mark.parametrize("case", [case for case in BAD_JSON if case[0] in SCHEMA_SHOULD_REJECT],
                         ids=lambda case: case[0])
def test_schema_agrees_with_the_reader(case):
    validator = jsonschema.Draft202012Validator(camera_file_schema())
    assert not validator.is_valid(json.loads(case[1]))


def test_schema_accepts_the_base_document():
    validator = jsonschema.Draft202012Validator(camera_file_schema())
    validator.validate(base_document())


# --- bad CSV input and file-level errors ----------------------------------------------------

HEADER = "name,x,y,z,pitch_deg,yaw_deg\n"
BAD_CSV = [
    ("empty-file", "", "header"),
    ("blank-lines", "\n\n", "header"),
    ("no-header", "c1,1,2,3,-90,0\n", "line 1"),
    ("short-header", "name,x,y,z\nc1,1,2,3\n", "line 1"),
    ("header-extra-column", HEADER.strip() + ",role\nc1,1,2,3,-90,0,initial\n", "line 1"),
    ("header-only", HEADER, "cameras"),
    ("too-few-cells", HEADER + "c1,1,2,3,-90\n", "line 2"),
    ("too-many-cells", HEADER + "c1,1,2,3,-90,0,7\n", "line 2"),
    ("not-a-number", HEADER + "c1,1,2,3,down,0\n", "line 2.pitch_deg"),
    ("empty-number", HEADER + "c1,1,,3,-90,0\n", "line 2.y"),
    ("nan", HEADER + "c1,nan,2,3,-90,0\n", "line 2.x"),
    ("infinity", HEADER + "c1,1,2,-inf,-90,0\n", "line 2.z"),
    ("pitch-range", HEADER + "c1,1,2,3,-95,0\n", "line 2.pitch_deg"),
    ("yaw-range", HEADER + "c1,1,2,3,-90,400\n", "line 2.yaw_deg"),
    ("empty-name", HEADER + ",1,2,3,-90,0\n", "line 2.name"),
    ("duplicate-name", HEADER + "c1,1,2,3,-90,0\nc1,1,2,4,-90,0\n", "line 3.name"),
    ("unclosed-quote", HEADER + '"c1,1,2,3,-90,0\n', "line"),
    ("not-utf8", (HEADER + "B\xe4ume,1,2,3,-90,0\n").encode("latin-1"), "file"),
]


@pytest.mark.parametrize(("content", "field"), [case[1:] for case in BAD_CSV],
                         ids=[case[0] for case in BAD_CSV])
def test_bad_csv_is_an_input_error_naming_file_and_field(tmp_path, content, field):
    path = write_content(tmp_path / "poses.csv", content)
    with pytest.raises(InputError) as info:
        read_camera_file(path, intrinsics=Intrinsics(640, 480, 500.0))
    error = info.value
    assert error.source == str(path)
    assert error.field.startswith(field), error
    assert str(path) in str(error) and field in str(error)


@pytest.mark.parametrize(("kwargs", "field"), [
    ({}, "intrinsics"),
    ({"intrinsics": (640, 480, 500.0)}, "intrinsics"),
    ({"intrinsics": Intrinsics(640, 480, 500.0), "role": "planned"}, "role"),
    ({"intrinsics": Intrinsics(640, 480, 500.0), "role": "survey"}, "role"),
])
def test_csv_reader_arguments(tmp_path, kwargs, field):
    path = tmp_path / "poses.csv"
    path.write_text(HEADER + "c1,1,2,3,-90,0\n")
    with pytest.raises(InputError) as info:
        read_camera_file(path, **kwargs)
    assert (info.value.source, info.value.field) == (str(path), field)
    assert "poses.csv" in str(info.value) and field in str(info.value)


def test_file_level_errors(tmp_path):
    with pytest.raises(InputError) as info:
        read_camera_file(tmp_path / "missing.json")
    assert info.value.field == "file" and "missing.json" in str(info.value)
    folder = tmp_path / "folder.json"
    folder.mkdir()
    with pytest.raises(InputError) as info:
        read_camera_file(folder)
    assert info.value.field == "file"
    for name in ("cams.yaml", "cams"):
        with pytest.raises(InputError) as info:
            read_camera_file(tmp_path / name)
        assert info.value.field == "suffix"
        with pytest.raises(InputError) as info:
            write_camera_file(tmp_path / name, awkward_file())
        assert info.value.field == "suffix"
    with pytest.raises(InputError) as info:
        write_camera_file(tmp_path / "no" / "such" / "dir.json", awkward_file())
    assert info.value.field == "file"
    with pytest.raises(InputError) as info:
        write_camera_file(tmp_path / "x.json", [awkward_file()])
    assert info.value.field == "camera_file"


def test_a_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "poses.csv"
    path.write_text("old\n")
    with pytest.raises(InputError):
        write_camera_file(path, awkward_file())  # per-camera intrinsics: CSV refuses
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["poses.csv"]


def test_byte_order_mark_is_tolerated(tmp_path):
    path = tmp_path / "cams.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(base_document()).encode())
    assert len(read_camera_file(path).cameras) == 2


def test_integral_floats_count_as_integers(tmp_path):
    # JSON Schema's "integer" accepts 640.0; so does the reader.
    document = base_document()
    document["intrinsics"]["width_px"] = 640.0
    document["cameras"][1]["step"] = 2.0
    path = tmp_path / "cams.json"
    path.write_text(json.dumps(document))
    cameras = read_camera_file(path)
    assert type(cameras.intrinsics.width_px) is int and cameras.cameras[1].step == 2


# --- fuzz -----------------------------------------------------------------------------------

FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])
VALID_JSON = json.dumps(base_document(), indent=2)
VALID_CSV = HEADER + "c1,1.5,2,3,-90,0\nc2,4,5,6,-45.25,359\n"

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
    | st.sampled_from([5e-324, -0.0, 1e308, 10 ** 400, 2 ** 63, 180, 361, "planned"]),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12)


def read_or_input_error(path: Path, **kwargs):
    """Read; any exception other than InputError fails the test."""
    try:
        return read_camera_file(path, **kwargs)
    except InputError as error:
        assert str(path) in str(error)
        return None


def mutate_bytes(data: bytes, edits) -> bytes:
    buffer = bytearray(data)
    for kind, position, value in edits:
        index = position % (len(buffer) + 1)
        if kind == 0:
            buffer[index:index + 1] = bytes([value])
        elif kind == 1:
            buffer.insert(index, value)
        else:
            del buffer[index:index + 1 + value % 8]
    return bytes(buffer)


EDITS = st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10_000), st.integers(0, 255)),
                 min_size=1, max_size=6)


@FUZZ
@given(data=st.binary(max_size=512), suffix=st.sampled_from([".json", ".csv"]))
def test_fuzz_arbitrary_bytes(tmp_path, data, suffix):
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(data)
    read_or_input_error(path, intrinsics=Intrinsics(64, 48, 40.0))


@FUZZ
@given(edits=EDITS, use_csv=st.booleans())
def test_fuzz_mutated_bytes_of_valid_files(tmp_path, edits, use_csv):
    path = tmp_path / ("fuzz.csv" if use_csv else "fuzz.json")
    path.write_bytes(mutate_bytes((VALID_CSV if use_csv else VALID_JSON).encode(), edits))
    read_or_input_error(path, intrinsics=Intrinsics(64, 48, 40.0))


def json_paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for key, child in value.items():
            yield from json_paths(child, (*prefix, key))
    elif isinstance(value, list):
        for index, child in enumerate(value):
            yield from json_paths(child, (*prefix, index))


ALL_PATHS = list(json_paths(base_document()))


@FUZZ
@given(path_index=st.integers(0, len(ALL_PATHS) - 1), replacement=json_values,
       delete=st.booleans())
def test_fuzz_structural_mutations_round_trip_or_fail_cleanly(tmp_path, path_index, replacement,
                                                              delete):
    document = base_document()
    keys = ALL_PATHS[path_index]
    if keys:
        target = document
        for key in keys[:-1]:
            target = target[key]
        if delete:
            del target[keys[-1]]
        else:
            target[keys[-1]] = replacement
    else:
        document = replacement
    path = tmp_path / "fuzz.json"
    path.write_text(json.dumps(document), encoding="utf-8")
    cameras = read_or_input_error(path)
    if cameras is not None:
        # Whatever the reader accepts, the writer writes and the reader reads back equal.
        out = tmp_path / "again.json"
        write_camera_file(out, cameras)
        assert read_camera_file(out) == cameras
