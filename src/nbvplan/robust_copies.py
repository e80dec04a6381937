"""The robust search's perturbed copies (``PlannerConfig.robust``): :class:`PerturbedCopies`,
the K pose errors every candidate of one view is scored under, and :func:`robust_scores`, a
candidate's mean score over them. The pose-error model is :mod:`nbvplan.pose_noise`'s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from nbvplan.camera import Camera
from nbvplan.planner_config import PlannerConfig
from nbvplan.pose_noise import perturb, perturbed_poses


@dataclass(frozen=True)
class PerturbedCopies:
    """The perturbed copies every candidate of one view is scored on (common random numbers:
    the same K pose errors for every candidate, so candidates are compared under the same
    errors, not under different luck).

    A batch of P candidates becomes P * K poses, candidate-major (row ``p * K + k`` is
    candidate p under error k), scored in one batch; :meth:`mean` folds the scores back.
    """

    noise: np.ndarray
    """(K, 5) standard normal draws: x, y, z, pitch, yaw (see :mod:`nbvplan.pose_noise`)."""
    sigma_m: float
    sigma_deg: float

    @classmethod
    def for_view(cls, config: PlannerConfig, rng: np.random.Generator
                 ) -> PerturbedCopies | None:
        """This view's copies (None without ``config.robust``).

        Drawn from a stream jumped far ahead of ``rng``'s current state, so ``rng`` itself is
        not advanced: the search draws what it would draw without ``robust`` (with zero sigma
        the plan is the plain plan), and a run resumed with ``rng`` restored after the last
        finished view draws the same copies.
        """
        if config.robust is None:
            return None
        jumped = getattr(rng.bit_generator, "jumped", None)
        stream = rng if jumped is None else np.random.Generator(jumped())
        return cls(stream.standard_normal((config.robust_copies, 5)), *config.robust)

    @property
    def n_copies(self) -> int:
        return len(self.noise)

    def poses(self, positions_m: np.ndarray, pitch_deg: np.ndarray, yaw_deg: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(P * K, 3) positions, (P * K,) pitch and yaw of the copies of P poses (arrays as
        :func:`nbvplan.pose_noise.perturb` takes them)."""
        k = self.n_copies
        return perturb(np.repeat(positions_m, k, axis=0), np.repeat(pitch_deg, k),
                       np.repeat(yaw_deg, k), np.tile(self.noise, (len(positions_m), 1)),
                       self.sigma_m, self.sigma_deg)

    def cameras(self, cameras: Sequence[Camera]) -> list[Camera]:
        """The P * K copies of P cameras."""
        repeated = [camera for camera in cameras for _ in range(self.n_copies)]
        return perturbed_poses(repeated, np.tile(self.noise, (len(cameras), 1)),
                               self.sigma_m, self.sigma_deg)

    def mean(self, scores: np.ndarray) -> np.ndarray:
        """(P,) mean over each candidate's copies of (P * K,) scores."""
        scores = np.asarray(scores, dtype=np.float64).reshape(-1, self.n_copies)
        # The mean as the first copy plus the mean deviation from it: copies that all score the
        # same (zero sigma) give that score exactly, bit for bit, so such a plan is the plain
        # plan.
        return scores[:, 0] + (scores - scores[:, :1]).mean(axis=1)


def robust_scores(score: Callable[[list[Camera]], np.ndarray], cameras: Sequence[Camera],
                  copies: PerturbedCopies | None) -> np.ndarray:
    """(P,) ``score`` of each camera, or, with ``copies``, its mean over the copies (one
    ``score`` call for all of them)."""
    if copies is None:
        return np.asarray(score(list(cameras)), dtype=np.float64)
    return copies.mean(score(copies.cameras(cameras)))



__all__ = ["PerturbedCopies", "robust_scores"]
