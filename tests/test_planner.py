import dataclasses

import numpy as np
import pytest
from conftest import grid_plane, toy_forest

from nbvplan.camera import Camera
from nbvplan.errors import InputError
from nbvplan.greedy_state import GreedyState
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner import PlannerConfig, default_bounds, plan_views, select_views
from nbvplan.pose_box import FINE_TABLE_GRID, reaches_below_surface, table_grid_for
from nbvplan.roi import roi_vertex_ids
from nbvplan.scene import Scene
from nbvplan.search_scoring import stratified_sample
from nbvplan.visibility import VertexVisibility

FAST = EvolutionConfig(population=16, generations=4)


@pytest.mark.parametrize("search_vertices", [0, 200], ids=["all-vertices", "sampled"])
def test_plan_is_deterministic_and_thread_independent(toy_scene, intrinsics, nadir_grid,
                                                      search_vertices):
    bounds = default_bounds(toy_scene)
    plans = [plan_views(toy_scene, nadir_grid, intrinsics, 3, bounds, np.random.default_rng(4),
                        PlannerConfig(evolution=FAST, n_threads=threads,
                                      search_vertices=search_vertices))
             for threads in (1, 2, 2)]
    cams = [[v.camera for v in p.views] for p in plans]
    assert cams[0] == cams[1] == cams[2]
    other = plan_views(toy_scene, nadir_grid, intrinsics, 3, bounds, np.random.default_rng(5),
                       PlannerConfig(evolution=FAST))
    assert [v.camera for v in other.views] != cams[0]


@pytest.mark.parametrize("fitness", ["visibility", "geometry"])
def test_planned_views_are_in_bounds_and_consistent(toy_scene, intrinsics, nadir_grid, fitness):
    bounds = default_bounds(toy_scene, pitch_range_deg=(-80, -30))
    plan = plan_views(toy_scene, nadir_grid, intrinsics, 3, bounds, np.random.default_rng(0),
                      PlannerConfig(fitness=fitness, evolution=FAST, exact=True))
    assert plan.search == "exact"
    assert [v.step for v in plan.views] == [1, 2, 3]
    assert [v.camera.name for v in plan.views] == ["nbv_01", "nbv_02", "nbv_03"]
    vis = VertexVisibility(toy_scene)
    placed = list(nadir_grid)
    for view in plan.views:
        c = view.camera
        assert bounds.x_m[0] <= c.position_m[0] <= bounds.x_m[1]
        # The default band follows the surface: from its floor (5 m above the highest surface
        # within 5 m) up to 20 m higher.
        floor = bounds.altitude.floor.at(np.array([c.position_m[:2]]))[0]
        assert floor - 1e-9 <= c.position_m[2] <= floor + bounds.z_m[1] + 1e-9
        assert -80 <= c.pitch_deg <= -30 and 0 <= c.yaw_deg < 360
        assert view.n_seen == len(vis.visible(c))
        before = vis.view_counts(placed)
        assert view.n_newly_seen == int(np.sum(before[vis.visible(c)] == 0))
        assert view.history[-1].max_fitness <= view.fitness + 1e-9
        placed.append(c)
    assert plan.cameras == placed
    assert plan.initial_seen == int(np.count_nonzero(vis.view_counts(nadir_grid)))


def test_first_view_reveals_vertices_the_nadir_grid_misses(toy_scene, intrinsics, nadir_grid):
    plan = plan_views(toy_scene, nadir_grid, intrinsics, 1, default_bounds(toy_scene),
                      np.random.default_rng(1), PlannerConfig())
    assert plan.views[0].n_newly_seen > 0


def test_select_prefers_an_oblique_photo_over_redundant_nadir_ones(toy_scene, intrinsics,
                                                                    nadir_grid):
    candidates = [c.with_pose(c.position_m, -90, 0, name=f"dup_{i}")
                  for i, c in enumerate(nadir_grid)]
    candidates.insert(2, Camera((-2, 10, 8), -35, 90, intrinsics, name="oblique"))
    plan = select_views(toy_scene, nadir_grid, candidates, 2, PlannerConfig())
    assert plan.views[0].camera.name == "oblique"
    assert plan.views[0].candidate_index == 2
    assert plan.views[1].camera.name != "oblique"
    assert len(select_views(toy_scene, nadir_grid, candidates, 50).views) == len(candidates)


def test_ground_roi_uses_labels_or_the_lowest_surface(toy_scene):
    labelled = roi_vertex_ids(toy_scene, "ground")
    assert np.all(toy_scene.vertex_labels()[labelled] == 1)
    unlabelled = Scene.from_arrays(toy_scene.vertices_m, toy_scene.faces)
    by_height = roi_vertex_ids(unlabelled, "ground")
    # Same set except trunk/box vertices at z = 0 that touch the ground.
    assert set(labelled) <= set(by_height)
    assert np.all(unlabelled.vertices_m[by_height, 2] <= 0.5)
    with pytest.raises(InputError):
        roi_vertex_ids(toy_scene, "sky")


