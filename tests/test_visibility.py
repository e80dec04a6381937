import numpy as np
import pytest
from conftest import box, combine, grid_plane
from reference import brute_force_visible

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.scene import Scene
from nbvplan.visibility import (
    CLEAR,
    DEPTH_OF_CODE,
    DepthTable,
    VertexVisibility,
    depth_codes,
    octahedral_bins,
)


@pytest.mark.parametrize("seed", range(6))
def test_fast_path_equals_brute_force_on_random_meshes(seed):
    rng = np.random.default_rng(seed)
    # A ground grid plus a soup of random triangles floating above it.
    ground_v, ground_f = grid_plane(0, 0, 10, 10, 1.0)
    centres = rng.uniform([0, 0, 1], [10, 10, 5], size=(40, 3))
    soup_v = (centres[:, None, :] + rng.normal(0, 0.6, size=(40, 3, 3))).reshape(-1, 3)
    soup_f = np.arange(len(soup_v)).reshape(-1, 3)
    vertices, faces, _ = combine((ground_v, ground_f), (soup_v, soup_f))
    scene = Scene.from_arrays(vertices, faces)
    k = Intrinsics.from_hfov(120, 90, rng.uniform(40, 100))
    vis = VertexVisibility(scene, n_threads=1)
    for _ in range(4):
        position = rng.uniform([-3, -3, 6], [13, 13, 15])
        towards_centre = np.degrees(np.arctan2(5 - position[0], 5 - position[1]))
        cam = Camera(position, rng.uniform(-90, -30), towards_centre, k)
        fast = vis.visible(cam)
        reference = brute_force_visible(scene.vertices_m, scene.faces, cam)
        # Rays grazing an edge exactly may differ between float32 Embree and float64 numpy;
        # on these random meshes that is at most a vertex or two.
        assert len(np.setxor1d(fast, reference)) <= 2
        assert len(fast) > 10


def test_nadir_camera_over_plane_sees_exactly_its_footprint():
    vertices, faces = grid_plane(-30.25, -30.25, 30.25, 30.25, 0.5)
    scene = Scene.from_arrays(vertices, faces)
    k = Intrinsics.from_hfov(200, 100, 60.0)
    altitude = 12.0
    cam = Camera((1.0, 2.0, altitude), -90, 0, k)
    seen = VertexVisibility(scene).visible(cam)
    half_w = altitude * (k.width_px / 2) / k.focal_px
    half_h = altitude * (k.height_px / 2) / k.focal_px
    dx, dy = vertices[:, 0] - 1.0, vertices[:, 1] - 2.0
    expected = np.flatnonzero((dx >= -half_w) & (dx < half_w) & (dy > -half_h) & (dy <= half_h))
    np.testing.assert_array_equal(seen, expected)
    assert len(expected) == pytest.approx((2 * half_w / 0.5) * (2 * half_h / 0.5), rel=0.1)


def _segment_crosses_box(origin, targets, lower, upper):
    """Slab test: does the open segment origin -> target pass through the box interior?"""
    d = targets - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lower - origin) / d
        t1 = (upper - origin) / d
    t_near = np.nanmax(np.minimum(t0, t1), axis=1)
    t_far = np.nanmin(np.maximum(t0, t1), axis=1)
    return (t_near < t_far) & (t_far > 0) & (t_near < 1)


def test_box_hides_exactly_the_ground_in_its_shadow():
    ground_v, ground_f = grid_plane(-10.1, -10.1, 10.1, 10.1, 0.4)
    lower, upper = np.array([-2.0, -1.0, 1.0]), np.array([2.0, 1.5, 3.0])
    vertices, faces, _ = combine((ground_v, ground_f), box(lower, upper))
    scene = Scene.from_arrays(vertices, faces)
    cam = Camera((3.0, -4.0, 10.0), -90, 0, Intrinsics.from_hfov(400, 400, 110.0))
    ground_ids = np.arange(len(ground_v))
    vis = VertexVisibility(scene, ground_ids)
    seen = vis.visible(cam)
    in_image = np.flatnonzero(cam.in_image(ground_v))
    shadowed = _segment_crosses_box(cam.center_w, ground_v[in_image], lower, upper)
    np.testing.assert_array_equal(seen, in_image[~shadowed])
    assert shadowed.sum() > 50  # the case is not vacuous


