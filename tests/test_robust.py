"""Robust planning (``PlannerConfig.robust``): each candidate scored by its mean fitness over
perturbed copies of its pose."""

import dataclasses

import numpy as np
import pytest
from conftest import box, combine, grid_plane, toy_forest

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.greedy_state import GreedyState
from nbvplan.optimize import EvolutionConfig, SearchBounds
from nbvplan.planner import PlannerConfig, default_bounds, plan_views
from nbvplan.pose_noise import perturbed_poses
from nbvplan.robust_copies import PerturbedCopies, robust_scores
from nbvplan.scene import Scene
from nbvplan.search_scoring import SampledScorer
from nbvplan.table_scoring import table_fitness
from nbvplan.visibility import VertexVisibility

FAST = EvolutionConfig(population=16, generations=4)
NARROW = Intrinsics.from_hfov(160, 120, 30.0)
SLIT = (-8.3, -3.5, -7.7, 3.5)
"""A 0.6 m x 7 m slit through the thick roof (4.2 m^2) ..."""
OPENING = (7.0, -1.0, 9.0, 1.0)
"""... and a 2 m x 2 m opening (4.0 m^2): slightly less floor is seen through it from straight
above, but a 2 m miss keeps most of it, where the slit's 3 m deep walls hide most of its."""


def roof_with_holes(holes, extent=(-20.0, -6.0, 20.0, 6.0), bottom=3.0, top=6.0) -> Scene:
    """A 3 m thick roof (boxes, z from ``bottom`` to ``top``) over a floor grid of 0.15 m at
    z = 0, open where the ``holes`` (x0, y0, x1, y1) are."""
    x0, y0, x1, y1 = extent
    xs = sorted({x0, x1, *(h[0] for h in holes), *(h[2] for h in holes)})
    ys = sorted({y0, y1, *(h[1] for h in holes), *(h[3] for h in holes)})
    parts = [grid_plane(x0, y0, x1, y1, 0.15)]
    for a, b in zip(xs[:-1], xs[1:], strict=True):
        for c, d in zip(ys[:-1], ys[1:], strict=True):
            if not any(h[0] < (a + b) / 2 < h[2] and h[1] < (c + d) / 2 < h[3] for h in holes):
                parts.append(box((a, c, bottom), (b, d, top)))
    return Scene.from_arrays(*combine(*parts)[:2])


@pytest.fixture(scope="module")
def roof():
    return roof_with_holes([SLIT, OPENING])


def test_the_slit_wins_as_planned_and_the_opening_under_pose_error(roof):
    state = GreedyState(roof, [], PlannerConfig(), "all")
    slit, opening = (Camera((x, 0.0, 20.0), -90.0, 90.0, NARROW) for x in (-8.0, 8.0))
    plain = state.score_poses([slit, opening])
    assert plain[0] > 1.05 * plain[1]
    copies = PerturbedCopies(np.random.default_rng(0).standard_normal((16, 5)), 2.0, 1.5)
    robust = robust_scores(state.score_poses, [slit, opening], copies)
    assert robust[1] > 1.1 * robust[0]
    assert np.all(robust < plain)


