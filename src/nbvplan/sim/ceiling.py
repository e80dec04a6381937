"""What any safe pose could see: the ceiling of a forest, the oracle, the informed reference.

A study that only compares methods with one another cannot say how much is left to find. Per
forest, from one set of N seeded poses, the same for every method:

- **the poses**: uniform over the pose box (x, y), their height uniform from export's lowest
  height above the ground up to the top of the planner's band there, any pitch the gimbal
  allows and any heading; kept only where they pass export's clearance on the *true* forest
  (the exact distance to every face, :func:`nbvplan.flight.mesh_distance_m`, and the height
  above the surface beneath): the drone can fly each of them. They reach lower than the
  planner's band, down among the trunks where the forest leaves 3 m: what is reachable at all,
  not what a planner may choose.
- **the ceiling**: the targets that the initial cameras or any of the poses see (at each
  detection criterion of the study);
- **the oracle** at N views: the best N of the poses chosen greedily by someone who knows
  where the targets are (each pick the pose that detects most targets not yet detected);
- **the informed reference** at N views: a greedy over the same poses on the true forest that
  knows where people are likely to lie (the study's own placement of targets, drawn afresh
  several times: :func:`nbvplan.sim.forest.redraw_targets`) but not where these ones lie; its
  picks are then judged on the real targets like any method's views.

Cost: one detection of every target from every pose (:func:`nbvplan.sim.render.detect_targets`,
box-limited), about 2 s per 56 views of a default forest on one core, so some 110 s per
forest at N = 3 000, plus the redrawn targets' detections at a quarter of the pixels. It is
reported apart from the study's time (``--ceiling N``).

Pure core: a forest, cameras and arrays in, counts out.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nbvplan.camera import Camera, Intrinsics
from nbvplan.checks import check_integer, check_interval, check_number
from nbvplan.flight import SafetyConfig, flyable_points
from nbvplan.optimize import SearchBounds
from nbvplan.sim.forest import Forest, redraw_targets
from nbvplan.sim.render import detect_targets

MIN_CEILING_POSES = 3000
"""The fewest poses a ceiling is read from (the issue's floor: fewer leave it noisy)."""
GIMBAL_PITCH_RANGE_DEG = (-90.0, 0.0)
"""Any pitch a survey gimbal takes below the horizon (a view above it sees no ground)."""
_SAFETY = SafetyConfig()


@dataclass(frozen=True)
class CeilingConfig:
    """How the ceiling's poses are drawn and the informed reference informed."""

    n_poses: int = MIN_CEILING_POSES
    """Safe poses to read the ceiling from (the study asks for at least
    :data:`MIN_CEILING_POSES`; fewer serve tests)."""
    pitch_range_deg: tuple[float, float] = GIMBAL_PITCH_RANGE_DEG
    """Pitch range of the poses, degrees."""
    clearance_m: float = _SAFETY.clearance_m
    """Export's exact distance every pose keeps from every face of the true forest, metres."""
    min_agl_m: float = _SAFETY.min_agl_m
    """Export's lowest height above the surface beneath, metres."""
    informed_draws: int = 4
    """Times the study's target placement is drawn afresh for the informed reference."""
    informed_scale: float = 0.5
    """Resolution (of the study's) at which the informed reference scores the redrawn
    targets: its knowledge, not its judgement, which is at the study's own resolution."""

    def __post_init__(self) -> None:
        check_integer("n_poses", self.n_poses, 1, 1_000_000)
        object.__setattr__(self, "pitch_range_deg", check_interval(
            "pitch_range_deg", self.pitch_range_deg, -90.0, 90.0))
        check_number("clearance_m", self.clearance_m, 0.0, 100.0, low_open=True)
        check_number("min_agl_m", self.min_agl_m, 0.0, 500.0)
        check_integer("informed_draws", self.informed_draws, 1, 100)
        check_number("informed_scale", self.informed_scale, 0.0, 1.0, low_open=True)


@dataclass(frozen=True)
class CeilingResult:
    """One forest's ceiling, oracle and informed reference, per detection criterion."""

    n_poses: int
    """Safe poses drawn."""
    n_drawn: int
    """Poses drawn in all to find them (the others failed the clearance)."""
    ceiling: dict[int, int]
    """Per detection extent E (pixels): targets seen by the initial cameras or any pose."""
    oracle: dict[int, tuple[int, ...]]
    """Per E: targets seen after the initial cameras and the oracle's first 0..V picks."""
    informed: dict[int, tuple[int, ...]]
    """Per E: the same for the informed reference's picks."""
    seconds: float
    """Wall time of the whole ceiling, seconds."""


def safe_poses(forest: Forest, bounds: SearchBounds, n: int, intrinsics: Intrinsics,
               rng: np.random.Generator, config: CeilingConfig) -> tuple[list[Camera], int]:
    """``n`` poses export could fly over the true forest (see the module docstring), and how
    many were drawn to find them.

    Raises
    ------
    ValueError
        When fewer than one in fifty draws passes (the pose box lies mostly inside the mesh).
    """
    scene = forest.scene
    kept: list[np.ndarray] = []
    drawn = 0
    batch = max(256, n)
    while sum(len(k) for k in kept) < n:
        if drawn > 50 * n:
            raise ValueError(f"only {sum(len(k) for k in kept)} of {drawn} poses passed the "
                             "clearance: the pose box lies inside the forest")
        genes = bounds.repair(bounds.sample(batch, rng))
        xy = genes[:, :2]
        ground = forest.terrain.height_m(xy)
        _, top = bounds.band_at_m(xy)
        low = ground + config.min_agl_m
        z = low + rng.uniform(0.0, 1.0, batch) * np.maximum(top - low, 0.0)
        pitch = rng.uniform(*config.pitch_range_deg, batch)
        yaw = rng.uniform(0.0, 360.0, batch)
        points = np.column_stack([xy, z])
        drawn += batch
        ok = flyable_points(scene, points, SafetyConfig(clearance_m=config.clearance_m,
                                                        min_agl_m=config.min_agl_m))
        kept.append(np.column_stack([points[ok], pitch[ok], yaw[ok]]))
    poses = np.vstack(kept)[:n]
    return ([Camera(p[:3], p[3], p[4], intrinsics, name=f"pose_{i + 1:05d}")
             for i, p in enumerate(poses)], drawn)


def greedy_picks(detected: np.ndarray, already: np.ndarray, k: int,
                 weights: np.ndarray | None = None) -> list[int]:
    """Up to ``k`` rows of ``detected`` chosen greedily: each the row whose columns not yet
    covered (by ``already`` or earlier picks) weigh most (ties: the lowest row); stops early
    when nothing is left to gain.

    Parameters
    ----------
    detected : (P, T) bool: pose p detects target t
    already : (T,) bool: targets covered before the first pick
    k : most picks
    weights : (T,) float >= 0, optional: each target's worth (default 1)
    """
    detected = np.asarray(detected, dtype=bool)
    weights = np.ones(detected.shape[1]) if weights is None else np.asarray(weights, float)
    covered = np.asarray(already, dtype=bool).copy()
    picks: list[int] = []
    for _ in range(k):
        gain = detected[:, ~covered].astype(np.float64) @ weights[~covered]
        best = int(np.argmax(gain))
        if gain[best] <= 0:
            break
        picks.append(best)
        covered |= detected[best]
    return picks


def counts_after(detected: np.ndarray, already: np.ndarray, picks: Sequence[int],
                 views: int) -> tuple[int, ...]:
    """Targets covered after 0..``views`` of ``picks`` (the count stays once picks run out)."""
    covered = np.asarray(already, dtype=bool).copy()
    counts = [int(covered.sum())]
    for n in range(views):
        if n < len(picks):
            covered |= detected[picks[n]]
        counts.append(int(covered.sum()))
    return tuple(counts)


def forest_ceiling(forest: Forest, initial: Sequence[Camera], bounds: SearchBounds,
                   intrinsics: Intrinsics, views: int, extents_px: Sequence[int],
                   rng: np.random.Generator, config: CeilingConfig | None = None,
                   resolution_scale: float = 1.0) -> CeilingResult:
    """The ceiling, the oracle and the informed reference of one forest (module docstring).

    Parameters
    ----------
    forest : the true forest and its targets
    initial : the cameras already flown (the nadir grid)
    bounds : the planner's pose box on the true forest (its band's top caps the poses)
    intrinsics : the study's camera
    views : the study's N: the oracle and the informed reference pick up to this many
    extents_px : the study's detection criteria (pixels along a target's longest extent)
    rng : the only randomness (poses, then the redrawn targets)
    resolution_scale : the study's render resolution
    """
    start = time.perf_counter()
    config = config or CeilingConfig()
    pose_rng, target_rng = rng.spawn(2)
    poses, drawn = safe_poses(forest, bounds, config.n_poses, intrinsics, pose_rng, config)
    _, initial_extents = detect_targets(forest, initial, resolution_scale, with_extents=True)
    _, extents = detect_targets(forest, poses, resolution_scale, with_extents=True)
    informed_order = greedy_picks(*informed_knowledge(forest, initial, poses, target_rng,
                                                      config, resolution_scale,
                                                      min(extents_px)), views)
    ceiling, oracle, informed = {}, {}, {}
    for extent in extents_px:
        already = initial_extents.max(axis=0, initial=0.0) >= extent
        detected = extents >= extent
        ceiling[int(extent)] = int((already | detected.any(axis=0)).sum())
        oracle[int(extent)] = counts_after(detected, already,
                                           greedy_picks(detected, already, views), views)
        informed[int(extent)] = counts_after(detected, already, informed_order, views)
    return CeilingResult(n_poses=len(poses), n_drawn=drawn, ceiling=ceiling, oracle=oracle,
                         informed=informed, seconds=time.perf_counter() - start)


def informed_knowledge(forest: Forest, initial: Sequence[Camera], poses: Sequence[Camera],
                       rng: np.random.Generator, config: CeilingConfig,
                       resolution_scale: float, extent_px: int
                       ) -> tuple[np.ndarray, np.ndarray]:
    """What the informed reference knows: over ``informed_draws`` redrawings of the targets,
    at ``extent_px`` and ``informed_scale`` of the study's resolution, (P, D x T) bool, which
    redrawn target each pose detects, and (D x T,) bool, which the initial cameras already
    detect. Its picks are :func:`greedy_picks` on them: the expected count of targets newly
    detected (each redrawn target weighs 1 / draws)."""
    scale = resolution_scale * config.informed_scale
    # The criterion in the coarser render's pixels: extents shrink with the resolution.
    threshold = extent_px * config.informed_scale
    blocks, already = [], []
    for draw_rng in rng.spawn(config.informed_draws):
        alternative = redraw_targets(forest, draw_rng)
        _, first = detect_targets(alternative, initial, scale, with_extents=True)
        _, seen = detect_targets(alternative, poses, scale, with_extents=True)
        blocks.append(seen >= threshold)
        already.append(first.max(axis=0, initial=0.0) >= threshold)
    return np.hstack(blocks), np.concatenate(already)


__all__ = ["CeilingConfig", "CeilingResult", "MIN_CEILING_POSES", "counts_after",
           "forest_ceiling", "greedy_picks", "informed_knowledge", "safe_poses"]
