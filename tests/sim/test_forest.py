"""The forest generator: determinism, labels, where trees and targets go, the nadir grid."""

import dataclasses

import numpy as np
import pytest

from nbvplan.errors import InputError
from nbvplan.scene import FaceLabel, Scene
from nbvplan.sim.forest import (
    BENCHMARK_CONFIG,
    DEFAULT_NADIR_ALTITUDE_M,
    Forest,
    ForestConfig,
    Posture,
    default_intrinsics,
    generate_forest,
    initial_nadir_cameras,
)

SMALL = ForestConfig(area_size_m=(12.0, 12.0), n_targets=8)
HILLY = dataclasses.replace(SMALL, terrain_relief_m=1.0, terrain_wavelength_m=12.0)


def forest_of(config: ForestConfig, seed: int) -> Forest:
    return generate_forest(config, np.random.default_rng(seed))


@pytest.fixture(scope="module")
def small_forest() -> Forest:
    return forest_of(SMALL, 4)


@pytest.fixture(scope="module")
def hilly_forest() -> Forest:
    return forest_of(HILLY, 5)


@pytest.fixture(scope="module")
def default_forest() -> Forest:
    return forest_of(ForestConfig(), 0)


# --- determinism -------------------------------------------------------------------------------

def test_same_seed_same_forest_to_the_bit():
    a, b = forest_of(SMALL, 11), forest_of(SMALL, 11)
    np.testing.assert_array_equal(a.scene.vertices_m, b.scene.vertices_m)
    np.testing.assert_array_equal(a.scene.faces, b.scene.faces)
    np.testing.assert_array_equal(a.scene.face_labels, b.scene.face_labels)
    assert a.trees == b.trees
    for ta, tb in zip(a.targets, b.targets, strict=True):
        np.testing.assert_array_equal(ta.vertices_m, tb.vertices_m)
        assert ((ta.heading_deg, ta.posture, ta.centre_m)
                == (tb.heading_deg, tb.posture, tb.centre_m))


def test_different_seed_different_forest():
    a, b = forest_of(SMALL, 11), forest_of(SMALL, 12)
    assert a.trees != b.trees
    assert a.scene.n_vertices != b.scene.n_vertices or not np.array_equal(
        a.scene.vertices_m, b.scene.vertices_m)
    assert [t.centre_m for t in a.targets] != [t.centre_m for t in b.targets]


def test_target_count_does_not_reshuffle_the_trees():
    a = forest_of(SMALL, 7)
    b = forest_of(dataclasses.replace(SMALL, n_targets=3), 7)
    np.testing.assert_array_equal(a.scene.vertices_m, b.scene.vertices_m)
    assert len(b.targets) == 3


# --- mesh and labels ---------------------------------------------------------------------------

def test_every_face_labelled_ground_trunk_or_foliage(small_forest):
    labels = small_forest.scene.face_labels
    assert labels is not None and labels.shape == (small_forest.scene.n_faces,)
    present = set(np.unique(labels).tolist())
    assert present == {FaceLabel.GROUND, FaceLabel.TRUNK, FaceLabel.FOLIAGE}
    assert small_forest.scene.dropped_faces == 0


def test_scene_with_targets_labels_and_ids(small_forest):
    scene = small_forest.scene_with_targets()
    ids = small_forest.face_target_ids()
    assert ids.shape == (scene.n_faces,) and ids.dtype == np.int32
    np.testing.assert_array_equal(scene.face_labels == FaceLabel.TARGET, ids >= 0)
    counts = np.bincount(ids[ids >= 0], minlength=len(small_forest.targets))
    assert counts.tolist() == [len(t.faces) for t in small_forest.targets]
    # The forest's own faces come first, unchanged.
    n = small_forest.scene.n_faces
    np.testing.assert_array_equal(scene.face_labels[:n], small_forest.scene.face_labels)
    assert small_forest.scene_with_targets() is scene  # cached


def test_per_target_scenes_hold_only_that_target(small_forest):
    scenes = small_forest.target_scenes()
    assert len(scenes) == len(small_forest.targets)
    for target, scene in zip(small_forest.targets, scenes, strict=True):
        np.testing.assert_array_equal(scene.vertices_m, target.vertices_m)
        assert (scene.face_labels == FaceLabel.TARGET).all()