def test_the_search_area_keeps_the_region_vertices_inside_it_or_on_its_edge(toy_scene):
    import shapely
    from shapely.geometry import MultiPolygon

    # The toy forest's ground is the 1 m grid 0..20; the tree at (5, 5) is two boxes of 8
    # corners (crown 3.5..6.5, trunk 4.8..5.2), the others lie far from these areas.
    triangle = shapely.Polygon([(0, 0), (4, 0), (0, 4)])
    for roi in ("all", "ground"):  # x, y >= 0 and x + y <= 4: 5 + 4 + 3 + 2 + 1 points
        ids = roi_vertex_ids(toy_scene, roi, triangle)
        assert len(ids) == 15 and np.all(np.diff(ids) > 0)
        assert np.all(toy_scene.vertices_m[ids, :2].sum(axis=1) <= 4)
    around_tree = shapely.box(3, 3, 7, 7)
    assert len(roi_vertex_ids(toy_scene, "ground", around_tree)) == 25
    assert len(roi_vertex_ids(toy_scene, "all", around_tree)) == 25 + 8 + 8
    # A vertex 1 mm outside is left out; one on the edge stays.
    assert len(roi_vertex_ids(toy_scene, "all", shapely.box(0, 0, 2.999, 2))) == 3 * 3
    assert len(roi_vertex_ids(toy_scene, "all", shapely.box(0, 0, 3, 2))) == 4 * 3
    two = MultiPolygon([shapely.box(0, 0, 1, 1), shapely.box(18.5, 18.5, 20, 20)])
    assert len(roi_vertex_ids(toy_scene, "ground", two)) == 4 + 4
    with pytest.raises(InputError) as caught:
        roi_vertex_ids(toy_scene, "all", shapely.box(30, 30, 40, 40))
    assert caught.value.field == "search_area" and "holds none" in caught.value.message


def test_jv_counts_only_the_search_area(intrinsics):
    import shapely

    vertices, faces = grid_plane(0, 0, 10, 10, 1.0)
    plane = Scene.from_arrays(vertices, faces)
    above = Camera((5, 5, 30), -90, 0, intrinsics, name="above")  # sees all 121 vertices
    fitness = {}
    for name, area, n_inside in (("whole", None, 121), ("x <= 5", shapely.box(0, 0, 5, 10), 66),
                                 ("x < 5", shapely.box(0, 0, 4.999, 10), 55)):
        plan = select_views(plane, [], [above], 1, search_area=area)
        assert plan.n_roi_vertices == plan.views[0].n_seen == n_inside
        fitness[name] = plan.views[0].fitness
    # No view before: every vertex counts alpha(0), so J_v is proportional to those seen.
    assert fitness["x < 5"] / fitness["whole"] == pytest.approx(55 / 121)
    assert fitness["x <= 5"] / fitness["x < 5"] == pytest.approx(66 / 55)


def test_the_pose_box_follows_the_search_area(toy_scene):
    import shapely

    area = shapely.Polygon([(2, 3), (8, 3), (5, 9)])
    bounds = default_bounds(toy_scene, margin_m=1.0, search_area=area)
    assert (bounds.x_m, bounds.y_m) == ((1.0, 9.0), (2.0, 10.0))
    assert default_bounds(toy_scene, margin_m=1.0).x_m == (-1.0, 21.0)
    explicit = default_bounds(toy_scene, (10, 10, 20, 20), search_area=area)
    assert (explicit.x_m, explicit.y_m) == ((10, 20), (10, 20))


def test_bad_views_count(toy_scene, intrinsics, nadir_grid):
    with pytest.raises(InputError, match="views"):
        plan_views(toy_scene, nadir_grid, intrinsics, 0, default_bounds(toy_scene),
                   np.random.default_rng(0))
    with pytest.raises(InputError, match="candidates"):
        select_views(toy_scene, nadir_grid, [], 3)


def test_plans_at_utm_offsets_match_plans_near_the_origin(intrinsics):
    offset = np.array([500000.0, 5000000.0, 400.0])
    near, far = toy_forest(), toy_forest(offset)
    cams = [Camera((x, y, 15.0), -90, 0, intrinsics) for x, y in [(5, 5), (15, 15)]]
    far_cams = [c.with_pose(np.add(c.position_m, offset), -90, 0) for c in cams]
    a = plan_views(near, cams, intrinsics, 2, default_bounds(near), np.random.default_rng(0),
                   PlannerConfig(evolution=FAST))
    b = plan_views(far, far_cams, intrinsics, 2, default_bounds(far), np.random.default_rng(0),
                   PlannerConfig(evolution=FAST))
    for va, vb in zip(a.views, b.views, strict=True):
        np.testing.assert_allclose(np.add(va.camera.position_m, offset), vb.camera.position_m,
                                   atol=1e-3)
        assert va.n_seen == vb.n_seen


