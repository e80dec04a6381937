"""The pose-error model: where a drone told to fly a pose takes its photo.

A consumer drone misses its commanded pose by about 1 to 3 m horizontally (GNSS) and 1 to 2
degrees of gimbal angle. The model: independent Gaussian errors of ``sigma_m`` along x and y,
``VERTICAL_NOISE_SHARE * sigma_m`` along z, and ``sigma_deg`` on the gimbal pitch and on the
heading; roll stays 0, the pitch is clipped to the gimbal's [-90, 90] degrees and the heading
wraps to [0, 360). Positions are not clipped to any altitude band or safety floor: a pose
below the band is what the drone would fly (at the default 5 m of clearance, 3 standard
deviations of z error at 2 m are 3 m).

One model serves both users: the study judges planned views as flown with it
(:mod:`nbvplan.sim.study`, ``StudyConfig.pose_noise``) and the planner scores candidates on
perturbed copies with it (``PlannerConfig.robust``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from nbvplan.camera import Camera
from nbvplan.checks import check_numbers

VERTICAL_NOISE_SHARE = 0.5
"""The vertical position error's standard deviation as a share of the horizontal one: a
barometer holds height better than GNSS holds position."""

MAX_SIGMA = 100.0
"""Largest accepted standard deviation (metres or degrees): beyond it is a unit mistake."""


def check_pose_noise(field: str, value: object) -> tuple[float, float]:
    """``(sigma_m, sigma_deg)`` as two floats in [0, ``MAX_SIGMA``] (InputError naming
    ``field`` otherwise)."""
    sigma_m, sigma_deg = check_numbers(field, value, 2, 0.0, MAX_SIGMA)
    return sigma_m, sigma_deg


def perturb(positions_m: np.ndarray, pitch_deg: np.ndarray, yaw_deg: np.ndarray,
            noise: np.ndarray, sigma_m: float, sigma_deg: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The poses flown when told N poses (arrays in, arrays out).

    Parameters
    ----------
    positions_m : (N, 3) float64 commanded camera centres, metres, world frame
    pitch_deg, yaw_deg : (N,) float64 commanded gimbal pitch and heading, degrees
    noise : (N, 5) standard normal draws, one row per pose: x, y, z, pitch, yaw
    sigma_m, sigma_deg : the model's horizontal and angular standard deviations

    Returns
    -------
    (N, 3) positions, (N,) pitch in [-90, 90] and (N,) yaw in [0, 360), as flown.
    """
    noise = np.asarray(noise, dtype=np.float64)
    offsets = np.column_stack([noise[:, 0], noise[:, 1], VERTICAL_NOISE_SHARE * noise[:, 2]])
    positions = np.asarray(positions_m, dtype=np.float64) + offsets * sigma_m
    pitch = np.clip(np.asarray(pitch_deg, dtype=np.float64) + sigma_deg * noise[:, 3],
                    -90.0, 90.0)
    yaw = (np.asarray(yaw_deg, dtype=np.float64) + sigma_deg * noise[:, 4]) % 360.0
    return positions, pitch, yaw


def perturbed_poses(cameras: Sequence[Camera], noise: np.ndarray, sigma_m: float,
                    sigma_deg: float) -> list[Camera]:
    """The cameras a drone flies when told ``cameras`` (:func:`perturb`; names and intrinsics
    kept).

    Parameters
    ----------
    noise : (>= len(cameras), 5) standard normal draws, one row per camera: x, y, z, pitch,
        yaw (rows beyond the cameras are unused)
    """
    cameras = list(cameras)
    if not cameras:
        return []
    positions, pitch, yaw = perturb(np.array([c.position_m for c in cameras]),
                                    np.array([c.pitch_deg for c in cameras]),
                                    np.array([c.yaw_deg for c in cameras]),
                                    np.asarray(noise)[:len(cameras)], sigma_m, sigma_deg)
    return [Camera(p, float(a), float(b), c.intrinsics, c.name)
            for c, p, a, b in zip(cameras, positions, pitch, yaw, strict=True)]


__all__ = ["VERTICAL_NOISE_SHARE", "check_pose_noise", "perturb", "perturbed_poses"]
