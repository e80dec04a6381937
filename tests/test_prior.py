import math

import numpy as np
import pytest
from conftest import combine, grid_plane

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.fitness import CoverageState, PriorDiscount
from nbvplan.greedy_state import GreedyState
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner import PlannerConfig, default_bounds, plan_views, select_views
from nbvplan.prior import (
    RING_SHARES,
    TAIL_FACTOR,
    RingPrior,
    check_rings,
    raster_cells,
    vertex_weights,
)
from nbvplan.scene import FaceLabel, Scene
from nbvplan.table_scoring import table_fitness

K = Intrinsics(width_px=200, height_px=200, focal_px=100.0)


def test_ring_shares_are_the_stated_ones_analytically_and_on_a_fine_grid():
    prior = RingPrior((3.0, -2.0), (10.0, 20.0, 40.0, 80.0))
    edges = prior.edges_m
    np.testing.assert_allclose(edges, [0, 10, 20, 40, 80, 160])
    # Exactly: density times the ring's area.
    np.testing.assert_allclose(prior.ring_densities * math.pi * np.diff(edges ** 2),
                               RING_SHARES, rtol=1e-12)
    assert sum(RING_SHARES) == pytest.approx(1.0)
    # Numerically: a 0.25 m grid over the whole support integrates to each ring's share.
    step = 0.25
    axis = np.arange(-TAIL_FACTOR * 80 - 1, TAIL_FACTOR * 80 + 1, step) + step / 2
    gx, gy = np.meshgrid(axis + 3.0, axis - 2.0)
    points = np.column_stack([gx.ravel(), gy.ravel()])
    density = prior.density(points)
    distance = np.hypot(points[:, 0] - 3.0, points[:, 1] + 2.0)
    for k, share in enumerate(RING_SHARES):
        inside = (distance >= edges[k]) & (distance < edges[k + 1])
        assert density[inside].sum() * step ** 2 == pytest.approx(share, rel=2e-3)
    assert density.sum() * step ** 2 == pytest.approx(1.0, rel=1e-3)
    assert (density[distance >= 160.0] == 0).all()


def test_ring_density_steps_at_the_edges():
    prior = RingPrior((0.0, 0.0), (1.0, 2.0, 3.0, 4.0))
    values = prior.density(np.array([[0.0, 0.0], [0.999, 0], [1.001, 0], [3.999, 0], [4.001, 0],
                                     [7.999, 0], [8.001, 0]]))
    d = prior.ring_densities
    np.testing.assert_allclose(values, [d[0], d[0], d[1], d[3], d[4], d[4], 0.0])


@pytest.mark.parametrize("rings", [(1, 1, 2, 3), (3, 2, 4, 5), (0, 1, 2, 3), (1, 2, 3),
                                   (1, 2, math.nan, 4)])
def test_rings_must_be_four_increasing_positive_distances(rings):
    with pytest.raises(InputError):
        check_rings(rings)


def test_raster_cells_take_the_cell_each_point_falls_in():
    values = np.arange(6, dtype=float).reshape(2, 3)  # rows 0-1, columns 0-2
    columns = np.array([0.0, 0.99, 1.0, 2.5, -0.01, 3.0, 1.5])
    rows = np.array([0.0, 0.5, 1.99, 1.0, 0.5, 0.5, 2.0])
    np.testing.assert_array_equal(raster_cells(values, columns, rows),
                                  [0, 0, 4, 5, 0, 0, 0])


def test_vertex_weights_have_mean_one_and_refuse_what_weighs_nothing():
    weights = vertex_weights(np.array([0.0, 1.0, 3.0, 0.0]))
    np.testing.assert_allclose(weights, [0, 1, 3, 0])
    assert weights.mean() == pytest.approx(1.0)
    for bad in ([0.0, 0.0], [1.0, -1.0], [1.0, math.nan], [1.0, math.inf]):
        with pytest.raises(InputError, match="prior"):
            vertex_weights(np.array(bad), "prior.tif")


ALPHA = PriorDiscount("alpha")


