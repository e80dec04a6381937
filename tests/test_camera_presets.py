"""Drone camera presets: published diagonal fields of view as horizontal ones, the list."""

import math

import pytest
from conftest import run

from nbvplan.camera_presets import PRESETS, camera_preset
from nbvplan.errors import InputError


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_the_diagonal_of_the_intrinsics_is_the_published_fov(name):
    preset = PRESETS[name]
    k = preset.intrinsics()
    assert (k.width_px, k.height_px) == (preset.width_px, preset.height_px)
    half_diagonal_px = math.hypot(k.width_px, k.height_px) / 2.0
    diagonal_deg = math.degrees(2.0 * math.atan(half_diagonal_px / k.focal_px))
    assert diagonal_deg == pytest.approx(preset.diagonal_fov_deg, abs=1e-9)
    assert k.hfov_deg == pytest.approx(preset.horizontal_fov_deg, abs=1e-9)
    assert k.hfov_deg < preset.diagonal_fov_deg


def test_a_known_conversion_and_the_thermal_sensors():
    # 640 x 512 at 61 degrees diagonal: tan(h/2) = tan(30.5 deg) * 640 / hypot(640, 512).
    assert PRESETS["m30t-thermal"].horizontal_fov_deg == pytest.approx(49.40, abs=0.01)
    thermal = [p for p in PRESETS.values() if p.thermal]
    assert {p.name for p in thermal} == {"m3t-thermal", "m30t-thermal", "h20t-thermal"}
    assert all((p.width_px, p.height_px) == (640, 512) for p in thermal)


def test_unknown_preset():
    with pytest.raises(InputError, match="m30t-thermal"):
        camera_preset("phantom")


def test_presets_command_lists_every_preset():
    result = run("cameras", "presets")
    assert result.exit_code == 0, result.output
    for name in PRESETS:
        assert name in result.output


def test_plan_with_a_thermal_preset_plans_thermal_photos(inputs, tmp_path):
    mesh, cams = inputs
    out = tmp_path / "plan"
    result = run("plan", mesh, "--cameras", cams, "--camera", "m30t-thermal", "--views", 1,
                 "--population", 6, "--generations", 1, "--out", out)
    assert result.exit_code == 0, result.output
    from nbvplan.io.cameras import read_camera_file

    planned = [r.camera for r in read_camera_file(out / "plan.json").cameras
               if r.role == "planned"]
    k = planned[0].intrinsics
    assert (k.width_px, k.height_px) == (640, 512)
    assert k.hfov_deg == pytest.approx(PRESETS["m30t-thermal"].horizontal_fov_deg)
    bad = run("plan", mesh, "--cameras", cams, "--camera", "phantom", "--out", tmp_path / "b")
    assert bad.exit_code == 2 and "--camera" in bad.output
