"""The forest generator: determinism, labels, where trees and targets go, the nadir grid; the
surround and the understory, and the island they leave as it was."""

import dataclasses
import hashlib
import math

import numpy as np
import pytest

from nbvplan.errors import InputError
from nbvplan.scene import FaceLabel, Scene
from nbvplan.sim.forest import (
    BENCHMARK_CONFIG,
    DEFAULT_NADIR_ALTITUDE_M,
    TARGET_SINK_M,
    Forest,
    ForestConfig,
    Posture,
    default_intrinsics,
    generate_forest,
    initial_nadir_cameras,
)
from nbvplan.sim.forest_config import (
    DEFAULT_SURROUND_M,
    UNDERSTORY_KINDS,
    island,
    understory_kind,
)

# The island (no surround, no understory): the paper's world, which the tests of the trees and
# targets themselves use; the surround and the understory have their own tests below.
SMALL = island(ForestConfig(area_size_m=(12.0, 12.0), n_targets=8))
HILLY = dataclasses.replace(SMALL, terrain_relief_m=1.0, terrain_wavelength_m=12.0)
# A small forest that goes on 8 m beyond its area, with the default understory.
SMALL_FOREST = ForestConfig(area_size_m=(16.0, 16.0), n_targets=20, surround_m=8.0)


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
    # The 30 m area inside 20 m of surround (5.4 times the island's ground) with its understory.
    assert 200_000 <= scene.n_faces <= 350_000
    assert scene.n_vertices <= 380_000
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
    config = island(ForestConfig(terrain_relief_m=30.0, n_targets=40))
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
    # 30 m above the ground under each (its roughness too), over the area, not the surround.
    ground = default_forest.terrain.height_m(xy)
    np.testing.assert_allclose([c.position_m[2] for c in cameras],
                               ground + DEFAULT_NADIR_ALTITUDE_M)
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
    ({"surround_m": -1.0}, "surround_m"),
    ({"surround_m": float("nan")}, "surround_m"),
    ({"surround_m": 500.0}, "surround_m"),
    ({"shrub_cover": 1.0}, "shrub_cover"),
    ({"shrub_height_m": (2.0, 1.0)}, "shrub_height_m"),
    ({"dead_branches_per_m": -0.5}, "dead_branches_per_m"),
    ({"logs_per_hectare": float("inf")}, "logs_per_hectare"),
    ({"ground_roughness_m": 2.0}, "ground_roughness_m"),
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


# --- the island, as it was ---------------------------------------------------------------------

# Digests of the generator's output before the surround and the understory existed (commit
# f2a40c3), for seed 1 of the default forest and seed 2 of 30 m hills: vertices rounded to the
# micrometre (so that the last bit of a sine on another CPU does not matter), faces, labels
# and the targets' vertices. The same script on the generator of today, with the bits unrounded,
# also gave the same digests as then.
ISLAND_DIGESTS = {
    (0.0, 1): (47_248, "e2c76710e6682b1b7b744ddfdcd985e345d1fd5fc5d08a0e4dedbe1ee4de5583"),
    (30.0, 2): (40_546, "1d69525dc269608d1d80c05c8d1a97f1a7ff78808dfde476e29f2af988cc8e6f"),
}


