"""The evolutionary search's scoring: how :func:`nbvplan.planner.plan_views` scores candidate
poses and picks each view.

Two scorers, one chosen per plan: :class:`ExactScorer` (exact ray queries to every vertex of
the region of interest, the reference path) and :class:`SampledScorer` (the scene's depth table
on a :func:`stratified_sample` of the region, :mod:`nbvplan.table_scoring`, with the best few
candidates re-scored by rays to the sample and then exactly). Each scores a batch of genes
(:meth:`~SampledScorer.scores`), runs one view's search and picks its pose
(:meth:`~SampledScorer.choose`: a :class:`Choice`), and builds the plan of its kind. With the
robust search's copies (:mod:`nbvplan.robust_copies`) every score is the mean over them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from nbvplan.camera import Camera, Intrinsics, rotation_cam_from_world
from nbvplan.greedy_state import GreedyState
from nbvplan.optimize import GenerationStats, SearchBounds, evolve
from nbvplan.planner_config import Plan
from nbvplan.robust_copies import PerturbedCopies, robust_scores
from nbvplan.table_scoring import Workspace, table_fitness_poses
from nbvplan.visibility import DEFAULT_TABLE_GRID, VertexVisibility

OnGeneration = Callable[[GenerationStats], None] | None


@dataclass(frozen=True)
class Choice:
    """The pose one view's search chose, and what the search already knows of it."""

    genes: tuple[float, ...]
    """(x, y, altitude, pitch, yaw) of the pose, in the search's pose box."""
    history: tuple[GenerationStats, ...]
    n_evaluations: int
    """Candidate poses scored, re-scores included."""
    fitness: float | None = None
    """The pose's own exact fitness; None: not scored yet (with copies)."""
    robust_fitness: float | None = None
    """With copies: the exact mean over them the pose was chosen by; None without."""
    seen: np.ndarray | None = None
    """The region's vertices the pose sees, where the search found them; None: not yet."""


def stratified_sample(visibility: VertexVisibility, size: int) -> np.ndarray:
    """(n,) int64 sorted subset indices: ``size`` vertices spread evenly over space.

    Every k-th vertex in the cell order of ``visibility`` (cells of ``CELL_SIZE_M``, ordered
    by position), so each region keeps its share; deterministic. All vertices when ``size``
    is 0 or not smaller than the subset.
    """
    n = visibility.n_points
    if size == 0 or size >= n:
        return np.arange(n)
    rows = (np.arange(size) * (n / size)).astype(np.int64)
    return np.sort(visibility.sorted_subset_index[rows])



def cameras_of(genes: np.ndarray, intrinsics: Intrinsics,
               bounds: SearchBounds | None = None) -> list[Camera]:
    """The cameras of (P, 5) gene vectors (x, y, altitude, pitch, yaw); the altitude is z
    unless ``bounds`` has a terrain-following band."""
    genes = np.asarray(genes, dtype=np.float64).reshape(-1, 5)
    positions = genes[:, :3] if bounds is None else bounds.positions_m(genes)
    return [Camera(p, g[3], g[4], intrinsics) for p, g in zip(positions, genes, strict=True)]



class ExactScorer:
    """Scores candidates with exact ray queries to every vertex of the region (the reference
    path, ``PlannerConfig.exact``): the search's best score is the placed view's."""

    search = "exact"

    def __init__(self, state: GreedyState):
        self.state = state

    def scores(self, genes: np.ndarray, bounds: SearchBounds, intrinsics: Intrinsics,
               copies: PerturbedCopies | None = None) -> np.ndarray:
        """(P,) exact fitness of the poses ``genes`` ((P, 5)) in ``bounds``; with ``copies``,
        the mean over their perturbed copies."""
        return robust_scores(self.state.score_poses, cameras_of(genes, intrinsics, bounds),
                             copies)

    def choose(self, bounds: SearchBounds, intrinsics: Intrinsics, rng: np.random.Generator,
               copies: PerturbedCopies | None, on_generation: OnGeneration = None) -> Choice:
        """One view's evolutionary search; its best pose, whose score is exact: the pose's own
        fitness, or with ``copies`` the mean over them."""
        result = evolve(lambda genes: self.scores(genes, bounds, intrinsics, copies), bounds,
                        self.state.config.evolution, rng, on_generation)
        known = ({"fitness": result.fitness} if copies is None
                 else {"robust_fitness": result.fitness})
        return Choice(result.genes, result.history, result.n_evaluations, **known)

    def plan(self, bounds: SearchBounds) -> Plan:
        return self.state.plan(bounds)