@pytest.mark.parametrize("z_range", [None, (3.0, 12.0)], ids=["terrain", "among-trees"])
@pytest.mark.parametrize("fitness", ["visibility", "geometry"])
def test_table_search_reports_exact_fitness_for_any_pose_box(toy_scene, intrinsics, nadir_grid,
                                                             fitness, z_range):
    bounds = default_bounds(toy_scene, z_range_m=z_range)  # the trees reach 4 m
    config = PlannerConfig(fitness=fitness, evolution=FAST)
    plan = plan_views(toy_scene, nadir_grid, intrinsics, 2, bounds, np.random.default_rng(0),
                      config)
    assert plan.search == "table"
    # Each view's fitness is its exact fitness given the views before it.
    exact_state = GreedyState(toy_scene, nadir_grid, dataclasses.replace(config, exact=True),
                              "all")
    for view in plan.views:
        seen = exact_state.visibility.visible(view.camera)
        assert view.fitness == pytest.approx(exact_state.fitness(view.camera, seen), rel=1e-9)
        exact_state.place(view.step, view.camera, seen, view.fitness)


def test_stratified_sample_is_even_over_space_and_deterministic():
    scene = Scene.from_arrays(*grid_plane(0, 0, 40, 40, 0.5))  # 81 x 81 vertices
    vis = VertexVisibility(scene)
    sample = stratified_sample(vis, 1000)
    assert len(sample) == len(np.unique(sample)) == 1000
    np.testing.assert_array_equal(sample, stratified_sample(VertexVisibility(scene), 1000))
    # Each 10 m x 10 m block holds 1/16 of the plane, and about 1/16 of the sample.
    points = scene.vertices_m[sample]
    blocks = np.floor(np.minimum(points[:, :2], 39.99) / 10.0).astype(int)
    counts = np.bincount(blocks[:, 0] * 4 + blocks[:, 1], minlength=16)
    assert counts.min() >= 0.75 * 1000 / 16 and counts.max() <= 1.25 * 1000 / 16
    np.testing.assert_array_equal(stratified_sample(vis, 0), np.arange(vis.n_points))
    np.testing.assert_array_equal(stratified_sample(vis, 10**6), np.arange(vis.n_points))


@pytest.mark.parametrize("z_range", [None, (3.0, 12.0)], ids=["terrain", "among-trees"])
@pytest.mark.parametrize("fitness", ["visibility", "geometry"])
def test_sampled_search_estimates_the_exact_fitness(toy_scene, intrinsics, nadir_grid, fitness,
                                                    z_range):
    from nbvplan.search_scoring import SampledScorer, cameras_of

    config = PlannerConfig(fitness=fitness, search_vertices=200)
    bounds = default_bounds(toy_scene, z_range_m=z_range)
    state = GreedyState(toy_scene, nadir_grid, config, "all")
    scorer = SampledScorer(state)
    assert scorer.search == "table"
    assert len(scorer.sample) == 200 and scorer.scale == pytest.approx(state.visibility.n_points
                                                                       / 200)
    rng = np.random.default_rng(8)
    genes = np.column_stack([rng.uniform([0, 0, bounds.z_m[0]], [20, 20, bounds.z_m[1]],
                                         size=(30, 3)),
                             rng.uniform(-90, -30, 30), rng.uniform(0, 360, 30)])
    cameras = cameras_of(genes, intrinsics, bounds)
    estimated = scorer.scores(genes, bounds, intrinsics)
    exact = state.score_poses(cameras)
    baseline = state.coverage.baseline(fitness)
    gains_estimated, gains_exact = estimated - baseline, exact - baseline
    # A sample of 40 % of the vertices ranks candidates as the exact sum does, on its scale.
    assert np.corrcoef(gains_estimated, gains_exact)[0, 1] > 0.95
    assert gains_estimated.sum() / gains_exact.sum() == pytest.approx(1.0, abs=0.1)