def test_batch_equals_single_and_threads_agree(toy_scene, intrinsics):
    rng = np.random.default_rng(5)
    cams = [Camera(rng.uniform([0, 0, 8], [20, 20, 25]), rng.uniform(-90, -20),
                   rng.uniform(0, 360), intrinsics) for _ in range(12)]
    one = VertexVisibility(toy_scene, n_threads=1)
    two = VertexVisibility(toy_scene, n_threads=2)
    singles = [one.visible(c) for c in cams]
    for a, b, c in zip(singles, one.visible_batch(cams), two.visible_batch(cams), strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    counts = two.view_counts(cams)
    assert counts.sum() == sum(len(s) for s in singles)


def test_subset_indices_refer_to_the_subset(toy_scene, intrinsics):
    cam = Camera((10, 10, 20), -90, 0, intrinsics)
    full = VertexVisibility(toy_scene).visible(cam)
    subset_ids = np.arange(0, toy_scene.n_vertices, 3)
    sub = VertexVisibility(toy_scene, subset_ids).visible(cam)
    np.testing.assert_array_equal(subset_ids[sub], np.intersect1d(full, subset_ids))


def test_cell_culled_frustum_equals_the_camera_in_image_test(toy_scene, intrinsics):
    rng = np.random.default_rng(11)
    vis = VertexVisibility(toy_scene)
    sizes = []
    for _ in range(40):
        cam = Camera(rng.uniform([-10, -10, 1], [30, 30, 30]), rng.uniform(-90, 30),
                     rng.uniform(0, 360), intrinsics)
        expected = np.flatnonzero(cam.in_image(vis.points_w))
        np.testing.assert_array_equal(vis.in_frustum(cam), expected)
        sizes.append(len(expected))
    assert min(sizes) == 0 and max(sizes) > 100  # both empty and busy views were exercised


def _own_scene(scene):
    """A copy of a scene, so a test's depth table starts empty."""
    return Scene.from_arrays(scene.vertices_m, scene.faces)


def test_depth_codes_round_distances_down_by_at_most_a_step():
    distances = np.concatenate([[0.0, 0.01, 0.049, 0.05, 1.0, 30.0, 4999.0, 1e6, np.inf],
                                np.random.default_rng(0).uniform(0.05, 5000, 1000)])
    codes = depth_codes(distances)
    decoded = DEPTH_OF_CODE[codes]
    assert np.all(decoded <= distances)
    finite = (distances >= 0.05) & (distances < 4999.0)
    assert np.all(decoded[finite] > distances[finite] / 1.05)
    assert codes[-1001] == CLEAR and np.all(codes >= 2) and codes[0] == 2


def test_depth_table_holds_the_first_hit_along_each_bin(toy_scene):
    scene = _own_scene(toy_scene)
    vis = VertexVisibility(scene)
    table = vis.depth_table(grid=8)
    rng = np.random.default_rng(3)
    directions = DepthTable.bin_directions(8).reshape(-1, 3)
    assert np.any(directions[:, 2] < 0) and np.any(directions[:, 2] > 0)  # the whole sphere
    np.testing.assert_allclose(np.linalg.norm(directions, axis=-1), 1.0)
    # Each bin centre maps back to its own bin.
    np.testing.assert_array_equal(octahedral_bins(directions, 8), np.arange(64))
    ids = rng.choice(scene.n_vertices, 60, replace=False)
    # Not along the boxes' faces: a ray grazing a face hits it or not on round-off.
    bins = rng.choice(np.flatnonzero(np.abs(directions[:, 2]) > 0.2), size=60)
    rows = table.rows(ids)
    table.fill(rows, bins)
    for vertex, row, k in zip(ids, rows, bins, strict=True):
        point = scene.vertices_m[vertex]
        depth = table.depth_m([row], [k])[0]
        # A camera along the bin's direction, nearer than the depth, sees the vertex; one past
        # the next code's distance does not.
        near = point + 0.95 * min(depth, 200.0) * directions[k]
        assert not scene.segments_occluded(near, point[None])[0]
        if np.isfinite(depth):
            far = point + 1.06 * depth * directions[k]
            assert scene.segments_occluded(far, point[None])[0]


def test_depth_estimate_agrees_with_exact_visibility_above_and_among_the_trees(toy_scene,
                                                                             intrinsics):
    rng = np.random.default_rng(4)
    vis = VertexVisibility(_own_scene(toy_scene))
    table = vis.depth_table()
    for z_range in ([10, 25], [1, 5]):  # the box trees reach 4 m
        agreement = []
        for _ in range(10):
            cam = Camera(rng.uniform([0, 0, z_range[0]], [20, 20, z_range[1]]),
                         rng.uniform(-90, -20), rng.uniform(0, 360), intrinsics)
            exact = np.zeros(vis.n_points)
            exact[vis.visible(cam)] = 1.0
            estimate = np.zeros(vis.n_points)
            ids, weights = vis.estimated_visible(cam, table)
            estimate[ids] = weights
            assert np.all(weights == 1.0)
            in_view = vis.in_frustum(cam)
            if len(in_view):
                agreement.append(1 - np.abs(exact - estimate)[in_view].mean())
        assert np.median(agreement) > 0.95
    # Kept on the scene: a second visibility object on the same scene reuses it.
    assert VertexVisibility(vis.scene).depth_table() is table


def test_depth_table_casts_only_the_rays_lookups_need(toy_scene, intrinsics):
    scene = _own_scene(toy_scene)
    table = VertexVisibility(scene, np.arange(10)).depth_table(grid=4)
    assert table.n_rows == 10 and table.codes.shape == (16, 10) and table.n_cast == 0
    first_rows = table.rows(np.arange(10)).copy()
    VertexVisibility(scene, np.arange(5, 20)).depth_table(grid=4)
    assert table.n_rows == 20
    # Rows already made keep their place; only the new vertices were added.
    np.testing.assert_array_equal(table.rows(np.arange(10)), first_rows)
    assert sorted(table.rows(np.arange(20))) == list(range(20))
    with pytest.raises(ValueError, match="before it had a row"):
        table.rows([25])
    vis = VertexVisibility(scene)
    big = vis.depth_table(grid=32)
    vis.estimated_visible(Camera((10, 10, 15), -90, 0, intrinsics), big)
    # One camera needs one bin of each vertex in its view, of the 1024 a row holds.
    assert 0 < big.n_cast <= len(vis.in_frustum(Camera((10, 10, 15), -90, 0, intrinsics)))


def _tilted_plane(tilt_deg: float):
    """A 30 m x 30 m grid (0.25 m) tilted by ``tilt_deg`` about the x axis (rising to +y),
    and its unit normal."""
    vertices, faces = grid_plane(-15, -15, 15, 15, 0.25)
    tilt = np.radians(tilt_deg)
    v = vertices[:, 1]
    tilted = np.column_stack([vertices[:, 0], v * np.cos(tilt), v * np.sin(tilt)])
    return Scene.from_arrays(tilted, faces), np.array([0.0, -np.sin(tilt), np.cos(tilt)])


def _analytic_footprint(camera, points, normal):
    """1 / the smallest singular value of the projection's Jacobian on the plane (the
    projection Jacobian itself, not the code under test)."""
    tangent = np.linalg.svd(normal[None, :])[2][1:].T
    return np.array([1.0 / np.linalg.svd(j @ tangent, compute_uv=False).min()
                     for j in camera.projection_jacobian(points)])


def test_max_gsd_drops_exactly_the_vertices_whose_footprint_exceeds_it_on_a_tilted_plane():
    scene, normal = _tilted_plane(40.0)
    k = Intrinsics.from_hfov(160, 120, 70.0)
    # Off to the side and low, looking obliquely up the slope: footprints from 13 to 63 cm.
    camera = Camera((-6.0, -22.0, 4.0), -15.0, 15.0, k)
    free = VertexVisibility(scene).visible(camera)
    footprint = _analytic_footprint(camera, scene.vertices_m[free], normal)
    # A limit between two footprints, clear of either, near the median: half are dropped.
    ordered = np.sort(footprint)
    middle = len(ordered) // 2
    limit = 0.5 * (ordered[middle] + ordered[middle + 1])
    assert ordered[middle + 1] - ordered[middle] > 1e-9 * limit
    expected = free[footprint <= limit]
    assert 0.3 * len(free) < len(expected) < 0.7 * len(free)
    ruled = VertexVisibility(scene, max_gsd_m=limit)
    np.testing.assert_array_equal(ruled.visible(camera), expected)
    # The depth table's path: the numpy estimate and the compiled kernel drop the same ones.
    table = ruled.depth_table()
    ids, weights = ruled.estimated_visible(camera, table)
    np.testing.assert_array_equal(np.sort(ids), expected)
    assert np.all(weights == 1.0)  # nothing occludes a plane
    from nbvplan.fitness import CoverageState
    from nbvplan.table_scoring import table_fitness

    state = CoverageState(ruled.points_w)
    alpha = state.alpha[0]  # every vertex unseen: the same weight for all
    kernel = table_fitness(state, "visibility", camera, ruled, table)
    assert kernel / alpha == pytest.approx(len(expected), abs=1e-6)
    assert table_fitness(state, "visibility", camera, VertexVisibility(scene), table) / alpha \
        == pytest.approx(len(free), abs=1e-6)


@pytest.mark.parametrize("limit", [0.0, -1.0, float("nan"), float("inf")])
def test_max_gsd_must_be_a_positive_finite_number(limit):
    scene, _ = _tilted_plane(10.0)
    with pytest.raises(InputError, match="max_gsd_m"):
        VertexVisibility(scene, max_gsd_m=limit)