class SampledScorer:
    """Scores candidates on a stratified sample of the ROI, from the scene's depth table.

    The estimate is the fitness of a candidate that sees nothing plus the sampled gain scaled
    by ``n_roi / n_sample``, so it is on the scale of the exact fitness (the EA's history stays
    comparable) while costing a fraction of it. The table answers for a camera anywhere, so
    this holds for every pose box.
    """

    def __init__(self, state: GreedyState, table_grid: int = DEFAULT_TABLE_GRID):
        config = state.config
        self.state = state
        self.table_grid = table_grid
        full = state.visibility
        self.sample = stratified_sample(full, config.search_vertices)
        self.visibility = (full if len(self.sample) == full.n_points else
                           VertexVisibility(full.scene, full.vertex_ids[self.sample],
                                            config.segment_epsilon, config.n_threads,
                                            config.max_gsd_m))
        self.scale = full.n_points / max(len(self.sample), 1)
        # Index into the coverage state of each sampled vertex, in the sample's cell order.
        self.state_index = self.sample[self.visibility.sorted_subset_index]
        self.table = self.visibility.depth_table(table_grid)
        self.table_rows = self.table.rows(self.visibility.sorted_vertex_ids)
        self.workspace: Workspace = {}
        from nbvplan.kernels import warm_up

        warm_up()  # compile (or load) before the threads start

    search = "table"

    @property
    def sampled(self) -> bool:
        """Whether the sample is smaller than the region of interest (else rays to the sample
        are the exact score itself)."""
        return len(self.sample) < self.state.visibility.n_points

    def ray_scores(self, cameras: Sequence[Camera]) -> np.ndarray:
        """(P,) fitness of cameras with their visibility of the sample ray-cast exactly (the
        gain scaled up to the region as in :meth:`scores`)."""
        coverage, kind = self.state.coverage, self.state.config.fitness
        baseline = coverage.baseline(kind)

        def score(camera: Camera) -> float:
            return coverage.fitness(kind, camera, self.sample[self.visibility.visible(camera)])

        raw = np.array(self.visibility.map_threads(cameras, score))
        return baseline + self.scale * (raw - baseline)

    def scores(self, genes: np.ndarray, bounds: SearchBounds, intrinsics: Intrinsics,
               copies: PerturbedCopies | None = None) -> np.ndarray:
        """(P,) estimated fitness of the poses ``genes`` ((P, 5): x, y, altitude, pitch,
        yaw) in ``bounds``; with ``copies``, the mean over their perturbed copies, all P * K
        scored in one kernel batch."""
        coverage, kind = self.state.coverage, self.state.config.fitness
        baseline = coverage.baseline(kind)
        genes = np.asarray(genes, dtype=np.float64)
        positions, pitch, yaw = bounds.positions_m(genes), genes[:, 3], genes[:, 4]
        if copies is not None:
            positions, pitch, yaw = copies.poses(positions, pitch, yaw)
        rotations = rotation_cam_from_world(np.radians(pitch), np.radians(yaw))
        raw = table_fitness_poses(coverage, kind, positions, rotations, intrinsics,
                                  self.visibility, self.table, self.state_index,
                                  self.visibility.n_threads, self.table_rows, self.workspace)
        estimated = baseline + self.scale * (raw - baseline)
        return estimated if copies is None else copies.mean(estimated)


    def choose(self, bounds: SearchBounds, intrinsics: Intrinsics, rng: np.random.Generator,
               copies: PerturbedCopies | None, on_generation: OnGeneration = None) -> Choice:
        """One view's evolutionary search on the estimates; of its ``finalists`` best distinct
        poses, the ``exact_finalists`` best by rays to the sample (no bin error; where the
        sample is smaller than the region), and of those the best on every vertex
        (:func:`best_exact`)."""
        config = self.state.config
        result = evolve(lambda genes: self.scores(genes, bounds, intrinsics, copies), bounds,
                        config.evolution, rng, on_generation, keep=config.finalists)
        finalists = np.array([g for g, _ in result.finalists])
        cameras = cameras_of(finalists, intrinsics, bounds)
        evaluations = result.n_evaluations
        if len(cameras) > config.exact_finalists and self.sampled:
            evaluations += len(cameras)
            # Rays to the sample first (no bin error), then the best on every vertex.
            ray = robust_scores(self.ray_scores, cameras, copies)
            order = np.argsort(-ray, kind="stable")
            keep = np.sort(order[:config.exact_finalists])
            finalists = finalists[keep]
            cameras = [cameras[i] for i in keep]
        best, known = best_exact(self.state, cameras, copies)
        return Choice(tuple(finalists[best]), result.history, evaluations + len(cameras),
                      **known)

    def plan(self, bounds: SearchBounds) -> Plan:
        return self.state.plan(bounds, self.search, len(self.sample), self.table_grid)


def best_exact(state: GreedyState, cameras: Sequence[Camera], copies: PerturbedCopies | None
               ) -> tuple[int, dict]:
    """The index of the best of ``cameras`` by the exact fitness on every vertex of the region,
    and what is then known of it (:class:`Choice`'s fields): without ``copies`` its fitness and
    visibility, found together, so the winner is placed as it is; with them the exact mean
    over the copies it was ranked by (the pose itself is placed, scored later)."""
    if copies is None:
        scored = state.visibility.map_visible(
            cameras, lambda camera, visible: (state.fitness(camera, visible), visible))
        best = int(np.argmax([value for value, _ in scored]))
        fitness, seen = scored[best]
        return best, {"fitness": float(fitness), "seen": seen}
    exact = robust_scores(state.score_poses, cameras, copies)
    best = int(np.argmax(exact))
    return best, {"robust_fitness": exact[best]}


__all__ = ["Choice", "ExactScorer", "SampledScorer", "best_exact", "cameras_of",
           "stratified_sample"]
