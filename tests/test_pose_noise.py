"""The pose-error model the study and the robust planner share."""

import numpy as np
import pytest

from nbvplan.camera import Camera
from nbvplan.errors import InputError
from nbvplan.pose_noise import check_pose_noise, perturb, perturbed_poses
from nbvplan.sim.forest import default_intrinsics


def test_pose_noise_model():
    k = default_intrinsics()
    cameras = [Camera((1.0, 2.0, 30.0), -60.0, 350.0, k, name="a"),
               Camera((5.0, 5.0, 30.0), -89.0, 10.0, k, name="b")]
    assert perturbed_poses(cameras, np.zeros((2, 5)), 2.0, 1.5) == cameras
    noise = np.array([[1.0, -1.0, 1.0, 1.0, 20.0], [0.0, 0.0, 0.0, 5.0, 0.0]])
    a, b = perturbed_poses(cameras, noise, 2.0, 1.5)
    np.testing.assert_allclose(a.position_m, (3.0, 0.0, 31.0))   # z: half the sigma
    assert a.pitch_deg == pytest.approx(-58.5) and a.yaw_deg == pytest.approx(20.0)
    assert b.pitch_deg == -81.5 and b.name == "b"
    assert perturbed_poses(cameras[1:], np.array([[0, 0, 0, -9.0, 0]]), 1.0, 1.0)[0] \
        .pitch_deg == -90.0                                     # clipped
    assert perturbed_poses([], np.zeros((0, 5)), 1.0, 1.0) == []


def test_array_and_camera_forms_agree():
    k = default_intrinsics()
    rng = np.random.default_rng(3)
    positions = rng.uniform(-10, 10, (6, 3))
    pitch, yaw = rng.uniform(-90, -20, 6), rng.uniform(0, 360, 6)
    noise = rng.standard_normal((6, 5))
    flown_p, flown_pitch, flown_yaw = perturb(positions, pitch, yaw, noise, 2.0, 1.5)
    cameras = perturbed_poses([Camera(p, a, b, k) for p, a, b in
                               zip(positions, pitch, yaw, strict=True)],
                              noise, 2.0, 1.5)
    assert np.array_equal(flown_p, [c.position_m for c in cameras])
    assert np.array_equal(flown_pitch, [c.pitch_deg for c in cameras])
    assert np.array_equal(flown_yaw, [c.yaw_deg for c in cameras])
    assert np.all((flown_yaw >= 0) & (flown_yaw < 360))


@pytest.mark.parametrize("value", [(-1.0, 1.0), (1.0, float("nan")), (1.0,), (1.0, 2.0, 3.0),
                                   (1.0, 1e6)])
def test_bad_noise_is_refused(value):
    with pytest.raises(InputError, match="robust"):
        check_pose_noise("robust", value)
