"""The greedy planners' shared state: :class:`GreedyState` holds the exact visibility of the
region of interest, the coverage state of the cameras placed so far (the initial ones first)
and the views placed, scores cameras against it, places a view and returns the
:class:`~nbvplan.planner_config.Plan`. Both loops (:mod:`nbvplan.planner`) and both scorers
(:mod:`nbvplan.search_scoring`) read it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from nbvplan.camera import Camera
from nbvplan.errors import InputError
from nbvplan.fitness import CoverageState
from nbvplan.optimize import SearchBounds
from nbvplan.planner_config import Plan, PlannedView, PlannerConfig
from nbvplan.prior import vertex_weights
from nbvplan.roi import roi_vertex_ids
from nbvplan.scene import Scene
from nbvplan.visibility import VertexVisibility


class GreedyState:
    """The shared part of both planners: visibility of the ROI, the coverage state, the views.

    ``prior``: (V,) lost-person prior density per scene vertex (None: none); the region's
    vertices get its weights (:func:`nbvplan.prior.vertex_weights`), which the coverage state
    applies to every score. ``search_area``: the region is cut to it
    (:func:`~nbvplan.roi.roi_vertex_ids`).
    """

    def __init__(self, scene: Scene, initial: Sequence[Camera], config: PlannerConfig,
                 roi: str, prior: np.ndarray | None = None, search_area=None):
        self.config = config
        self.visibility = VertexVisibility(scene, roi_vertex_ids(scene, roi, search_area),
                                           config.segment_epsilon, config.n_threads,
                                           config.max_gsd_m)
        weight = None
        if prior is not None:
            prior = np.asarray(prior, dtype=np.float64)
            if prior.shape != (scene.n_vertices,):
                raise InputError("", "prior", f"needs one density per scene vertex "
                                 f"({scene.n_vertices}), got shape {prior.shape}")
            weight = vertex_weights(prior[self.visibility.vertex_ids])
        self.coverage = CoverageState(self.visibility.points_w, config.weights, config.prior,
                                      weight, config.prior_discount)
        self.initial = tuple(initial)
        for camera, seen in zip(self.initial, self.visibility.visible_batch(self.initial),
                                strict=True):
            self.coverage.add_view(camera, seen)
        self.initial_seen = int(np.count_nonzero(self.coverage.view_counts))
        self.views: list[PlannedView] = []

    def fitness(self, camera: Camera, visible: np.ndarray) -> float:
        return self.coverage.fitness(self.config.fitness, camera, visible)

    def score_poses(self, cameras: Sequence[Camera]) -> np.ndarray:
        """Fitness of each camera (visibility and fitness together on the batch's threads)."""
        return np.array(self.visibility.map_visible(cameras, self.fitness))

    def score(self, cameras: Sequence[Camera], seen: Sequence[np.ndarray]) -> np.ndarray:
        """Fitness of cameras whose visibility is already known."""
        return np.array([self.fitness(camera, visible)
                         for camera, visible in zip(cameras, seen, strict=True)])

    def place(self, step: int, camera: Camera, seen: np.ndarray, fitness: float,
              **details) -> PlannedView:
        newly = int(np.count_nonzero(self.coverage.view_counts[seen] == 0))
        self.coverage.add_view(camera, seen)
        view = PlannedView(step=step, camera=camera, fitness=fitness,
                           n_seen=len(seen), n_newly_seen=newly,
                           max_gsd_m=self.config.max_gsd_m, **details)
        self.views.append(view)
        return view

    def replay(self, view: PlannedView) -> None:
        """Place a view decided earlier (from a checkpoint) exactly as it was placed then."""
        self.coverage.add_view(view.camera, self.visibility.visible(view.camera))
        self.views.append(view)

    def plan(self, bounds: SearchBounds | None, search: str = "exact",
             n_search_vertices: int | None = None, table_grid: int | None = None) -> Plan:
        return Plan(initial=self.initial, views=tuple(self.views), fitness=self.config.fitness,
                    n_roi_vertices=self.visibility.n_points, initial_seen=self.initial_seen,
                    bounds=bounds, search=search,
                    n_search_vertices=(self.visibility.n_points if n_search_vertices is None
                                       else n_search_vertices), table_grid=table_grid)



__all__ = ["GreedyState"]