@pytest.mark.parametrize("z_range", [None, (3.0, 12.0)], ids=["terrain", "among-trees"])
def test_sampled_plan_reports_exact_fitness_and_stays_close_to_the_exact_plan(
        toy_scene, intrinsics, nadir_grid, z_range):
    bounds = default_bounds(toy_scene, z_range_m=z_range)
    config = PlannerConfig(search_vertices=150, evolution=EvolutionConfig(population=30,
                                                                          generations=8))
    sampled = plan_views(toy_scene, nadir_grid, intrinsics, 3, bounds, np.random.default_rng(2),
                         config)
    exact = plan_views(toy_scene, nadir_grid, intrinsics, 3, bounds, np.random.default_rng(2),
                       dataclasses.replace(config, exact=True))
    assert sampled.search == "table"
    assert sampled.n_search_vertices == 150 and exact.n_search_vertices == exact.n_roi_vertices
    assert exact.search == "exact"
    check = GreedyState(toy_scene, nadir_grid, dataclasses.replace(config, exact=True), "all")
    for view in sampled.views:
        seen = check.visibility.visible(view.camera)
        assert view.fitness == pytest.approx(check.fitness(view.camera, seen), rel=1e-9)
        check.place(view.step, view.camera, seen, view.fitness)
    newly = [sum(v.n_newly_seen for v in p.views) for p in (sampled, exact)]
    assert newly[0] >= 0.9 * newly[1]


@pytest.mark.parametrize("exact", [False, True], ids=["table", "exact"])
def test_max_gsd_plans_and_counts_under_the_rule(toy_scene, intrinsics, nadir_grid, exact):
    from nbvplan.fitness import CoverageState

    limit = 0.09  # at 160 px and 70 degrees: 10 m straight ahead; the band reaches 24 m
    bounds = default_bounds(toy_scene)
    config = PlannerConfig(evolution=FAST, exact=exact, max_gsd_m=limit)
    plan = plan_views(toy_scene, nadir_grid, intrinsics, 3, bounds, np.random.default_rng(2),
                      config)
    ruled, free = VertexVisibility(toy_scene, max_gsd_m=limit), VertexVisibility(toy_scene)
    # The placed views' numbers are the rule's, m_i included (initial cameras too).
    state = CoverageState(ruled.points_w)
    for camera in nadir_grid:
        state.add_view(camera, ruled.visible(camera))
    assert plan.initial_seen == int(np.count_nonzero(state.view_counts))
    dropped = 0
    for view in plan.views:
        seen = ruled.visible(view.camera)
        assert view.max_gsd_m == limit and view.n_seen == len(seen)
        assert view.n_newly_seen == int(np.sum(state.view_counts[seen] == 0))
        assert view.fitness == pytest.approx(state.fitness("visibility", view.camera, seen))
        state.add_view(view.camera, seen)
        dropped += len(free.visible(view.camera)) - len(seen)
    assert dropped > 0


@pytest.mark.parametrize("limit", [0.0, -0.1, float("nan"), 1e4])
def test_planner_refuses_a_bad_max_gsd(limit):
    with pytest.raises(InputError, match="max_gsd_m"):
        PlannerConfig(max_gsd_m=limit)


@pytest.mark.parametrize(("band", "below"), [
    ({}, False),                              # terrain-following: above the floor, always
    ({"z_range_m": (3.0, 12.0)}, True),       # the crowns' tops are at 4 m
    ({"z_range_m": (4.5, 12.0)}, False),
    ({"agl_range_m": (3.5, 12.0)}, True),     # above the ground: 3.5 m, under the 4 m tops
    ({"agl_range_m": (4.5, 12.0)}, False),
], ids=["terrain", "z-among-crowns", "z-above", "agl-among-crowns", "agl-above"])
def test_pose_boxes_below_the_surface_get_the_finer_table(toy_scene, band, below):
    from nbvplan.visibility import DEFAULT_TABLE_GRID

    bounds = default_bounds(toy_scene, **band)
    assert reaches_below_surface(toy_scene, bounds) is below
    assert table_grid_for(toy_scene, bounds) == (FINE_TABLE_GRID if below
                                                 else DEFAULT_TABLE_GRID)


def test_a_box_outside_the_mesh_never_reaches_below_it(toy_scene):
    from nbvplan.optimize import SearchBounds

    # Beside the mesh, at 1 m: nothing stands above such a camera.
    assert not reaches_below_surface(toy_scene, SearchBounds((30, 40), (30, 40), (1.0, 5.0)))


def test_the_plan_records_the_table_it_searched(toy_scene, intrinsics, nadir_grid):
    def plan(z_range, **config):
        return plan_views(toy_scene, nadir_grid, intrinsics, 1,
                          default_bounds(toy_scene, z_range_m=z_range),
                          np.random.default_rng(0), PlannerConfig(evolution=FAST, **config))

    assert plan((3.0, 12.0)).table_grid == FINE_TABLE_GRID
    assert plan(None).table_grid == 16
    assert plan((3.0, 12.0), table_grid=8).table_grid == 8  # given: kept
    assert plan(None, exact=True).table_grid is None
