import numpy as np
import pytest
from conftest import box, combine, grid_plane
from reference import brute_force_visible

from nbvplan.camera import Camera, Intrinsics
from nbvplan.scene import Scene
from nbvplan.visibility import SkyTable, VertexVisibility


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


def test_sky_table_rows_are_rays_to_the_bin_centres(toy_scene):
    vis = VertexVisibility(toy_scene)
    sky = vis.sky_table(grid=8)
    rng = np.random.default_rng(3)
    ids = rng.choice(toy_scene.n_vertices, 60, replace=False)
    directions = SkyTable.bin_directions(8)
    assert np.all(directions[..., 2] >= 0)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=-1), 1.0)
    for vertex in ids:
        i, j = rng.integers(0, 8, size=2)
        # A camera far along the bin's direction, above everything: its segment to the vertex
        # is blocked exactly when the table says the sky ray is.
        far = toy_scene.vertices_m[vertex] + 200.0 * directions[i, j]
        blocked = toy_scene.segments_occluded(far, toy_scene.vertices_m[vertex][None])[0]
        assert sky.clear[sky.rows([vertex])[0], i, j] == (not blocked)
        # At a bin centre the bilinear lookup returns the bin itself.
        value = sky.clear_fraction(np.array([vertex]), directions[i, j][None])
        assert value[0] == pytest.approx(float(sky.clear[sky.rows([vertex])[0], i, j]))


def test_sky_estimate_agrees_with_exact_visibility(toy_scene, intrinsics):
    rng = np.random.default_rng(4)
    vis = VertexVisibility(toy_scene)
    sky = vis.sky_table()
    agreement = []
    for _ in range(10):
        cam = Camera(rng.uniform([0, 0, 10], [20, 20, 25]), rng.uniform(-90, -30),
                     rng.uniform(0, 360), intrinsics)
        exact = np.zeros(vis.n_points)
        exact[vis.visible(cam)] = 1.0
        estimate = np.zeros(vis.n_points)
        ids, weights = vis.estimated_visible(cam, sky)
        estimate[ids] = weights
        assert np.all((weights > 0) & (weights <= 1))
        in_view = vis.in_frustum(cam)
        agreement.append(1 - np.abs(exact - estimate)[in_view].mean())
    assert np.median(agreement) > 0.95
    # Built once per scene: a second visibility object on the same scene reuses it.
    assert VertexVisibility(toy_scene).sky_table() is sky


def test_sky_table_is_cast_only_for_requested_vertices(toy_scene):
    from nbvplan.scene import Scene

    scene = Scene.from_arrays(toy_scene.vertices_m, toy_scene.faces)
    table = VertexVisibility(scene, np.arange(10)).sky_table(grid=4)
    assert table.n_rows == 10 and table.clear.shape == (10, 4, 4)
    first_rows = table.rows(np.arange(10)).copy()
    VertexVisibility(scene, np.arange(5, 20)).sky_table(grid=4)
    assert table.n_rows == 20
    # Rows already cast keep their place; only the new vertices were added.
    np.testing.assert_array_equal(table.rows(np.arange(10)), first_rows)
    assert sorted(table.rows(np.arange(20))) == list(range(20))
    with pytest.raises(ValueError, match="before it was cast"):
        table.rows([25])