def test_weighted_fitness_by_hand():
    points = np.zeros((3, 3))
    weight = np.array([0.5, 2.0, 0.5])
    plain = CoverageState(points)
    weighted = CoverageState(points, vertex_weight=weight, discount=ALPHA)
    nadir, side = Camera((0, 0, 10), -90, 0, K), Camera((0, -10, 0), 0, 0, K)
    for state in (plain, weighted):
        state.add_view(nadir, np.array([0, 1]))
    visible = np.array([0, 1, 2])
    alpha = plain.alpha
    assert weighted.visibility_fitness(visible) == pytest.approx(float(alpha @ weight))
    probabilities = np.array([1.0, 0.5, 0.25])
    assert weighted.visibility_fitness(visible, probabilities) == pytest.approx(
        float(alpha @ (weight * probabilities)))
    # J_d: each vertex's log det weighted, before and after the candidate.
    assert weighted.total_log_det == pytest.approx(float(plain.log_det @ weight))
    gain = plain.geometry_fitness(side, np.array([1])) - plain.total_log_det
    assert weighted.geometry_fitness(side, np.array([1])) == pytest.approx(
        weighted.total_log_det + 2.0 * gain)
    with pytest.raises(InputError, match="vertex_weight"):
        CoverageState(points, vertex_weight=np.array([1.0, -1.0, 1.0]))


def test_detection_discount_by_hand():
    """w_i (1 - p)^m_i on J_v's terms and on each vertex's J_d gain, p = 0.5."""
    points = np.zeros((3, 3))
    weight = np.array([0.5, 2.0, 0.5])
    plain = CoverageState(points)
    state = CoverageState(points, vertex_weight=weight, discount=PriorDiscount("detection", 0.5))
    nadir, side = Camera((0, 0, 10), -90, 0, K), Camera((0, -10, 0), 0, 0, K)
    for st in (plain, state):
        st.add_view(nadir, np.array([0, 1]))
        st.add_view(nadir, np.array([1]))
    # m = (1, 2, 0): 0.5 * 0.5 + 2 * 0.25 + 0.5 * 1.
    np.testing.assert_allclose(state.alpha, [0.5, 0.25, 1.0])
    visible = np.array([0, 1, 2])
    assert state.visibility_fitness(visible) == pytest.approx(1.25)
    assert state.visibility_fitness(visible, np.array([1.0, 0.5, 0.0])) == pytest.approx(
        0.25 + 0.25)
    # J_d: the placed views' gains with the weights they were scored with: the first nadir
    # view's with w, the second's (vertex 1 only) with w (1 - p).
    first = CoverageState(points)
    first.add_view(nadir, np.array([0, 1]))
    second_gain = plain.log_det[1] - first.log_det[1]
    assert state.total_log_det == pytest.approx(float(first.log_det @ weight)
                                                + 2.0 * 0.5 * second_gain)
    gain = plain.geometry_fitness(side, np.array([1, 2])) - plain.total_log_det
    gains = [plain.geometry_fitness(side, np.array([i])) - plain.total_log_det for i in (1, 2)]
    assert gain == pytest.approx(sum(gains))
    score = state.geometry_fitness(side, np.array([1, 2]))
    assert score == pytest.approx(state.total_log_det + 2.0 * 0.25 * gains[0]
                                  + 0.5 * 1.0 * gains[1])
    # A placed view's score is the next baseline.
    state.add_view(side, np.array([1, 2]))
    assert state.total_log_det == pytest.approx(score)
    np.testing.assert_allclose(state.gain_weight, [0.25, 0.25, 0.25])
    with pytest.raises(InputError, match="p_view"):
        PriorDiscount("detection", 0.0)
    with pytest.raises(InputError, match="prior_discount"):
        PriorDiscount("koopman")