@pytest.mark.parametrize("exact", [True, False], ids=["exact", "sampled"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_plain_search_picks_the_slit_and_robust_the_opening(roof, exact, seed):
    bounds = SearchBounds(x_m=(-10, 10), y_m=(-1, 1), z_m=(20, 20), pitch_deg=(-90, -90))
    config = PlannerConfig(evolution=EvolutionConfig(population=30, generations=10),
                           exact=exact, search_vertices=4000)
    picks = {}
    for robust in (None, (2.0, 1.5)):
        view = plan_views(roof, [], NARROW, 1, bounds, np.random.default_rng(seed),
                          dataclasses.replace(config, robust=robust)).views[0]
        picks[robust] = view.camera.position_m[0]
        assert (view.robust_fitness is None) == (robust is None)
    assert abs(picks[None] - -8.0) < 0.5       # over the slit
    assert picks[2.0, 1.5] > 5.0              # by the opening, away from the slit


@pytest.mark.parametrize("exact", [True, False], ids=["exact", "sampled"])
@pytest.mark.parametrize("fitness", ["visibility", "geometry"])
def test_zero_sigma_gives_the_plain_plan(intrinsics, nadir_grid, exact, fitness):
    # A fresh scene each: the depth table is kept on the scene, and a table cast by an earlier
    # plan adds the same terms in another order (the last bits of a score).
    plans = []
    for robust in (None, (0.0, 0.0)):
        scene = toy_forest()
        plans.append(plan_views(scene, nadir_grid, intrinsics, 3, default_bounds(scene),
                                np.random.default_rng(4),
                                PlannerConfig(fitness=fitness, evolution=FAST, exact=exact,
                                              search_vertices=200, robust=robust, n_threads=1)))
    plain, robust = ([(v.camera, v.fitness, v.history) for v in p.views] for p in plans)
    assert plain == robust
    assert [v.robust_fitness for v in plans[1].views] == [v.fitness for v in plans[0].views]


def test_robust_fitness_is_the_mean_over_the_copies(toy_scene, intrinsics, nadir_grid):
    """The placed view's robust score equals a brute-force mean of the exact fitness over the
    copies drawn for its view; its fitness is that of the unperturbed pose."""
    config = PlannerConfig(evolution=FAST, exact=True, robust=(2.0, 1.5), robust_copies=5)
    bounds = default_bounds(toy_scene)
    view = plan_views(toy_scene, nadir_grid, intrinsics, 1, bounds, np.random.default_rng(7),
                      config).views[0]
    copies = PerturbedCopies.for_view(config, np.random.default_rng(7))
    assert copies.noise.shape == (5, 5)
    flown = perturbed_poses([view.camera] * 5, copies.noise, 2.0, 1.5)
    state = GreedyState(toy_scene, nadir_grid, config, "all")
    visibility = VertexVisibility(toy_scene)
    brute = np.mean([state.fitness(c, visibility.visible(c)) for c in flown])
    assert view.robust_fitness == pytest.approx(brute, rel=1e-12)
    assert view.fitness == pytest.approx(state.fitness(view.camera,
                                                       visibility.visible(view.camera)))
    assert view.robust_fitness != pytest.approx(view.fitness)


def test_one_kernel_batch_scores_like_each_copy_alone(toy_scene, intrinsics, nadir_grid):
    config = PlannerConfig(search_vertices=300, robust=(2.0, 1.5), robust_copies=4)
    state = GreedyState(toy_scene, nadir_grid, config, "all")
    scorer = SampledScorer(state)
    bounds = default_bounds(toy_scene)
    genes = bounds.sample(6, np.random.default_rng(2))
    copies = PerturbedCopies(np.random.default_rng(3).standard_normal((4, 5)), 2.0, 1.5)
    batch = scorer.scores(genes, bounds, intrinsics, copies)
    positions = bounds.positions_m(genes)
    cameras = [Camera(p, g[3], g[4], intrinsics) for p, g in zip(positions, genes, strict=True)]
    scale = state.visibility.n_points / len(scorer.sample)
    one_by_one = [np.mean([scale * table_fitness(
        state.coverage, "visibility", c, scorer.visibility, scorer.table, scorer.state_index)
        for c in perturbed_poses([camera] * 4, copies.noise, 2.0, 1.5)]) for camera in cameras]
    np.testing.assert_allclose(batch, one_by_one, rtol=1e-12)


def test_robust_plans_are_reproducible_and_thread_independent(toy_scene, intrinsics,
                                                              nadir_grid):
    bounds = default_bounds(toy_scene)

    def cameras(seed, threads, robust=(2.0, 1.5)):
        return [v.camera for v in plan_views(
            toy_scene, nadir_grid, intrinsics, 3, bounds, np.random.default_rng(seed),
            PlannerConfig(evolution=FAST, n_threads=threads, search_vertices=200,
                          robust=robust, robust_copies=4)).views]

    assert cameras(4, 1) == cameras(4, 2)
    assert cameras(4, 1) != cameras(5, 1)
    assert cameras(4, 1) != cameras(4, 1, robust=None)


def test_resumed_robust_plan_equals_the_uninterrupted_one(toy_scene, intrinsics, nadir_grid):
    bounds = default_bounds(toy_scene)
    config = PlannerConfig(evolution=FAST, search_vertices=200, robust=(2.0, 1.5),
                           robust_copies=4)
    full = plan_views(toy_scene, nadir_grid, intrinsics, 3, bounds, np.random.default_rng(1),
                      config)
    rng = np.random.default_rng(1)
    first = plan_views(toy_scene, nadir_grid, intrinsics, 1, bounds, rng, config)
    resumed = plan_views(toy_scene, nadir_grid, intrinsics, 3, bounds, rng, config,
                         done=first.views)
    assert resumed.cameras == full.cameras


@pytest.mark.parametrize(("field", "value"), [
    ("robust", (-1.0, 1.0)), ("robust", (1.0, float("nan"))), ("robust", (1.0,)),
    ("robust_copies", 0), ("robust_copies", 2.5)])
def test_bad_robust_settings_are_refused(field, value):
    with pytest.raises(InputError, match=field):
        PlannerConfig(**{field: value})
