import math

import numpy as np
import pytest

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.fitness import (
    CoverageState,
    GeometryPrior,
    VisibilityWeights,
    information_terms,
    log_det_packed,
)
from nbvplan.table_scoring import table_fitness, table_fitness_poses

K = Intrinsics(width_px=200, height_px=200, focal_px=100.0)


def test_alpha_matches_the_paper():
    alpha = VisibilityWeights().alpha(np.array([0, 1, 2, 3, 6]))
    expected = [(1 - math.tanh(m - 3)) / 2 for m in (0, 1, 2, 3, 6)]
    np.testing.assert_allclose(alpha, expected)
    assert alpha[3] == 0.5
    assert np.all(np.diff(alpha) < 0)


def test_visibility_fitness_two_cameras_by_hand():
    state = CoverageState(np.zeros((4, 3)) + [0, 0, 0])
    cam = Camera((0, 0, 10), -90, 0, K)
    state.add_view(cam, np.array([0, 1]))
    state.add_view(cam, np.array([1]))
    assert state.view_counts.tolist() == [1, 2, 0, 0]
    by_hand = (1 + math.tanh(2)) / 2 + (1 + math.tanh(1)) / 2 + (1 + math.tanh(3)) / 2
    assert state.visibility_fitness(np.array([0, 1, 2])) == pytest.approx(by_hand, rel=1e-12)
    assert state.fitness("visibility", cam, np.array([], dtype=int)) == 0.0


def test_geometry_fitness_two_cameras_by_hand():
    # A nadir camera and a horizontal one, both 10 m from the point, at right angles:
    # A^T A = (f/10)^2 diag(1, 1, 0) and (f/10)^2 diag(1, 0, 1).
    point = np.zeros((1, 3))
    nadir = Camera((0, 0, 10), -90, 0, K)
    side = Camera((0, -10, 0), 0, 0, K)
    s = (K.focal_px / 10) ** 2
    np.testing.assert_allclose(information_terms(nadir, point), [[s, 0, 0, s, 0, 0]], atol=1e-9)
    np.testing.assert_allclose(information_terms(side, point), [[s, 0, 0, 0, 0, s]], atol=1e-9)
    state = CoverageState(point, prior=GeometryPrior(eps=1.0))
    assert state.total_log_det == 0.0  # log det(1 * Id)
    state.add_view(nadir, np.array([0]))
    assert state.total_log_det == pytest.approx(math.log((s + 1) * (s + 1) * 1))
    j_d = state.geometry_fitness(side, np.array([0]))
    assert j_d == pytest.approx(math.log((2 * s + 1) * (s + 1) * (s + 1)), rel=1e-12)
    assert state.fitness("geometry", side, np.array([], dtype=int)) == state.total_log_det


def test_information_terms_equal_full_jacobian_products():
    rng = np.random.default_rng(0)
    cam = Camera((2, 3, 25), -55, 71, K)
    points = rng.uniform([-5, -5, 0], [5, 5, 3], size=(30, 3))
    jac = cam.projection_jacobian(points)
    full = np.einsum("nki,nkj->nij", jac, jac)
    packed = information_terms(cam, points)
    iu = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    np.testing.assert_allclose(packed, np.stack([full[:, i, j] for i, j in iu], axis=1))


def test_log_det_packed_matches_slogdet():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(200, 4, 3)) * rng.uniform(0.1, 30, size=(200, 1, 1))
    full = np.einsum("nki,nkj->nij", a, a)
    packed = np.stack([full[:, 0, 0], full[:, 0, 1], full[:, 0, 2], full[:, 1, 1],
                       full[:, 1, 2], full[:, 2, 2]], axis=1)
    sign, expected = np.linalg.slogdet(full + 0.5 * np.eye(3))
    assert np.all(sign > 0)
    np.testing.assert_allclose(log_det_packed(packed, 0.5), expected, rtol=1e-10)


def test_incremental_state_equals_recomputation():
    rng = np.random.default_rng(2)
    points = rng.uniform([0, 0, 0], [10, 10, 2], size=(100, 3))
    cams = [Camera(rng.uniform([0, 0, 10], [10, 10, 20]), rng.uniform(-90, -40),
                   rng.uniform(0, 360), K) for _ in range(5)]
    seen = [np.flatnonzero(c.in_image(points)) for c in cams]
    state = CoverageState(points)
    for c, s in zip(cams, seen, strict=True):
        state.add_view(c, s)
    counts = np.zeros(100, int)
    info = np.zeros((100, 3, 3))
    for c, s in zip(cams, seen, strict=True):
        counts[s] += 1
        jac = c.projection_jacobian(points[s])
        info[s] += np.einsum("nki,nkj->nij", jac, jac)
    np.testing.assert_array_equal(state.view_counts, counts)
    np.testing.assert_allclose(state.alpha, VisibilityWeights().alpha(counts))
    expected = np.linalg.slogdet(info + np.eye(3))[1]
    np.testing.assert_allclose(state.log_det, expected, rtol=1e-9, atol=1e-9)
    assert state.total_log_det == pytest.approx(expected.sum(), rel=1e-10)