def test_detection_discount_with_p_to_zero_is_the_plain_prior_weights():
    rng = np.random.default_rng(5)
    points = rng.uniform(-5, 5, (40, 3)) * [1, 1, 0]
    weight = vertex_weights(rng.uniform(0, 1, 40))
    tiny = CoverageState(points, vertex_weight=weight, discount=PriorDiscount("detection",
                                                                             1e-15))
    alpha = CoverageState(points, vertex_weight=weight, discount=ALPHA)
    cameras = [Camera((x, 0.0, 10.0), -90, 0, K) for x in (-3.0, 0.0, 3.0)]
    for cam in cameras[:2]:
        seen = np.flatnonzero(np.abs(points[:, 0] - cam.position_m[0]) < 4)
        tiny.add_view(cam, seen)
        alpha.add_view(cam, seen)
    visible = np.arange(0, 40, 2)
    # J_v: every seen vertex counts its prior weight w_i, however often it was seen.
    assert tiny.visibility_fitness(visible) == pytest.approx(float(weight[visible].sum()))
    # J_d: w_i on each log-det gain, as the alpha discount (which leaves J_d's weights alone).
    assert tiny.total_log_det == pytest.approx(alpha.total_log_det, rel=1e-12)
    assert tiny.geometry_fitness(cameras[2], visible) == pytest.approx(
        alpha.geometry_fitness(cameras[2], visible), rel=1e-12)


@pytest.mark.parametrize("discount", [PriorDiscount(), ALPHA, PriorDiscount("detection", 0.2)])
@pytest.mark.parametrize("kind", ["visibility", "geometry"])
def test_table_kernel_equals_the_exact_weighted_sum(toy_scene, kind, discount):
    from nbvplan.visibility import VertexVisibility

    rng = np.random.default_rng(3)
    scene = Scene.from_arrays(toy_scene.vertices_m, toy_scene.faces)  # a table of its own
    vis = VertexVisibility(scene)
    table = vis.depth_table(grid=16)
    k = Intrinsics.from_hfov(160, 120, 70.0)
    weight = vertex_weights(rng.uniform(0, 1, vis.n_points) ** 3)
    state = CoverageState(vis.points_w, vertex_weight=weight, discount=discount)
    plain = CoverageState(vis.points_w)
    for _ in range(2):
        cam = Camera(rng.uniform([0, 0, 10], [20, 20, 25]), -90, 0, k)
        state.add_view(cam, vis.visible(cam))
        plain.add_view(cam, vis.visible(cam))
    differs = 0
    for _ in range(8):
        cam = Camera(rng.uniform([0, 0, 5], [20, 20, 25]), rng.uniform(-90, -20),
                     rng.uniform(0, 360), k)
        visible, probabilities = vis.estimated_visible(cam, table)
        kernel = table_fitness(state, kind, cam, vis, table)
        assert kernel == pytest.approx(state.fitness(kind, cam, visible, probabilities),
                                       rel=1e-9, abs=1e-9)
        differs += kernel != pytest.approx(table_fitness(plain, kind, cam, vis, table), rel=1e-6)
    assert differs >= 6  # the weights do change the scores


def two_patches() -> Scene:
    """Two equal 4 m x 4 m ground patches 30 m apart, centred on (-15, 0) and (15, 0)."""
    vertices, faces, labels = combine((*grid_plane(-17, -2, -13, 2, 0.5), FaceLabel.GROUND),
                                      (*grid_plane(13, -2, 17, 2, 0.5), FaceLabel.GROUND))
    return Scene.from_arrays(vertices, faces, labels)


@pytest.mark.parametrize("fitness", ["visibility", "geometry"])
@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_the_prior_turns_the_view_to_the_likely_patch(fitness, side):
    scene = two_patches()
    narrow = Intrinsics.from_hfov(160, 160, 30.0)  # 5 m across from 10 m: one patch at a time
    bounds = default_bounds(scene, area_m=(-20, -3, 20, 3), z_range_m=(9.0, 10.0),
                            pitch_range_deg=(-90.0, -85.0))
    config = PlannerConfig(fitness=fitness, evolution=EvolutionConfig(population=40,
                                                                      generations=8))
    prior = RingPrior((15.0 * side, 0.0), (1.0, 2.0, 3.0, 4.0)).density(scene.vertices_m)
    for seed in range(3):
        plan = plan_views(scene, [], narrow, 1, bounds, np.random.default_rng(seed), config,
                          prior=prior)
        assert np.sign(plan.views[0].camera.position_m[0]) == side
    # Brute force too: two candidates over the two patches, the likely one is picked.
    candidates = [Camera((x, 0.0, 10.0), -90, 0, narrow, name=f"c{x:g}") for x in (-15, 15)]
    picked = select_views(scene, [], candidates, 1, config, prior=prior)
    assert picked.views[0].camera.position_m[0] == 15.0 * side
    # Without the prior both patches are worth the same to brute force.
    plain = GreedyState(scene, [], config, "all")
    seen = [plain.visibility.visible(c) for c in candidates]
    scores = plain.score(candidates, seen)
    assert scores[0] == pytest.approx(scores[1], rel=1e-9)