def _digest(forest: Forest) -> str:
    h = hashlib.sha256()
    h.update(np.round(forest.scene.vertices_m, 6).tobytes())
    h.update(forest.scene.faces.astype(np.int64).tobytes())
    h.update(forest.scene.face_labels.tobytes())
    for target in forest.targets:
        h.update(np.round(target.vertices_m, 6).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize(("relief", "seed"), list(ISLAND_DIGESTS))
def test_the_island_is_the_forest_the_generator_made_before(relief, seed):
    forest = forest_of(island(ForestConfig(terrain_relief_m=relief)), seed)
    faces, digest = ISLAND_DIGESTS[relief, seed]
    assert forest.scene.n_faces == faces
    assert _digest(forest) == digest
    assert forest.shrubs == () and forest.logs == ()
    assert forest.face_ranges["ground"] == (0, 7_200)
    assert all(forest.face_ranges[part][0] == forest.face_ranges[part][1]
               for part in forest.face_ranges if part not in ("ground", "trunks", "crowns"))


def test_spawning_more_streams_keeps_the_islands_four():
    # Generator.spawn draws the next children of the seed's SeedSequence: the terrain, tree,
    # leaf and target streams are the same whether 4 or 6 are spawned.
    four = np.random.default_rng(5).spawn(4)
    six = np.random.default_rng(5).spawn(6)
    for a, b in zip(four, six[:4], strict=True):
        assert a.bit_generator.state == b.bit_generator.state
    assert six[4].bit_generator.state != six[3].bit_generator.state


# --- a forest that goes on ---------------------------------------------------------------------

def _area_parts(forest: Forest) -> dict:
    """The faces' corners (F, 3, 3) of the parts drawn for the area."""
    scene = forest.scene
    return {part: scene.vertices_m[scene.faces[slice(*forest.face_ranges[part])]]
            for part in ("trunks", "crowns", "shrubs", "branches", "logs")}


@pytest.mark.parametrize("relief", [0.0, 1.5])
def test_the_stand_inside_the_area_is_the_same_at_every_surround(relief):
    base = dataclasses.replace(SMALL_FOREST, terrain_relief_m=relief, terrain_wavelength_m=10.0)
    forests = [forest_of(dataclasses.replace(base, surround_m=s), 3) for s in (0.0, 8.0, 13.0)]
    island_forest = forests[0]
    inside = [t for t in island_forest.trees]
    assert all(t.in_area for t in inside) and len(inside) == base.n_trees
    for forest in forests[1:]:
        assert forest.trees[:len(inside)] == tuple(inside)
        assert not any(t.in_area for t in forest.trees[len(inside):])
        for a, b in zip(island_forest.targets, forest.targets, strict=True):
            np.testing.assert_array_equal(a.vertices_m, b.vertices_m)
            assert (a.centre_m, a.heading_deg, a.posture) == (b.centre_m, b.heading_deg,
                                                               b.posture)
        assert forest.shrubs[:len(island_forest.shrubs)] == island_forest.shrubs
        assert forest.logs[:len(island_forest.logs)] == island_forest.logs
        mine, theirs = _area_parts(island_forest), _area_parts(forest)
        # Every leaf of the area's crowns, to the bit; the trunks too, but for the corners
        # buried beside a trunk at the area's edge (the island has no ground beyond it).
        np.testing.assert_array_equal(mine["crowns"], theirs["crowns"])
        trunks_a, trunks_b = mine["trunks"], theirs["trunks"]
        differ = (trunks_a != trunks_b).any(axis=(1, 2))
        assert differ.sum() <= 0.1 * len(differ)
        corners = trunks_a[differ].reshape(-1, 3)
        off = corners[(trunks_a[differ] != trunks_b[differ]).any(axis=2).ravel()]
        assert (off[:, 2] < island_forest.terrain.height_m(off[:, :2])).all()
        if relief == 0.0:
            np.testing.assert_array_equal(mine["logs"], theirs["logs"])
        # The ground inside the area: the same heights.
        grid = forest.terrain
        i0, j0 = grid.origin_index
        ny, nx = island_forest.terrain.heights_m.shape
        np.testing.assert_array_equal(grid.heights_m[j0:j0 + ny, i0:i0 + nx],
                                      island_forest.terrain.heights_m)


def test_the_surround_continues_trees_terrain_and_ground():
    config = dataclasses.replace(SMALL_FOREST, terrain_relief_m=1.0, terrain_wavelength_m=10.0)
    forest = forest_of(config, 4)
    x0, y0, x1, y1 = forest.terrain.extent_m
    assert (x0, y0, x1, y1) == (-8.0, -8.0, 24.0, 24.0)   # 0.5 m cells: 8 m exactly
    assert forest.area_m == (0.0, 0.0, 16.0, 16.0)
    ground = forest.scene.vertices_m[np.unique(
        forest.scene.faces[slice(*forest.face_ranges["ground"])])]
    assert ground[:, 0].min() == -8.0 and ground[:, 1].max() == 24.0
    # The same density beyond the area as inside it, trees on every side.
    xy = np.array([t.base_m[:2] for t in forest.trees])
    outside = ~np.array([t.in_area for t in forest.trees])
    ring_area = 32.0 ** 2 - 16.0 ** 2
    assert outside.sum() == round(config.trees_per_hectare * ring_area / 1e4)
    assert (xy[outside, 0] < 0).any() and (xy[outside, 0] > 16).any()
    assert (xy[outside, 1] < 0).any() and (xy[outside, 1] > 16).any()
    # Min spacing across the edge; the surround's trunks stay out of the strip along it.
    distance = np.hypot(*(xy[:, None] - xy[None]).T)
    assert distance[~np.eye(len(xy), dtype=bool)].min() >= config.min_trunk_spacing_m
    strip = config.trunk_radius_m[1] + config.target_clearance_m
    beyond = np.maximum(np.maximum(-xy[outside], xy[outside] - 16.0), 0.0)
    assert (np.hypot(*beyond.T) >= strip - 1e-9).all()
    # The relief goes on smoothly: no step where the area's grid ends.
    relief = forest_of(understory_kind(config, "none"), 4).terrain.heights_m
    steps = np.abs(np.diff(relief, axis=1))
    assert steps.max() < 0.5
    # Targets stay inside the area.
    for target in forest.targets:
        assert (target.vertices_m[:, :2] >= 0).all() and (target.vertices_m[:, :2] <= 16).all()


def test_the_default_pose_box_lies_over_forest(default_forest):
    # The area grown by the planner's margin: its margin is under the crowns as much as the area
    # is, and the ground reaches a crown radius past it on every side.
    from nbvplan.pose_box import DEFAULT_AREA_MARGIN_M

    assert default_forest.config.surround_m == DEFAULT_SURROUND_M >= DEFAULT_AREA_MARGIN_M
    lo, hi = -DEFAULT_AREA_MARGIN_M, 30.0 + DEFAULT_AREA_MARGIN_M
    g = np.linspace(lo, hi, 121)
    points = np.column_stack([np.repeat(g, 121), np.tile(g, 121)])
    trees = default_forest.trees
    trunks = np.array([t.base_m[:2] for t in trees])
    radii = np.array([t.crown_radius_m for t in trees])
    under = (np.hypot(*(points[:, None] - trunks[None]).T) <= radii[:, None]).any(axis=0)
    in_area = ((points >= 0) & (points <= 30)).all(axis=1)
    assert under[~in_area].mean() == pytest.approx(under[in_area].mean(), abs=0.05)
    assert under[~in_area].mean() > 0.9
    x0, y0, x1, y1 = default_forest.terrain.extent_m
    assert x0 <= lo - 4.5 and y0 <= lo - 4.5 and x1 >= hi + 4.5 and y1 >= hi + 4.5


def test_a_forest_without_understory_but_with_surround_is_the_island_inside():
    config = understory_kind(SMALL_FOREST, "none")
    forest, isle = forest_of(config, 2), forest_of(island(config), 2)
    scene = forest.scene
    crowns = scene.vertices_m[scene.faces[slice(*forest.face_ranges["crowns"])]]
    np.testing.assert_array_equal(crowns, isle.scene.vertices_m[
        isle.scene.faces[slice(*isle.face_ranges["crowns"])]])
    assert forest.face_ranges["surround crowns"][1] > forest.face_ranges["surround crowns"][0]
    assert set(np.unique(scene.face_labels).tolist()) == {FaceLabel.GROUND, FaceLabel.TRUNK,
                                                          FaceLabel.FOLIAGE}


# --- the understory ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def understory_forest() -> Forest:
    return forest_of(SMALL_FOREST, 6)


def test_the_number_of_targets_changes_only_the_understory_that_makes_way_for_them(
        understory_forest):
    fewer = forest_of(dataclasses.replace(SMALL_FOREST, n_targets=5), 6)
    assert fewer.trees == understory_forest.trees and fewer.shrubs == understory_forest.shrubs
    for part in ("ground", "trunks", "surround trunks", "crowns", "surround crowns"):
        mine = understory_forest.face_ranges[part]
        assert fewer.face_ranges[part][1] - fewer.face_ranges[part][0] == mine[1] - mine[0]
        np.testing.assert_array_equal(
            fewer.scene.vertices_m[fewer.scene.faces[slice(*fewer.face_ranges[part])]],
            understory_forest.scene.vertices_m[understory_forest.scene.faces[slice(*mine)]])
    # Fewer bodies to make way for: more of the shrubs' leaves are there.
    shrubs = [f.face_ranges["shrubs"] for f in (fewer, understory_forest)]
    assert shrubs[0][1] - shrubs[0][0] > shrubs[1][1] - shrubs[1][0]


def test_understory_labels_and_parts(understory_forest):
    forest = understory_forest
    labels = forest.scene.face_labels
    ranges = forest.face_ranges
    assert list(ranges) == ["ground", "trunks", "surround trunks", "logs", "surround logs",
                            "crowns", "surround crowns", "shrubs", "surround shrubs",
                            "branches", "surround branches"]
    assert ranges["surround branches"][1] == forest.scene.n_faces
    expected = {"ground": FaceLabel.GROUND, "trunks": FaceLabel.TRUNK, "logs": FaceLabel.TRUNK,
                "crowns": FaceLabel.FOLIAGE, "shrubs": FaceLabel.FOLIAGE,
                "branches": FaceLabel.FOLIAGE}
    for part, (first, end) in ranges.items():
        assert end > first, part       # every part is there
        assert (labels[first:end] == expected[part.removeprefix("surround ")]).all(), part
    assert forest.scene.dropped_faces == 0
    assert forest.shrubs and forest.logs


def test_understory_kinds_grow_from_none_to_dense():
    faces = {}
    for kind in UNDERSTORY_KINDS:
        forest = forest_of(understory_kind(island(SMALL_FOREST), kind), 1)
        faces[kind] = forest.scene.n_faces
        if kind == "none":
            assert not understory_kind(SMALL_FOREST, kind).has_understory
            np.testing.assert_array_equal(forest.scene.vertices_m,
                                          forest_of(island(SMALL_FOREST), 1).scene.vertices_m)
    assert faces["none"] < faces["light"] < faces["default"] < faces["dense"]
    with pytest.raises(InputError) as info:
        understory_kind(SMALL_FOREST, "jungle")
    assert info.value.field == "understory"


def test_the_understory_leaves_the_trees_and_targets_where_they_were(understory_forest):
    bare = forest_of(understory_kind(SMALL_FOREST, "none"), 6)
    forest = understory_forest
    assert len(bare.trees) == len(forest.trees)
    for a, b in zip(bare.trees, forest.trees, strict=True):
        # The same trees, set on the rough ground.
        assert dataclasses.replace(a, base_m=b.base_m) == b
        assert a.base_m[:2] == b.base_m[:2] and abs(a.base_m[2] - b.base_m[2]) < 0.5
    for a, b in zip(bare.targets, forest.targets, strict=True):
        assert (a.centre_m[:2], a.heading_deg, a.posture) == (b.centre_m[:2], b.heading_deg,
                                                              b.posture)
        # ... lying on the ground there, a little sunk into it.
        low = b.vertices_m[:, 2] - forest.terrain.height_m(b.vertices_m[:, :2])
        np.testing.assert_allclose(low.min(), -TARGET_SINK_M, atol=1e-9)


def test_the_ground_is_rough_by_a_decimetre(understory_forest):
    bare = forest_of(understory_kind(SMALL_FOREST, "none"), 6)
    bumps = understory_forest.terrain.heights_m - bare.terrain.heights_m
    assert bumps.std() == pytest.approx(SMALL_FOREST.ground_roughness_m, rel=0.35)
    # Hummocks, not noise: neighbouring vertices (0.5 m apart) differ by about half the
    # standard deviation (independent heights would differ by 1.13 times it).
    assert np.abs(np.diff(bumps, axis=1)).mean() < 0.7 * bumps.std()


def test_shrubs_cover_the_share_of_ground_asked_for():
    config = dataclasses.replace(island(ForestConfig(area_size_m=(60.0, 60.0), n_targets=0)),
                                 shrub_cover=0.25)
    forest = forest_of(config, 3)
    g = (np.arange(240) + 0.5) * 0.25
    cells = np.column_stack([np.repeat(g, 240), np.tile(g, 240)])
    covered = np.zeros(len(cells), dtype=bool)
    for shrub in forest.shrubs:
        covered |= np.hypot(*(cells - shrub.centre_m[:2]).T) <= shrub.radius_m
        assert config.shrub_height_m[0] <= shrub.height_m <= config.shrub_height_m[1]
    assert covered.mean() == pytest.approx(0.25, abs=0.05)
    # Their leaves stay above the ground and inside their ellipsoids.
    scene = forest.scene
    leaves = scene.vertices_m[np.unique(scene.faces[slice(*forest.face_ranges["shrubs"])])]
    assert (leaves[:, 2] >= forest.terrain.height_m(leaves[:, :2]) + 0.03 - 1e-9).all()
    assert leaves[:, 2].max() <= config.shrub_height_m[1] + 0.5


def test_dead_branches_grow_from_the_trunks_below_the_crowns(understory_forest):
    forest = understory_forest
    scene = forest.scene
    spikes = scene.vertices_m[scene.faces[slice(*forest.face_ranges["branches"])]]
    tips = spikes[:, 2].reshape(-1, 3, 3)[:, 0]           # each spike's 3 faces share its tip
    bases = spikes.reshape(-1, 3, 3, 3)[:, 0, :2].mean(axis=1)
    trees = [t for t in forest.trees if t.in_area]
    trunks = np.array([t.base_m[:2] for t in trees])
    for base, tip in zip(bases, tips, strict=True):
        k = int(np.argmin(np.hypot(*(trunks - base[:2]).T)))
        tree = trees[k]
        assert np.hypot(*(base[:2] - trunks[k])) < tree.trunk_radius_m
        assert tree.base_m[2] + 1.0 - 1e-9 <= base[2] < tree.crown_base_z_m
        assert 0.3 < np.linalg.norm(tip - base) < 1.6
        assert tip[2] <= base[2] + 1.5 * math.sin(math.radians(5.0)) + 1e-9


def test_logs_lie_on_the_ground_clear_of_trunks(understory_forest):
    forest = understory_forest
    trunks = np.array([t.base_m[:2] for t in forest.trees])
    radii = np.array([t.trunk_radius_m for t in forest.trees])
    n_area = sum(1 for log in forest.logs if _inside(log, forest.area_m))
    assert n_area == round(SMALL_FOREST.logs_per_hectare * 16.0 ** 2 / 1e4)
    for log in forest.logs:
        a, b = np.array(log.ends_m)
        assert 2.0 <= np.linalg.norm(b[:2] - a[:2]) <= 8.0 and 0.1 <= log.radius_m <= 0.25
        ground = forest.terrain.height_m(np.stack([a[:2], b[:2]]))
        np.testing.assert_allclose([a[2], b[2]], ground + 0.6 * log.radius_m)
        along = a[:2] + np.linspace(0.0, 1.0, 50)[:, None] * (b[:2] - a[:2])
        gap = np.hypot(*(along[:, None] - trunks[None]).T).min(axis=1) - radii
        assert (gap >= log.radius_m).all()


def _inside(log, area) -> bool:
    x0, y0, x1, y1 = area
    ends = np.array(log.ends_m)[:, :2]
    return bool((ends >= (x0, y0)).all() and (ends <= (x1, y1)).all())


def test_the_understory_makes_way_for_the_targets(understory_forest):
    # No leaf, branch or log inside a target's body: each understory vertex in each body's frame
    # stays outside its boxes, each log's axis away from its footprint.
    forest = understory_forest
    scene = forest.scene
    parts = ("shrubs", "surround shrubs", "branches", "surround branches")
    points = np.concatenate([scene.vertices_m[np.unique(scene.faces[slice(*forest.face_ranges[p])])]
                             for p in parts])
    for target in forest.targets:
        heading = math.radians(target.heading_deg)
        axes = np.array([[math.cos(heading), -math.sin(heading)],
                         [math.sin(heading), math.cos(heading)]])

        def body_frame(p, target=target, axes=axes):
            return np.column_stack([(p[:, :2] - target.centre_m[:2]) @ axes.T,
                                    p[:, 2] - forest.terrain.height_m(p[:, :2])])

        local = body_frame(points)
        for b in range(len(target.vertices_m) // 8):     # legs, torso, head
            corners = body_frame(target.vertices_m[8 * b:8 * b + 8])
            low, high = corners.min(axis=0), corners.max(axis=0)
            assert not ((local > low) & (local < high)).all(axis=1).any(), (target.index, b)
        for log in forest.logs:
            a, b = np.array(log.ends_m)[:, :2]
            along = a + np.linspace(0.0, 1.0, 80)[:, None] * (b - a)
            near = np.hypot(*(along - target.centre_m[:2]).T).min()
            assert near > log.radius_m + 0.25, (target.index, log)


def test_a_body_laid_on_the_forest_s_terrain_is_the_forest_s_target(hilly_forest):
    # lay_body drapes a body as the generator does: laid where a target lies, on the same
    # (rolling, smooth) terrain, it is that target to the bit; on a ground 2 m higher it is the
    # same body 2 m up.
    from nbvplan.sim.forest import lay_body

    size = hilly_forest.config.target_size_m
    for target in hilly_forest.targets[:5]:
        body = lay_body(target.index, np.array(target.centre_m[:2]), target.heading_deg,
                        target.posture, size, hilly_forest.terrain)
        np.testing.assert_array_equal(body.vertices_m, target.vertices_m)
        np.testing.assert_array_equal(body.faces, target.faces)
        assert body.centre_m == pytest.approx(target.centre_m)

    class Raised:
        def height_m(self, xy):
            return hilly_forest.terrain.height_m(xy) + 2.0

    target = hilly_forest.targets[0]
    raised = lay_body(0, np.array(target.centre_m[:2]), target.heading_deg, target.posture,
                      size, Raised())
    np.testing.assert_allclose(raised.vertices_m[:, 2], target.vertices_m[:, 2] + 2.0)
