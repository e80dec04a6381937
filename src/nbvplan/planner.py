"""Greedy next-best-view planning: place view K+1, update the per-vertex state, repeat.

Two loops, each placing one view at a time: the evolutionary algorithm over the pose box
(:func:`plan_views`, scoring through :mod:`nbvplan.search_scoring`) and brute force over a
finite set of candidate cameras, e.g. photos already taken (:func:`select_views`). What they
share lives below: the configuration and the plan (:mod:`nbvplan.planner_config`), the state
(:mod:`nbvplan.greedy_state`), the region of interest (:mod:`nbvplan.roi`), the pose box
(:mod:`nbvplan.pose_box`) and the robust copies (:mod:`nbvplan.robust_copies`).

:class:`PlannerConfig` and :func:`default_bounds` are also importable from here: the
README's Library section imports them, with :func:`plan_views`, from this module.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from nbvplan.camera import Camera, Intrinsics
from nbvplan.checks import check_integer
from nbvplan.errors import InputError
from nbvplan.greedy_state import GreedyState
from nbvplan.optimize import GenerationStats, SearchBounds
from nbvplan.planner_config import Plan, PlannedView, PlannerConfig
from nbvplan.pose_box import default_bounds
from nbvplan.robust_copies import PerturbedCopies
from nbvplan.scene import Scene
from nbvplan.search_scoring import Choice, ExactScorer, SampledScorer
from nbvplan.visibility import single_threaded_blas


def _check_views(n_views: int) -> None:
    check_integer("views", n_views, 1)


def plan_views(scene: Scene, initial: Sequence[Camera], intrinsics: Intrinsics, n_views: int,
               bounds: SearchBounds, rng: np.random.Generator,
               config: PlannerConfig | None = None, roi: str = "all",
               on_view: Callable[[PlannedView], None] | None = None,
               on_generation: Callable[[int, GenerationStats], None] | None = None,
               first_step: int = 1, view_names: Sequence[str] | None = None,
               done: Sequence[PlannedView] = (), prior: np.ndarray | None = None,
               search_area=None) -> Plan:
    """Plan ``n_views`` next best views greedily with the evolutionary search.

    Parameters
    ----------
    scene : the mesh (all of its faces occlude)
    initial : the cameras already flown (may be empty)
    intrinsics : the camera that will take the planned photos
    n_views : how many views to place
    bounds : the pose box the search may propose
    rng : the only source of randomness
    config : fitness and search settings (the paper's by default)
    roi : ``all`` or ``ground``: which vertices the fitness is summed over
    on_view, on_generation : progress callbacks (the core never prints)
    first_step : step number of the first new view (views already planned keep theirs)
    view_names : a name per new view (default ``nbv_NN`` with the step number)
    done : the first views of this very plan, from a checkpoint of an interrupted run: they
        are placed again as they were and planning goes on after them. With ``rng`` in the
        state it had after the last of them, the plan equals the uninterrupted one.
    prior : (V,) float >= 0, optional: the lost-person prior's density at each of the
        scene's vertices (:mod:`nbvplan.prior`); each region vertex's J_v and J_d term is
        weighted by it, scaled to mean 1 over the region, and discounted as
        ``config.prior_discount`` says
    search_area : shapely Polygon or MultiPolygon in the mesh frame's (x, y), optional: the
        fitness counts only the region's vertices inside it
        (:func:`~nbvplan.roi.roi_vertex_ids`); the
        views may stand anywhere ``bounds`` allows and see any of the mesh
    """
    _check_views(n_views)
    config = config or PlannerConfig()
    state = GreedyState(scene, initial, config, roi, prior, search_area)
    # The one choice between the searches; the robust one is each view's copies (None: plain).
    scorer = (ExactScorer(state) if config.exact
              else SampledScorer(state, config.search_table_grid(scene, bounds)))
    _replay(state, done, first_step, n_views)
    for step in range(first_step + len(done), first_step + n_views):
        def report(stats: GenerationStats, step=step) -> None:
            if on_generation is not None:
                on_generation(step, stats)

        copies = PerturbedCopies.for_view(config, rng)
        with single_threaded_blas():
            choice = scorer.choose(bounds, intrinsics, rng, copies, report)
        name = f"nbv_{step:02d}" if view_names is None else view_names[step - first_step]
        view = _place(state, step, choice, bounds, intrinsics, name)
        if on_view is not None:
            on_view(view)
    return scorer.plan(bounds)


def _replay(state: GreedyState, done: Sequence[PlannedView], first_step: int,
            n_views: int) -> None:
    """Place the views ``done`` of a checkpoint again, checking they continue this plan."""
    if len(done) > n_views:
        raise InputError("", "done", f"{len(done)} views done, but only {n_views} asked for")
    for expected_step, view in enumerate(done, start=first_step):
        if view.step != expected_step:
            raise InputError("", "done", f"view {view.camera.name!r} has step {view.step}, "
                             f"expected {expected_step}")
        state.replay(view)


def _place(state: GreedyState, step: int, choice: Choice, bounds: SearchBounds,
           intrinsics: Intrinsics, name: str) -> PlannedView:
    """Place the camera of ``choice``, with its visibility and exact fitness (scored here
    where the search did not)."""
    genes = choice.genes
    position = bounds.positions_m(np.asarray(genes))[0]
    camera = Camera(position, genes[3], genes[4], intrinsics, name=name)
    seen = state.visibility.visible(camera) if choice.seen is None else choice.seen
    fitness = state.fitness(camera, seen) if choice.fitness is None else choice.fitness
    robust = choice.robust_fitness
    return state.place(step, camera, seen, float(fitness), history=choice.history,
                       n_evaluations=choice.n_evaluations,
                       robust_fitness=None if robust is None else float(robust))


def select_views(scene: Scene, initial: Sequence[Camera], candidates: Sequence[Camera],
                 n_views: int, config: PlannerConfig | None = None, roi: str = "all",
                 on_view: Callable[[PlannedView], None] | None = None,
                 done: Sequence[PlannedView] = (), prior: np.ndarray | None = None,
                 search_area=None) -> Plan:
    """Pick ``n_views`` of ``candidates`` greedily by brute force (each at most once).

    A candidate's visibility does not change from step to step, so it is computed once; only
    the fitness is re-scored against the updated state. Fewer views are returned when the
    candidates run out. ``done``: the first picks of this selection, from a checkpoint (their
    ``candidate_index`` says which candidate); the selection goes on after them. ``prior``:
    the lost-person prior per scene vertex, and ``search_area``, as for :func:`plan_views`.
    """
    _check_views(n_views)
    if not candidates:
        raise InputError("", "candidates", "no candidate cameras given")
    config = config or PlannerConfig()
    state = GreedyState(scene, initial, config, roi, prior, search_area)
    candidates = list(candidates)
    seen = state.visibility.visible_batch(candidates)
    remaining = list(range(len(candidates)))
    for expected_step, view in enumerate(done, start=1):
        index = view.candidate_index
        if (view.step != expected_step or index not in remaining
                or candidates[index].name != view.camera.name):
            raise InputError("", "done", f"pick {view.camera.name!r} does not continue this "
                             "selection")
        remaining.remove(index)
        state.coverage.add_view(candidates[index], seen[index])
        state.views.append(view)
    for step in range(1 + len(done), min(n_views, len(candidates)) + 1):
        with single_threaded_blas():
            scores = state.score([candidates[i] for i in remaining],
                                 [seen[i] for i in remaining])
        pick = remaining.pop(int(np.argmax(scores)))
        view = state.place(step, candidates[pick], seen[pick], float(scores.max()),
                           n_evaluations=len(scores), candidate_index=pick)
        if on_view is not None:
            on_view(view)
    return state.plan(None)


__all__ = ["PlannerConfig", "default_bounds", "plan_views", "select_views"]