@pytest.mark.parametrize("discount, second", [(ALPHA, 15.0), (PriorDiscount("detection", 0.5),
                                                                -15.0)])
def test_the_detection_discount_leaves_the_seen_likely_patch(discount, second):
    """Prior weights 2 : 1.5 on two patches. After a view of the likely one, alpha still
    values it at 2 alpha(1) = 1.96 > 1.5 and looks again; detection at 2 (1 - 0.5) = 1 < 1.5
    turns to the other patch."""
    scene = two_patches()
    narrow = Intrinsics.from_hfov(160, 160, 30.0)
    prior = np.where(scene.vertices_m[:, 0] > 0, 2.0, 1.5)
    candidates = [Camera((x, y, 10.0), -90, 0, narrow, name=f"c{x:g},{y:g}")
                  for x in (-15, 15) for y in (0.0, 0.1)]
    config = PlannerConfig(prior_discount=discount)
    picked = select_views(scene, [], candidates, 2, config, prior=prior)
    assert [v.camera.position_m[0] for v in picked.views] == [15.0, second]


def test_a_uniform_prior_gives_the_very_same_plan(toy_scene, intrinsics, nadir_grid):
    """With the alpha discount (the detection discount changes J_v's alpha, see below)."""
    bounds = default_bounds(toy_scene)
    config = PlannerConfig(evolution=EvolutionConfig(population=16, generations=4),
                           search_vertices=200, prior_discount=ALPHA)
    plans = [plan_views(toy_scene, nadir_grid, intrinsics, 2, bounds, np.random.default_rng(1),
                        config, prior=prior)
             for prior in (None, np.full(toy_scene.n_vertices, 3e-4))]
    assert [v.camera for v in plans[0].views] == [v.camera for v in plans[1].views]
    assert [v.fitness for v in plans[0].views] == pytest.approx(
        [v.fitness for v in plans[1].views], rel=1e-12)


@pytest.mark.parametrize("discount", [PriorDiscount(), ALPHA])
@pytest.mark.parametrize("fitness", ["visibility", "geometry"])
def test_sampled_search_reports_the_exact_weighted_fitness(toy_scene, intrinsics, nadir_grid,
                                                           fitness, discount):
    bounds = default_bounds(toy_scene)
    prior = RingPrior((5.0, 5.0), (2.0, 4.0, 7.0, 10.0)).density(toy_scene.vertices_m)
    config = PlannerConfig(fitness=fitness, search_vertices=150, prior_discount=discount,
                           evolution=EvolutionConfig(population=20, generations=4))
    plan = plan_views(toy_scene, nadir_grid, intrinsics, 2, bounds, np.random.default_rng(0),
                      config, prior=prior)
    check = GreedyState(toy_scene, nadir_grid, PlannerConfig(fitness=fitness, exact=True,
                                                             prior_discount=discount),
                        "all", prior)
    for view in plan.views:
        seen = check.visibility.visible(view.camera)
        assert view.fitness == pytest.approx(check.fitness(view.camera, seen), rel=1e-9)
        check.place(view.step, view.camera, seen, view.fitness)
    with pytest.raises(InputError, match="prior"):
        plan_views(toy_scene, nadir_grid, intrinsics, 1, bounds, np.random.default_rng(0),
                   config, prior=prior[:-1])
