"""Same inputs and seed, same plan: with 1 thread or 2, and at UTM-sized coordinates."""

import numpy as np
import pytest
from conftest import FAST, K, run, write_toy_inputs

from nbvplan.io.cameras import read_camera_file


def write_inputs(folder, offset):
    return write_toy_inputs(folder, offset, intrinsics=K)


def planned(path):
    return [r.camera for r in read_camera_file(path).cameras if r.role == "planned"]


@pytest.mark.parametrize("exact", [False, True], ids=["default", "exact"])
def test_one_thread_or_two_give_the_same_plan_file(tmp_path, exact):
    mesh, cams = write_inputs(tmp_path / "in", (0.0, 0.0, 0.0))
    files = []
    for threads in (1, 2):
        out = tmp_path / f"t{threads}"
        result = run("plan", mesh, "--cameras", cams, "--views", 3, "--threads", threads,
                     "--seed", 5, "--out", out, *FAST, *(["--exact"] if exact else []))
        assert result.exit_code == 0, result.output
        files.append((out / "plan.json").read_bytes())
    assert files[0] == files[1]


def test_utm_sized_coordinates_give_the_same_plan_shifted(tmp_path):
    offset = np.array([5.0e6, 5.0e6, 300.0])  # double-precision PLY, 5000 km from the origin
    plans = []
    for name, shift in (("near", np.zeros(3)), ("far", offset)):
        mesh, cams = write_inputs(tmp_path / name, shift)
        out = tmp_path / f"{name}-plan"
        result = run("plan", mesh, "--cameras", cams, "--views", 3, "--seed", 2, "--out", out,
                     *FAST)
        assert result.exit_code == 0, result.output
        plans.append(planned(out / "plan.json"))
    for near, far in zip(*plans, strict=True):
        np.testing.assert_allclose(np.subtract(far.position_m, offset), near.position_m,
                                   atol=1e-3)
        assert abs(far.pitch_deg - near.pitch_deg) < 0.01
        assert abs((far.yaw_deg - near.yaw_deg + 180) % 360 - 180) < 0.01