def test_target_boxes_are_closed_and_outward_facing(small_forest):
    for target in small_forest.targets:
        corners = target.vertices_m[target.faces]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        # Outward: each box's face normal points away from that box's centre.
        for box in range(len(target.faces) // 12):
            centre = target.vertices_m[8 * box:8 * box + 8].mean(axis=0)
            rows = slice(12 * box, 12 * box + 12)
            outward = ((corners[rows].mean(axis=1) - centre) * normals[rows]).sum(axis=1)
            assert (outward > 0).all()


def test_default_forest_size_and_mix(default_forest):
    scene = default_forest.scene
    assert 30_000 <= scene.n_faces <= 80_000
    assert scene.n_vertices <= 80_000
    assert len(default_forest.targets) == 100
    assert {t.posture for t in default_forest.targets} == set(Posture)
    assert {tree.crown_shape for tree in default_forest.trees} == {"ellipsoid", "cone", "irregular"}
    assert default_forest.area_m == (0.0, 0.0, 30.0, 30.0)


def test_benchmark_config_is_about_200k_faces():
    forest = forest_of(BENCHMARK_CONFIG, 0)
    assert 150_000 <= forest.scene.n_faces <= 260_000


# --- where things are --------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["small_forest", "hilly_forest"])
def test_targets_lie_under_a_crown_and_below_it(name, request):
    forest = request.getfixturevalue(name)
    fraction = forest.config.target_crown_fraction
    for target in forest.targets:
        top = target.vertices_m[:, 2].max()
        under = [tree for tree in forest.trees
                 if np.hypot(target.centre_m[0] - tree.base_m[0],
                             target.centre_m[1] - tree.base_m[1])
                 <= fraction * tree.crown_radius_m + 1e-9
                 and top < tree.crown_base_z_m]
        assert under, f"target {target.index} is under no crown"


@pytest.mark.parametrize("name", ["small_forest", "hilly_forest"])
def test_targets_rest_on_the_ground(name, request):
    forest = request.getfixturevalue(name)
    for target in forest.targets:
        v = target.vertices_m
        above_ground = v[:, 2] - forest.terrain.height_m(v[:, :2])
        # The bottom corners sit a little (a few cm) into the ground, none floats above it.
        assert -0.03 < above_ground.min() <= 0.0
        bottom = above_ground < 0.05
        np.testing.assert_allclose(above_ground[bottom], above_ground.min(), atol=1e-9)
        assert target.centre_m[2] == pytest.approx(
            forest.terrain.height_m(np.array([target.centre_m[:2]]))[0])


def _box_footprints(target):
    """Each box's bottom face as a (4, 2) convex polygon, counter-clockwise."""
    return [target.vertices_m[8 * b:8 * b + 4, :2] for b in range(len(target.vertices_m) // 8)]


def _polygon_distance(point, polygon):
    """Distance from a point to a convex CCW polygon (0 inside)."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    rel = point - polygon
    if (edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0).all():
        return 0.0
    t = np.clip((rel * edges).sum(axis=1) / (edges * edges).sum(axis=1), 0.0, 1.0)
    return float(np.min(np.hypot(*(rel - t[:, None] * edges).T)))


def _convex_overlap(a, b):
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for axis in np.column_stack([-edges[:, 1], edges[:, 0]]):
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def test_targets_clear_of_trunks_and_of_each_other(small_forest):
    forest = small_forest
    for target in forest.targets:
        for polygon in _box_footprints(target):
            for tree in forest.trees:
                assert _polygon_distance(np.array(tree.base_m[:2]), polygon) > tree.trunk_radius_m
    for i, a in enumerate(forest.targets):
        for b in forest.targets[i + 1:]:
            for pa in _box_footprints(a):
                for pb in _box_footprints(b):
                    assert not _convex_overlap(pa, pb), (a.index, b.index)


def test_targets_inside_the_area(default_forest):
    for target in default_forest.targets:
        xy = target.vertices_m[:, :2]
        assert (xy >= 0).all() and (xy <= 30).all()


def test_no_leaf_below_its_crown_base(small_forest):
    foliage = small_forest.scene.faces[small_forest.scene.face_labels == FaceLabel.FOLIAGE]
    z = small_forest.scene.vertices_m[np.unique(foliage), 2]
    assert z.min() >= min(t.crown_base_z_m for t in small_forest.trees) - 1e-9


def test_terrain_height_matches_the_ground_mesh(hilly_forest):
    terrain = hilly_forest.terrain
    vertices, faces = terrain.vertices_faces()
    np.testing.assert_allclose(terrain.height_m(vertices[:, :2]), vertices[:, 2], atol=1e-12)
    ground = Scene.from_arrays(vertices, faces)
    xy = np.random.default_rng(0).uniform(0.01, 11.99, (500, 2))
    _, distance = ground.cast_rays(np.column_stack([xy, np.full(len(xy), 50.0)]),
                                   np.tile([0.0, 0.0, -1.0], (len(xy), 1)))
    np.testing.assert_allclose(50.0 - distance, terrain.height_m(xy), atol=1e-4)
    relief = terrain.heights_m
    assert 0.2 < relief.max() - relief.min() <= 2.0
    # Normals up: seen from above, every ground face runs counter-clockwise.
    corners = vertices[faces]
    assert (np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])[:, 2] > 0).all()


def test_hills_of_30_m_keep_trees_leaves_and_targets_on_the_ground():
    config = dataclasses.replace(ForestConfig(), terrain_relief_m=30.0, n_targets=40)
    forest = forest_of(config, 2)
    heights = forest.terrain.heights_m
    assert heights.max() - heights.min() > 15.0  # hills, not gentle terrain
    slope = np.hypot(*np.gradient(heights, *forest.terrain.spacing_m))
    assert np.degrees(np.arctan(slope.max())) < 45.0  # the wavelength grew with the relief
    scene, terrain = forest.scene, forest.terrain
    # No leaf is buried uphill of its trunk, and every trunk's foot is below the ground.
    foliage = np.unique(scene.faces[scene.face_labels == FaceLabel.FOLIAGE])
    leaves = scene.vertices_m[foliage]
    assert np.all(leaves[:, 2] >= terrain.height_m(leaves[:, :2]) + 0.3 - 1e-6)
    trunks = np.unique(scene.faces[scene.face_labels == FaceLabel.TRUNK])
    feet = scene.vertices_m[trunks]
    feet = feet[feet[:, 2] < np.array([t.base_m[2] for t in forest.trees]).max()]
    lowest = feet[feet[:, 2] <= terrain.height_m(feet[:, :2])]
    assert len(lowest) >= 8 * len(forest.trees)  # all 8 corners of every trunk's foot
    # Targets lie on the ground under their crowns; the nadir grid flies 30 m above the ground.
    assert len(forest.targets) == 40
    for target in forest.targets:
        assert target.centre_m[2] == pytest.approx(terrain.height_m(
            np.array([target.centre_m[:2]]))[0])
    for camera in initial_nadir_cameras(forest):
        ground = terrain.height_m(np.array([camera.position_m[:2]]))[0]
        assert camera.position_m[2] - ground == pytest.approx(DEFAULT_NADIR_ALTITUDE_M)


def test_flat_by_default(small_forest):
    assert (small_forest.terrain.heights_m == 0).all()


# --- nadir grid --------------------------------------------------------------------------------

def test_initial_nadir_grid(default_forest):
    k = default_intrinsics()
    assert (k.width_px, k.height_px) == (640, 480)
    cameras = initial_nadir_cameras(default_forest, k)
    assert [c.name for c in cameras] == [f"init_{i:02d}" for i in range(36)]
    xy = np.array([c.position_m[:2] for c in cameras])
    np.testing.assert_allclose(np.unique(xy[:, 0]), [2.5, 7.5, 12.5, 17.5, 22.5, 27.5])
    np.testing.assert_allclose(xy[:6, 1], 2.5)        # row by row from the south-west, x fastest
    np.testing.assert_allclose(xy[:6, 0], [2.5, 7.5, 12.5, 17.5, 22.5, 27.5])
    assert all(c.pitch_deg == -90 and c.yaw_deg == 0 for c in cameras)
    assert all(c.position_m[2] == pytest.approx(DEFAULT_NADIR_ALTITUDE_M) for c in cameras)
    # Together the views cover the whole area of interest on the ground.
    g = np.linspace(0.0, 30.0, 31)
    ground = np.column_stack([np.repeat(g, 31), np.tile(g, 31), np.zeros(31 * 31)])
    covered = np.zeros(len(ground), dtype=bool)
    for camera in cameras:
        covered |= camera.in_image(ground)
    assert covered.all()


def test_nadir_grid_follows_the_terrain(hilly_forest):
    cameras = initial_nadir_cameras(hilly_forest, altitude_m=20.0, grid=3)
    assert [c.name for c in cameras] == [f"init_{i:02d}" for i in range(9)]
    for camera in cameras:
        ground = hilly_forest.terrain.height_m(np.array([camera.position_m[:2]]))[0]
        assert camera.position_m[2] == pytest.approx(ground + 20.0)


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"altitude_m": 0.0}, "altitude_m"),
    ({"altitude_m": float("nan")}, "altitude_m"),
    ({"grid": 0}, "grid"),
])
def test_nadir_grid_rejects_bad_input(small_forest, kwargs, field):
    with pytest.raises(InputError) as info:
        initial_nadir_cameras(small_forest, **kwargs)
    assert info.value.field == field


# --- configuration -----------------------------------------------------------------------------

@pytest.mark.parametrize(("changes", "field"), [
    ({"trees_per_hectare": -1.0}, "trees_per_hectare"),
    ({"area_size_m": (30.0,)}, "area_size_m"),
    ({"area_size_m": (0.0, 30.0)}, "area_size_m"),
    ({"crown_radius_m": (3.0, 2.0)}, "crown_radius_m"),
    ({"crown_base_height_m": (1.0, 3.0)}, "crown_base_height_m"),
    ({"trunk_height_m": (4.0, 9.0)}, "trunk_height_m"),
    ({"crown_shape_weights": (0.0, 0.0, 0.0)}, "crown_shape_weights"),
    ({"posture_weights": (1.0, -1.0)}, "posture_weights"),
    ({"n_targets": 2.5}, "n_targets"),
    ({"n_targets": True}, "n_targets"),
    ({"leaf_max_tilt_deg": 91.0}, "leaf_max_tilt_deg"),
    ({"ground_spacing_m": 0.0}, "ground_spacing_m"),
    ({"ground_spacing_m": 8.0, "area_size_m": (10.0, 10.0)}, "ground_spacing_m"),
    ({"target_size_m": (1.8, 0.5, float("inf"))}, "target_size_m"),
    ({"leaf_area_density_m2_per_m3": "dense"}, "leaf_area_density_m2_per_m3"),
])
def test_config_rejects_out_of_range(changes, field):
    with pytest.raises(InputError) as info:
        ForestConfig(**changes)
    assert info.value.field == field


def test_config_defaults_are_valid_and_normalised():
    config = ForestConfig(trees_per_hectare=500, crown_radius_m=[2, 3])
    assert config.trees_per_hectare == 500.0 and config.crown_radius_m == (2.0, 3.0)
    assert ForestConfig().n_trees == round(650 * 0.09)


def test_generation_says_which_field_to_relax():
    # Within 0.1 crown radii of a trunk no body fits clear of it.
    crowded = ForestConfig(area_size_m=(6.0, 6.0), trees_per_hectare=300, n_targets=3,
                           target_crown_fraction=0.1)
    with pytest.raises(InputError) as info:
        generate_forest(crowded, np.random.default_rng(0))
    assert info.value.field == "n_targets"
    with pytest.raises(InputError) as info:
        generate_forest(ForestConfig(trees_per_hectare=0), np.random.default_rng(0))
    assert info.value.field == "n_targets"
    with pytest.raises(InputError) as info:
        generate_forest(ForestConfig(area_size_m=(6.0, 6.0), trees_per_hectare=5000,
                                     min_trunk_spacing_m=3.0), np.random.default_rng(0))
    assert info.value.field == "trees_per_hectare"
    with pytest.raises(InputError) as info:
        generate_forest(SMALL, None)
    assert info.value.field == "rng"


def test_forest_without_targets():
    forest = forest_of(dataclasses.replace(SMALL, n_targets=0), 1)
    assert forest.targets == ()
    assert forest.scene_with_targets().n_faces == forest.scene.n_faces
    assert (forest.face_target_ids() == -1).all()


# --- targets from a lost-person prior ----------------------------------------------------------

def test_targets_drawn_from_a_prior_lie_where_it_says_and_leave_the_trees_alone():
    config = dataclasses.replace(SMALL, area_size_m=(40.0, 40.0), n_targets=40)
    plain = generate_forest(config, np.random.default_rng(2))
    rings = (2.0, 4.0, 6.0, 8.0)
    drawn = generate_forest(config, np.random.default_rng(2), rings)
    np.testing.assert_array_equal(plain.scene.vertices_m, drawn.scene.vertices_m)
    assert plain.target_prior is None and drawn.target_prior.radii_m == rings
    ipp = np.array(drawn.target_prior.centre_m)
    assert (0 <= ipp).all() and (ipp <= 40).all()
    distance = np.hypot(*(np.array([t.centre_m[:2] for t in drawn.targets]) - ipp).T)
    # Nothing beyond the outer ring (2 x R95); far nearer the IPP than uniform targets are.
    assert len(drawn.targets) == 40 and distance.max() < 16.0
    uniform = np.hypot(*(np.array([t.centre_m[:2] for t in plain.targets]) - ipp).T)
    assert np.median(distance) < 0.5 * np.median(uniform)
    again = generate_forest(config, np.random.default_rng(2), rings)
    assert [t.centre_m for t in again.targets] == [t.centre_m for t in drawn.targets]
