"""pose_angles_from_rotation: the exact inverse of rotation_cam_from_world, and roll."""

import math

import numpy as np
import pytest

from nbvplan.camera import (
    nearest_roll_free_pose,
    pose_angles_from_rotation,
    rotation_cam_from_world,
)
from nbvplan.errors import InputError


def rotation(pitch_deg: float, yaw_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    r = math.radians(roll_deg)
    about_optical_axis = np.array([[math.cos(r), math.sin(r), 0.0],
                                   [-math.sin(r), math.cos(r), 0.0], [0.0, 0.0, 1.0]])
    return about_optical_axis @ rotation_cam_from_world(math.radians(pitch_deg),
                                                        math.radians(yaw_deg))


def test_inverts_rotation_cam_from_world_over_the_whole_range():
    rng = np.random.default_rng(3)
    pitches = np.concatenate([[-90.0, -89.999, -45.0, 0.0, 30.0, 90.0], rng.uniform(-90, 90, 200)])
    yaws = np.concatenate([[0.0, 90.0, -90.0, 180.0, -179.5, 12.5], rng.uniform(-180, 180, 200)])
    for pitch, yaw in zip(pitches, yaws, strict=True):
        got_pitch, got_yaw, got_roll = pose_angles_from_rotation(rotation(pitch, yaw))
        assert got_pitch == pytest.approx(pitch, abs=1e-9)
        assert math.remainder(got_yaw - yaw, 360.0) == pytest.approx(0.0, abs=1e-9)
        assert got_roll == pytest.approx(0.0, abs=1e-9)
        assert -180.0 < got_yaw <= 180.0


def test_yaw_beyond_a_half_turn_comes_back_folded():
    assert pose_angles_from_rotation(rotation(-30.0, 270.0))[1] == pytest.approx(-90.0)
    assert pose_angles_from_rotation(rotation(-30.0, -180.0))[1] == pytest.approx(180.0)


def test_nadir_yaw_zero_has_image_up_north_and_pitch_minus_45_yaw_90_looks_east_and_down():
    nadir = rotation(-90.0, 0.0)
    assert -nadir[1] == pytest.approx([0.0, 1.0, 0.0])  # image up (-y) is north
    assert nadir[2] == pytest.approx([0.0, 0.0, -1.0])
    assert pose_angles_from_rotation(nadir) == pytest.approx((-90.0, 0.0, 0.0), abs=1e-12)
    oblique = rotation(-45.0, 90.0)
    assert oblique[2] == pytest.approx([math.sqrt(0.5), 0.0, -math.sqrt(0.5)])
    assert pose_angles_from_rotation(oblique) == pytest.approx((-45.0, 90.0, 0.0))


@pytest.mark.parametrize("pitch, yaw, roll", [(-45.0, 90.0, 10.0), (-60.0, -30.0, -3.5),
                                              (0.0, 135.0, 170.0), (20.0, 0.0, -90.0)])
def test_roll_about_the_optical_axis_is_recovered(pitch, yaw, roll):
    got = pose_angles_from_rotation(rotation(pitch, yaw, roll))
    assert got == pytest.approx((pitch, yaw, roll), abs=1e-9)


def test_positive_roll_turns_the_right_edge_down():
    right_axis = rotation(-30.0, 0.0, 5.0)[0]
    assert right_axis[2] < 0


def test_straight_down_turns_roll_into_yaw():
    """At nadir yaw and roll turn the image about the same axis: all of it is yaw."""
    rolled = rotation(-90.0, 30.0, 20.0)
    pitch, yaw, roll = pose_angles_from_rotation(rolled)
    assert (pitch, yaw, roll) == pytest.approx((-90.0, 50.0, 0.0), abs=1e-9)
    assert rotation(pitch, yaw) == pytest.approx(rolled, abs=1e-12)


@pytest.mark.parametrize("matrix", [2.0 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.eye(4),
                                    np.full((3, 3), np.nan), [[1, 0], [0, 1]]])
def test_refuses_what_is_not_a_rotation(matrix):
    with pytest.raises(InputError, match="rotation_cam_from_world"):
        pose_angles_from_rotation(matrix)


def test_nearest_roll_free_pose_is_exact_for_roll_free_rotations():
    rng = np.random.default_rng(8)
    for pitch, yaw in zip(np.r_[-90.0, 90.0, -89.9999, 0.0, rng.uniform(-90, 90, 100)],
                          np.r_[0.0, 45.0, 10.0, 180.0, rng.uniform(-180, 180, 100)],
                          strict=True):
        got_pitch, got_yaw, turn = nearest_roll_free_pose(rotation(pitch, yaw))
        assert got_pitch == pytest.approx(pitch, abs=1e-9)
        assert math.remainder(got_yaw - yaw, 360.0) == pytest.approx(0.0, abs=1e-9)
        assert turn == pytest.approx(0.0, abs=1e-9)


def test_nearest_roll_free_pose_keeps_a_tilted_nadir_photos_image_orientation():
    """Exact decomposition puts the yaw where the 0.3 degree tilt points and rolls back."""
    tilt = 0.3
    tilted = rotation(-90.0 + tilt, 120.0, -90.0) @ np.eye(3)
    exact_pitch, exact_yaw, exact_roll = pose_angles_from_rotation(tilted)
    assert abs(exact_roll) == pytest.approx(90.0)
    pitch, yaw, turn = nearest_roll_free_pose(tilted)
    assert pitch == pytest.approx(-90.0, abs=1e-9)
    image_up = -tilted[1]
    assert yaw == pytest.approx(math.degrees(math.atan2(image_up[0], image_up[1])), abs=1e-3)
    assert turn == pytest.approx(tilt, abs=1e-6)


def test_nearest_roll_free_pose_is_no_farther_than_dropping_the_roll():
    for pitch, yaw, roll in [(-45.0, 90.0, 7.0), (-10.0, -60.0, -20.0), (-80.0, 0.0, 45.0)]:
        _, _, turn = nearest_roll_free_pose(rotation(pitch, yaw, roll))
        assert 0.0 < turn <= abs(roll) + 1e-9