def test_bad_parameters():
    with pytest.raises(InputError):
        VisibilityWeights(slope=0)
    with pytest.raises(InputError):
        GeometryPrior(eps=-1)
    with pytest.raises(InputError, match="fitness"):
        CoverageState(np.zeros((1, 3))).fitness("nope", Camera((0, 0, 1), -90, 0, K), [0])


@pytest.mark.parametrize("max_gsd_m", [None, 0.08])
@pytest.mark.parametrize("kind", ["visibility", "geometry"])
def test_table_kernel_equals_the_numpy_estimate(toy_scene, kind, max_gsd_m):
    from nbvplan.scene import Scene
    from nbvplan.visibility import VertexVisibility

    rng = np.random.default_rng(5)
    scene = Scene.from_arrays(toy_scene.vertices_m, toy_scene.faces)  # a table of its own
    # With the resolution rule (8 cm: at 160 px and 70 degrees, 9 m straight ahead) too.
    vis = VertexVisibility(scene, max_gsd_m=max_gsd_m)
    table = vis.depth_table(grid=16)
    k = Intrinsics.from_hfov(160, 120, 70.0)
    state = CoverageState(vis.points_w)
    for _ in range(3):
        cam = Camera(rng.uniform([0, 0, 10], [20, 20, 25]), -90, 0, k)
        state.add_view(cam, vis.visible(cam))
    # Cameras above the trees and among them (the boxes reach 4 m): the table answers both.
    dropped = 0
    for z_range in ([10, 25], [1, 5]):
        for _ in range(6):
            cam = Camera(rng.uniform([0, 0, z_range[0]], [20, 20, z_range[1]]),
                         rng.uniform(-90, -20), rng.uniform(0, 360), k)
            kernel = table_fitness(state, kind, cam, vis, table)
            visible, weights = vis.estimated_visible(cam, table)
            expected = state.fitness(kind, cam, visible, weights)
            assert kernel == pytest.approx(expected, rel=1e-9, abs=1e-9)
            if max_gsd_m is not None:
                # What the estimate keeps is fine enough, and the rule did drop some.
                gsd = cam.footprint_m(vis.points_w[visible],
                                      scene.vertex_normals()[vis.vertex_ids[visible]])
                assert np.all(gsd <= max_gsd_m)
                dropped += len(VertexVisibility(scene).estimated_visible(cam, table)[0]) \
                    - len(visible)
    assert max_gsd_m is None or dropped > 0


@pytest.mark.parametrize("kind", ["visibility", "geometry"])
def test_batch_table_kernel_equals_one_camera_at_a_time_and_threads_agree(toy_scene, kind):
    from nbvplan.camera import rotation_cam_from_world
    from nbvplan.scene import Scene
    from nbvplan.visibility import VertexVisibility

    rng = np.random.default_rng(6)
    k = Intrinsics.from_hfov(160, 120, 70.0)
    genes = np.column_stack([rng.uniform([-5, -5, 2], [25, 25, 25], size=(12, 3)),
                             rng.uniform(-90, -20, 12), rng.uniform(-180, 180, 12)])
    rotations = rotation_cam_from_world(np.radians(genes[:, 3]), np.radians(genes[:, 4]))
    placed = [Camera(rng.uniform([0, 0, 10], [20, 20, 25]), -90, 0, k) for _ in range(2)]
    results = []
    for threads in (1, 2):
        # A fresh table each time: the rays are cast while scoring, in whatever order the
        # threads ask for them, and the scores must not depend on it.
        scene = Scene.from_arrays(toy_scene.vertices_m, toy_scene.faces)
        vis = VertexVisibility(scene, np.arange(0, scene.n_vertices, 3))
        table = vis.depth_table(grid=12)
        state = CoverageState(vis.points_w)
        for cam in placed:
            state.add_view(cam, vis.visible(cam))
        results.append(table_fitness_poses(state, kind, genes[:, :3], rotations, k, vis, table,
                                           n_threads=threads))
    np.testing.assert_array_equal(results[0], results[1])
    one_by_one = [table_fitness(state, kind, Camera(g[:3], g[3], g[4], k), vis, table)
                  for g in genes]
    np.testing.assert_allclose(results[1], one_by_one, rtol=1e-12)
    assert len(set(np.round(results[1], 6))) > 6  # the poses differ, and so do their scores
