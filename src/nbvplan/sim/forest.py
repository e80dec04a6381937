"""Random forest scenes for the simulation study: terrain, trees with see-through crowns, targets.

A forest is a triangulated ground heightfield, tapered trunks, and crowns made of leaf clusters
(small crumpled fans of triangles) scattered inside an ellipsoid, a cone or an irregular union of
smaller ellipsoids. The crowns are not closed hulls: rays pass between the clusters, so the
canopy is partly see-through, as a real one is from a drone. The targets (the paper's manikins:
people lying or sitting on the ground) are a few boxes each, placed under the crowns where
top-down photos miss them; the open space between the ground and the crown bases is where
oblique views find them.

World frame as everywhere (docs/architecture.md): local ENU in metres, x east, y north, z up;
the area of interest is ``[0, width] x [0, depth]`` with its lower-left corner at the origin.

Calibration of the defaults. Detection as in :func:`nbvplan.sim.render.detect_targets` at
640 x 480, the 36 nadir views of :func:`initial_nadir_cameras` 30 m up, seeds 0-9, 100 targets;
"oblique" is a ring of 20 views at pitch -45, 15 m up, 22 m from the area's centre, facing it:

    trees_per_hectare   seen by the nadir grid       missed by it, seen by the oblique ring
                        mean   min   max
    450                 56     44    68              41 of 44
    650 (default)       34     21    54              47 of 66
    850                 11      7    15              37 of 89

(the paper: about 35 on average, at most 55). Density is the strongest knob, about -11 targets
per +100 trees/ha near the default; leaf area density comes next (3.5 instead of 3.0 m2/m3:
about 6 fewer), then the leaf cluster size (larger clusters at the same density leave fewer
gaps). At 320 x 240 the nadir grid sees about 2 fewer, at 160 x 120 about 7 fewer.

Layout: the configuration lives in :mod:`nbvplan.sim.forest_config`; this module (about 700
lines) keeps the scene's dataclasses and the generator's three steps (terrain, trees, targets)
together, because each step's private mesh builders take those dataclasses and feed the next
step: split further, the pieces would import each other in a cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.prior import RingPrior
from nbvplan.scene import FaceLabel, Scene
from nbvplan.sim.forest_config import (  # noqa: F401  (re-exported: the forest's public API)
    BENCHMARK_CONFIG,
    CrownShape,
    ForestConfig,
    Posture,
)

DEFAULT_NADIR_ALTITUDE_M = 30.0
"""Height of the initial nadir grid above the ground under each camera, in metres."""

DEFAULT_IMAGE_SIZE_PX = (640, 480)
"""(width, height) of the simulated drone camera's images."""

DEFAULT_HFOV_DEG = 70.0
"""Horizontal field of view of the simulated drone camera in degrees (about a 26 mm-equivalent
lens, as on common survey drones)."""

_TARGET_CROWN_MARGIN_M = 0.3
"""A target's highest point stays at least this far below the crown base of its tree."""

TARGET_SINK_M = 0.02
"""Targets sink this far into the ground, so that no target face lies in the ground's plane:
which of the two a ray hits then never hangs on float32 rounding (renders and the box-limited
detection agree exactly), and a body lies in the grass rather than on it."""

_TRUNK_BURY_M = 0.3
"""Trunks start this far below the terrain so that no gap shows on a slope."""

_LEAF_GROUND_CLEARANCE_M = 0.3
"""On a steep slope a crown reaches down to the ground uphill of its trunk: its lowest leaves
stay at least this far above the ground there."""

_PLACEMENT_ATTEMPTS_PER_ITEM = 400
"""Random tries per tree or target before generation gives up and says which field to relax."""


@dataclass(frozen=True, eq=False)
class Terrain:
    """The ground heightfield: a regular grid, two triangles per cell (split along the diagonal
    from the cell's lower-left to its upper-right corner)."""

    origin_m: tuple[float, float]
    """(x, y) of grid vertex (0, 0) in metres."""
    spacing_m: tuple[float, float]
    """(dx, dy) grid spacing in metres."""
    heights_m: np.ndarray
    """(ny + 1, nx + 1) float64, metres: the height of vertex (row j along y, column i along x)."""

    def __post_init__(self) -> None:
        heights = np.asarray(self.heights_m, dtype=np.float64)
        if heights.ndim != 2 or min(heights.shape) < 2 or not np.isfinite(heights).all():
            raise InputError("", "heights_m",
                             "must be a finite (ny + 1, nx + 1) grid, at least 2 x 2")
        spacing = tuple(float(d) for d in self.spacing_m)
        if len(spacing) != 2 or not all(math.isfinite(d) and d > 0 for d in spacing):
            raise InputError("", "spacing_m", f"must be two numbers > 0, got {self.spacing_m!r}")
        heights.setflags(write=False)
        object.__setattr__(self, "heights_m", heights)
        object.__setattr__(self, "spacing_m", spacing)
        object.__setattr__(self, "origin_m", tuple(float(c) for c in self.origin_m))

    @property
    def shape(self) -> tuple[int, int]:
        """(nx, ny): cells along x and along y."""
        return self.heights_m.shape[1] - 1, self.heights_m.shape[0] - 1

    def vertices_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """The ground mesh: (V, 3) float64 world vertices and (F, 3) int64 faces, normals up."""
        nx, ny = self.shape
        xs = self.origin_m[0] + self.spacing_m[0] * np.arange(nx + 1)
        ys = self.origin_m[1] + self.spacing_m[1] * np.arange(ny + 1)
        gx, gy = np.meshgrid(xs, ys)  # (ny + 1, nx + 1), row j along y
        vertices = np.column_stack([gx.ravel(), gy.ravel(), self.heights_m.ravel()])
        index = np.arange((nx + 1) * (ny + 1)).reshape(ny + 1, nx + 1)
        v00, v10 = index[:-1, :-1].ravel(), index[:-1, 1:].ravel()
        v01, v11 = index[1:, :-1].ravel(), index[1:, 1:].ravel()
        faces = np.concatenate([np.column_stack([v00, v10, v11]),
                                np.column_stack([v00, v11, v01])])
        return vertices, faces.astype(np.int64)

    def height_m(self, points_xy: np.ndarray) -> np.ndarray:
        """Height of the ground mesh itself (piecewise linear over its triangles).

        Parameters
        ----------
        points_xy : (N, 2) float, metres, world frame; points outside the grid are clamped to it

        Returns
        -------
        (N,) float64, metres.
        """
        points = np.atleast_2d(np.asarray(points_xy, dtype=np.float64))
        nx, ny = self.shape
        gx = np.clip((points[:, 0] - self.origin_m[0]) / self.spacing_m[0], 0.0, nx)
        gy = np.clip((points[:, 1] - self.origin_m[1]) / self.spacing_m[1], 0.0, ny)
        i = np.minimum(np.floor(gx).astype(np.int64), nx - 1)
        j = np.minimum(np.floor(gy).astype(np.int64), ny - 1)
        s, t = gx - i, gy - j
        h = self.heights_m
        h00, h10, h01, h11 = h[j, i], h[j, i + 1], h[j + 1, i], h[j + 1, i + 1]
        lower = h00 + s * (h10 - h00) + t * (h11 - h10)   # triangle (00, 10, 11): s >= t
        upper = h00 + t * (h01 - h00) + s * (h11 - h01)   # triangle (00, 11, 01): s < t
        return np.where(s >= t, lower, upper)


@dataclass(frozen=True)
class Tree:
    """One tree: a tapered trunk and a crown envelope filled with leaf triangles."""

    base_m: tuple[float, float, float]
    """(x, y, z) of the trunk's centre where it meets the ground, metres, world frame."""
    trunk_radius_m: float
    """Trunk radius at the ground in metres."""
    trunk_height_m: float
    """Trunk height above the ground in metres (it ends inside the crown)."""
    crown_shape: CrownShape
    """The crown envelope's shape."""
    crown_radius_m: float
    """Radius of the crown's horizontal footprint (a disc around the trunk) in metres."""
    crown_base_height_m: float
    """Height of the crown's lowest point above ``base_m`` in metres."""
    crown_height_m: float
    """Vertical extent of the crown in metres."""

    @property
    def crown_base_z_m(self) -> float:
        """World z of the crown's lowest point in metres."""
        return self.base_m[2] + self.crown_base_height_m


@dataclass(frozen=True, eq=False)
class Target:
    """A target person made of a few boxes (legs, torso, head), lying or sitting on the ground
    (sunk :data:`TARGET_SINK_M` into it)."""

    index: int
    """Position in :attr:`Forest.targets`, also the target id in renders."""
    vertices_m: np.ndarray
    """(V, 3) float64, metres, world frame."""
    faces: np.ndarray
    """(T, 3) int64 indices into ``vertices_m``; outward-facing box triangles."""
    centre_m: tuple[float, float, float]
    """(x, y, z): the centre of the target's footprint, at the ground's height there."""
    heading_deg: float
    """Compass direction of the body axis (feet to head when lying, back to knees when
    sitting), degrees clockwise from north, in [0, 360)."""
    posture: Posture
    """Lying or sitting."""

    def __post_init__(self) -> None:
        self.vertices_m.setflags(write=False)
        self.faces.setflags(write=False)

    @property
    def bounds_m(self) -> np.ndarray:
        """(2, 3) float64: the lower and upper corners of the axis-aligned bounding box."""
        return np.stack([self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)])


@dataclass(frozen=True, eq=False)
class Forest:
    """A generated forest: the scene without targets, the targets, and what made them."""

    scene: Scene
    """The forest without targets; ``face_labels`` are GROUND, TRUNK and FOLIAGE."""
    targets: tuple[Target, ...]
    """The targets, ``targets[k].index == k``."""
    trees: tuple[Tree, ...]
    """The trees; ``scene`` holds the ground, then their trunks in this order, then all leaves."""
    terrain: Terrain
    """The ground heightfield (its mesh is the first part of ``scene``)."""
    area_m: tuple[float, float, float, float]
    """(x_min, y_min, x_max, y_max) of the area of interest in metres."""
    config: ForestConfig
    """The configuration the forest was generated from."""
    target_prior: RingPrior | None = None
    """The lost-person prior the targets were drawn from, when they were (see
    :func:`generate_forest`); None: uniformly under the crowns."""
    _cache: dict = field(default_factory=dict, init=False, repr=False)

    def scene_with_targets(self) -> Scene:
        """The forest plus every target (labelled TARGET), built once and cached.

        Faces are the forest's faces followed by each target's in index order;
        :meth:`face_target_ids` gives the target id of every face.
        """
        if "with_targets" not in self._cache:
            vertices, faces, labels, _ = self._combined(range(len(self.targets)))
            self._cache["with_targets"] = _scene_exact(vertices, faces, labels)
        return self._cache["with_targets"]

    def face_target_ids(self) -> np.ndarray:
        """(F,) int32: per face of :meth:`scene_with_targets` its target id, -1 for the forest."""
        if "face_target_ids" not in self._cache:
            ids = self._combined(range(len(self.targets)))[3]
            ids.setflags(write=False)
            self._cache["face_target_ids"] = ids
        return self._cache["face_target_ids"]

    def scene_with_target(self, index: int) -> tuple[Scene, np.ndarray]:
        """The forest plus one target (not cached: for reference renders).

        Returns
        -------
        scene : the combined Scene, target faces labelled TARGET
        face_target_id : (F,) int32, ``index`` on the target's faces, -1 elsewhere
        """
        vertices, faces, labels, ids = self._combined([index])
        return _scene_exact(vertices, faces, labels), ids

    def target_scenes(self) -> tuple[Scene, ...]:
        """One small Scene per target (only that target's faces), built once and cached."""
        if "target_scenes" not in self._cache:
            self._cache["target_scenes"] = tuple(
                _scene_exact(t.vertices_m, t.faces,
                             np.full(len(t.faces), FaceLabel.TARGET, dtype=np.uint8))
                for t in self.targets)
        return self._cache["target_scenes"]

    def _combined(self, indices) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        vertices = [self.scene.vertices_m]
        faces = [self.scene.faces]
        labels = [self.scene.face_labels]
        ids = [np.full(self.scene.n_faces, -1, dtype=np.int32)]
        offset = self.scene.n_vertices
        for index in indices:
            target = self.targets[index]
            vertices.append(target.vertices_m)
            faces.append(target.faces + offset)
            labels.append(np.full(len(target.faces), FaceLabel.TARGET, dtype=np.uint8))
            ids.append(np.full(len(target.faces), target.index, dtype=np.int32))
            offset += len(target.vertices_m)
        return (np.concatenate(vertices), np.concatenate(faces), np.concatenate(labels),
                np.concatenate(ids))


def default_intrinsics() -> Intrinsics:
    """The simulated drone camera: 640 x 480 pixels, 70 degrees horizontal field of view."""
    return Intrinsics.from_hfov(*DEFAULT_IMAGE_SIZE_PX, DEFAULT_HFOV_DEG)


def initial_nadir_cameras(forest: Forest, intrinsics: Intrinsics | None = None,
                          altitude_m: float = DEFAULT_NADIR_ALTITUDE_M,
                          grid: int = 6) -> list[Camera]:
    """The first survey flight: a ``grid x grid`` nadir grid over the area (the paper's 6 x 6).

    Cameras sit at the centres of the grid's cells, ``altitude_m`` above the ground under each,
    looking straight down (pitch -90) with image up pointing north (yaw 0). Ordered row by row
    from the south-west corner, x fastest; named ``init_00``, ``init_01``, ...

    Parameters
    ----------
    forest : the forest whose ``area_m`` and terrain place the grid
    intrinsics : the camera; None means :func:`default_intrinsics`
    altitude_m : height above the ground in metres, > 0
    grid : cells per side, >= 1

    Returns
    -------
    list of ``grid ** 2`` :class:`~nbvplan.camera.Camera`.
    """
    if not (isinstance(altitude_m, int | float) and math.isfinite(altitude_m) and altitude_m > 0):
        raise InputError("", "altitude_m", f"must be a finite number > 0, got {altitude_m!r}")
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 1:
        raise InputError("", "grid", f"must be an integer >= 1, got {grid!r}")
    intrinsics = default_intrinsics() if intrinsics is None else intrinsics
    x_min, y_min, x_max, y_max = forest.area_m
    xs = x_min + (np.arange(grid) + 0.5) * (x_max - x_min) / grid
    ys = y_min + (np.arange(grid) + 0.5) * (y_max - y_min) / grid
    gx, gy = np.meshgrid(xs, ys)  # row by row along y, x fastest
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    z = forest.terrain.height_m(xy) + altitude_m
    digits = max(2, len(str(grid * grid - 1)))
    return [Camera((x, y, h), -90.0, 0.0, intrinsics, name=f"init_{k:0{digits}d}")
            for k, ((x, y), h) in enumerate(zip(xy, z, strict=True))]


def generate_forest(config: ForestConfig | None = None,
                    rng: np.random.Generator | None = None,
                    target_rings_m: tuple[float, float, float, float] | None = None) -> Forest:
    """Generate a random forest with targets under its crowns; the same seed gives the same forest.

    The generator draws from four independent child streams (terrain, trees, leaves, targets)
    spawned from ``rng``, so changing the number of targets, say, leaves the trees as they were.

    Parameters
    ----------
    config : the forest's parameters; None means ``ForestConfig()``
    rng : the random source (required in practice: pass ``np.random.default_rng(seed)``)
    target_rings_m : (r25, r50, r75, r95) metres, optional: draw the targets from the
        lost-person prior of these rings (:class:`~nbvplan.prior.RingPrior`) about an initial
        planning point drawn uniformly over the area (first, from the targets' stream): a
        target under the crowns is kept with probability proportional to the prior's density
        there, so targets lie under crowns with density proportional to the prior. The
        terrain and trees do not change; :attr:`Forest.target_prior` says where the IPP fell.

    Raises
    ------
    InputError
        When ``rng`` is missing, or the trees or the targets do not fit (names the field to relax).
    """
    config = ForestConfig() if config is None else config
    if not isinstance(config, ForestConfig):
        raise InputError("", "config", "must be a ForestConfig")
    if not isinstance(rng, np.random.Generator):
        raise InputError("", "rng", "pass an explicit np.random.Generator")
    terrain_rng, tree_rng, leaf_rng, target_rng = rng.spawn(4)
    width, depth = config.area_size_m
    terrain = _make_terrain(config, terrain_rng)
    trees, blobs = _place_trees(config, terrain, tree_rng)

    parts: list[tuple[np.ndarray, np.ndarray, FaceLabel]] = [(*terrain.vertices_faces(),
                                                              FaceLabel.GROUND)]
    for tree in trees:
        parts.append((*_trunk_mesh(tree, config.trunk_sides, terrain), FaceLabel.TRUNK))
    parts.append((*_foliage_mesh(config, trees, blobs, leaf_rng, terrain), FaceLabel.FOLIAGE))
    vertices, faces, labels = _concatenate(parts)
    scene = _scene_exact(vertices, faces, labels)

    prior = None
    if target_rings_m is not None:
        ipp = target_rng.uniform((0.0, 0.0), (width, depth))
        prior = RingPrior((float(ipp[0]), float(ipp[1])), target_rings_m)
    targets = _place_targets(config, terrain, trees, target_rng, prior)
    return Forest(scene=scene, targets=targets, trees=trees, terrain=terrain,
                  area_m=(0.0, 0.0, float(width), float(depth)), config=config,
                  target_prior=prior)


# --- terrain -----------------------------------------------------------------------------------

def _make_terrain(config: ForestConfig, rng: np.random.Generator) -> Terrain:
    width, depth = config.area_size_m
    nx = max(2, math.ceil(width / config.ground_spacing_m - 1e-9))
    ny = max(2, math.ceil(depth / config.ground_spacing_m - 1e-9))
    xs = np.linspace(0.0, width, nx + 1)
    ys = np.linspace(0.0, depth, ny + 1)
    gx, gy = np.meshgrid(xs, ys)
    # Drawn even for flat terrain, so that turning relief on does not reshuffle the rest.
    n_waves = 3
    angles = rng.uniform(0.0, 2.0 * np.pi, n_waves)
    wavelengths = config.effective_wavelength_m * rng.uniform(1.0, 2.0, n_waves)
    phases = rng.uniform(0.0, 2.0 * np.pi, n_waves)
    amplitudes = rng.uniform(0.5, 1.0, n_waves)
    heights = np.zeros_like(gx)
    if config.terrain_relief_m > 0:
        for angle, wavelength, phase, amplitude in zip(angles, wavelengths, phases, amplitudes,
                                                       strict=True):
            along = gx * math.cos(angle) + gy * math.sin(angle)
            heights += amplitude * np.sin(2.0 * np.pi * along / wavelength + phase)
        heights *= config.terrain_relief_m / amplitudes.sum()
    return Terrain(origin_m=(0.0, 0.0), spacing_m=(width / nx, depth / ny), heights_m=heights)


# --- trees -------------------------------------------------------------------------------------

def _place_trees(config: ForestConfig, terrain: Terrain, rng: np.random.Generator
                 ) -> tuple[tuple[Tree, ...], list[np.ndarray]]:
    """Trunk positions by dart throwing (minimum spacing), then each tree's shape.

    Returns the trees and per tree its crown blobs (see :func:`_irregular_blobs`), used only by
    irregular crowns (empty otherwise).
    """
    width, depth = config.area_size_m
    n_trees = config.n_trees
    positions = np.zeros((0, 2))
    attempts = 0
    while len(positions) < n_trees:
        attempts += 1
        if attempts > _PLACEMENT_ATTEMPTS_PER_ITEM * max(n_trees, 1):
            raise InputError("", "trees_per_hectare",
                             f"could not place {n_trees} trunks {config.min_trunk_spacing_m:g} m "
                             "apart; lower the density or min_trunk_spacing_m")
        candidate = rng.uniform((0.0, 0.0), (width, depth))
        if len(positions) and np.min(np.hypot(*(positions - candidate).T)) \
                < config.min_trunk_spacing_m:
            continue
        positions = np.vstack([positions, candidate])

    shape_p = np.asarray(config.crown_shape_weights, dtype=np.float64)
    shape_p = shape_p / shape_p.sum()
    shapes = list(CrownShape)
    ground_z = terrain.height_m(positions) if n_trees else np.zeros(0)
    trees: list[Tree] = []
    blobs: list[np.ndarray] = []
    for (x, y), z in zip(positions, ground_z, strict=True):
        shape = shapes[int(rng.choice(3, p=shape_p))]
        radius = rng.uniform(*config.crown_radius_m)
        height = rng.uniform(*config.crown_height_m)
        base = rng.uniform(*config.crown_base_height_m)
        trunk_radius = rng.uniform(*config.trunk_radius_m)
        trunk_height = min(rng.uniform(*config.trunk_height_m), base + 0.9 * height)
        trees.append(Tree(base_m=(float(x), float(y), float(z)), trunk_radius_m=trunk_radius,
                          trunk_height_m=trunk_height, crown_shape=shape,
                          crown_radius_m=radius, crown_base_height_m=base,
                          crown_height_m=height))
        blobs.append(_irregular_blobs(radius, height, rng) if shape is CrownShape.IRREGULAR
                     else np.zeros((0, 5)))
    return tuple(trees), blobs


def _irregular_blobs(radius: float, height: float, rng: np.random.Generator) -> np.ndarray:
    """3-5 ellipsoids inside the crown's cylinder (footprint radius, crown height), each 45-65 %
    of its size. The first sits on the trunk and touches the crown base, so that the crown rests
    on its trunk and its lowest point is its stated base.

    Returns (B, 5) rows (x, y, z, horizontal semi-axis, vertical semi-axis), relative to the
    crown base point.
    """
    n = int(rng.integers(3, 6))
    scale = rng.uniform(0.45, 0.65, n)
    a_h, a_v = scale * radius, scale * height / 2.0
    rho = rng.uniform(0.0, 1.0, n) * (radius - a_h)
    rho[0] = 0.0
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    z = a_v + rng.uniform(0.0, 1.0, n) * (height - 2.0 * a_v)
    z[0] = a_v[0]
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z, a_h, a_v])


def _inside_crown(points: np.ndarray, tree: Tree, blobs: np.ndarray) -> np.ndarray:
    """(N,) bool: points (N, 3) relative to the crown base point lie inside the crown."""
    r, h = tree.crown_radius_m, tree.crown_height_m
    if tree.crown_shape is CrownShape.ELLIPSOID:
        return ((points[:, 0] / r) ** 2 + (points[:, 1] / r) ** 2
                + ((points[:, 2] - h / 2.0) / (h / 2.0)) ** 2) <= 1.0
    if tree.crown_shape is CrownShape.CONE:
        rho = np.hypot(points[:, 0], points[:, 1])
        return (points[:, 2] >= 0.0) & (points[:, 2] <= h) & (rho <= r * (1.0 - points[:, 2] / h))
    offsets = (points[:, None, :] - blobs[None, :, :3]) / blobs[None, :, [3, 3, 4]]
    return ((offsets ** 2).sum(axis=2) <= 1.0).any(axis=1)


def _trunk_mesh(tree: Tree, sides: int, terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    """A tapered prism from below the ground to the trunk top, with a top cap; each bottom
    corner is buried ``_TRUNK_BURY_M`` below the lower of the trunk's base and the ground
    under it, so no gap opens on the downhill side of a steep slope."""
    x, y, z = tree.base_m
    angles = 2.0 * np.pi * np.arange(sides) / sides
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    foot = (x, y) + tree.trunk_radius_m * ring
    bottom = np.column_stack([foot, np.minimum(z, terrain.height_m(foot)) - _TRUNK_BURY_M])
    top = np.column_stack([(x, y) + 0.6 * tree.trunk_radius_m * ring,
                           np.full(sides, z + tree.trunk_height_m)])
    vertices = np.vstack([bottom, top])
    i = np.arange(sides)
    j = (i + 1) % sides
    walls = np.concatenate([np.column_stack([i, j, sides + j]),
                            np.column_stack([i, sides + j, sides + i])])
    cap = np.column_stack([np.full(sides - 2, sides), sides + i[1:-1], sides + i[2:]])
    return vertices, np.concatenate([walls, cap]).astype(np.int64)


def _foliage_mesh(config: ForestConfig, trees: tuple[Tree, ...], blobs: list[np.ndarray],
                  rng: np.random.Generator, terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    """Leaf clusters with their centres uniform (Poisson) inside each crown envelope.

    A cluster is a fan of ``m`` triangles around a centre vertex: a rim of ``m`` vertices at the
    cluster radius in the plane normal to the cluster's normal, angles jittered, each rim vertex
    pushed out of the plane by up to ``crumple * radius``.
    """
    m = config.leaf_cluster_triangles
    radius = config.leaf_cluster_radius_m
    cluster_area = 0.5 * m * radius ** 2 * math.sin(2.0 * math.pi / m)
    centres: list[np.ndarray] = []
    floors: list[np.ndarray] = []
    for tree, tree_blobs in zip(trees, blobs, strict=True):
        r, h = tree.crown_radius_m, tree.crown_height_m
        # Uniform over the crown's bounding box, then kept inside: density times crown volume.
        box_volume = 4.0 * r * r * h
        n_box = int(rng.poisson(config.leaf_area_density_m2_per_m3 * box_volume / cluster_area))
        local = rng.uniform((-r, -r, 0.0), (r, r, h), (n_box, 3))
        local = local[_inside_crown(local, tree, tree_blobs)]
        x, y, z = tree.base_m
        centres.append(local + np.array([x, y, z + tree.crown_base_height_m]))
        floors.append(np.full(len(local), tree.crown_base_z_m))
    cluster_centres = np.concatenate(centres) if centres else np.zeros((0, 3))
    crown_floor = np.concatenate(floors) if floors else np.zeros(0)
    n = len(cluster_centres)
    normals = _random_normals(n, math.radians(config.leaf_max_tilt_deg), rng)
    first, second = _orthonormal_basis(normals)
    angles = (rng.uniform(0.0, 2.0 * np.pi, n)[:, None]
              + (np.arange(m)[None, :] + rng.uniform(-0.3, 0.3, (n, m))) * (2.0 * np.pi / m))
    lift = config.leaf_cluster_crumple * rng.uniform(-1.0, 1.0, (n, m))
    rim = cluster_centres[:, None, :] + radius * (
        np.cos(angles)[:, :, None] * first[:, None, :]
        + np.sin(angles)[:, :, None] * second[:, None, :]
        + lift[:, :, None] * normals[:, None, :])                           # (n, m, 3)
    # A cluster near the crown's bottom may hang below it, or, on a steep slope, into the
    # ground uphill of its trunk: lift it, so that the crown base is exactly the lowest leaf,
    # the open space under the crowns stays clean and no leaf is buried.
    lift_up = np.maximum(crown_floor - rim[:, :, 2].min(axis=1), 0.0)
    if n:
        points = np.concatenate([cluster_centres[:, None, :], rim], axis=1).reshape(-1, 3)
        buried = (terrain.height_m(points[:, :2]) + _LEAF_GROUND_CLEARANCE_M - points[:, 2])
        lift_up = np.maximum(lift_up, buried.reshape(n, m + 1).max(axis=1))
    cluster_centres = cluster_centres + lift_up[:, None] * np.array([0.0, 0.0, 1.0])
    rim[:, :, 2] += lift_up[:, None]
    vertices = np.concatenate([cluster_centres[:, None, :], rim], axis=1).reshape(-1, 3)
    base = (m + 1) * np.arange(n, dtype=np.int64)[:, None]                  # centre vertex
    i = np.arange(m, dtype=np.int64)[None, :]
    faces = np.stack([base + np.zeros_like(i), base + 1 + i, base + 1 + (i + 1) % m], axis=-1)
    return vertices, faces.reshape(-1, 3)


def _random_normals(n: int, max_tilt_rad: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) unit vectors uniform over the cap within ``max_tilt_rad`` of +z."""
    cos_tilt = rng.uniform(math.cos(max_tilt_rad), 1.0, n)
    sin_tilt = np.sqrt(np.maximum(0.0, 1.0 - cos_tilt ** 2))
    azimuth = rng.uniform(0.0, 2.0 * np.pi, n)
    return np.column_stack([sin_tilt * np.cos(azimuth), sin_tilt * np.sin(azimuth), cos_tilt])


def _orthonormal_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane normal to each (n, 3) unit normal with z >= 0
    (Duff et al. 2017, the branch for a non-negative z)."""
    nx, ny, nz = normals.T
    a = -1.0 / (1.0 + nz)
    b = nx * ny * a
    first = np.column_stack([1.0 + nx * nx * a, b, -nx])
    second = np.column_stack([b, 1.0 + ny * ny * a, -ny])
    return first, second


# --- targets -----------------------------------------------------------------------------------

def _body_boxes(posture: Posture, size_m: tuple[float, float, float]) -> np.ndarray:
    """(3, 2, 3) lower/upper corners of legs, torso and head in the body frame.

    Body frame: x to the body's right, y along the heading, z up from the ground; the footprint
    is centred on the origin.
    """
    length, width, thick = size_m
    if posture is Posture.LYING:
        boxes = np.array([
            [[-0.4 * width, -0.5 * length, 0.0], [0.4 * width, 0.0, 0.8 * thick]],        # legs
            [[-0.5 * width, 0.0, 0.0], [0.5 * width, 0.36 * length, thick]],              # torso
            [[-0.2 * width, 0.36 * length, 0.0], [0.2 * width, 0.5 * length, 0.75 * thick]],
        ])
    else:
        torso_top = 0.4 * length
        boxes = np.array([
            [[-0.4 * width, 0.5 * thick, 0.0], [0.4 * width, 0.5 * thick + 0.5 * length,
                                               0.8 * thick]],                            # legs
            [[-0.5 * width, -0.5 * thick, 0.0], [0.5 * width, 0.5 * thick, torso_top]],   # torso
            [[-0.2 * width, -0.375 * thick, torso_top],
             [0.2 * width, 0.375 * thick, torso_top + 0.12 * length]],                  # head
        ])
        boxes[:, :, 1] -= 0.25 * length  # centre the footprint (it spans thick + length / 2)
    return boxes


def _box_mesh(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    (x0, y0, z0), (x1, y1, z1) = lower, upper
    vertices = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                         [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]])
    faces = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                      [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return vertices, faces


def _place_targets(config: ForestConfig, terrain: Terrain, trees: tuple[Tree, ...],
                   rng: np.random.Generator, prior: RingPrior | None = None
                   ) -> tuple[Target, ...]:
    """Targets at random points inside crown footprints, clear of trunks and of each other;
    with ``prior``, each point kept with probability density / the prior's largest density
    (rejection sampling)."""
    n_targets = config.n_targets
    if n_targets == 0:
        return ()
    if not trees:
        raise InputError("", "n_targets", f"{n_targets} targets need trees to hide under; "
                         "raise trees_per_hectare or set n_targets=0")
    width, depth = config.area_size_m
    trunk_xy = np.array([t.base_m[:2] for t in trees])
    trunk_r = np.array([t.trunk_radius_m for t in trees]) + config.target_clearance_m
    crown_r = np.array([t.crown_radius_m for t in trees])
    tree_p = crown_r ** 2 / (crown_r ** 2).sum()
    posture_p = np.asarray(config.posture_weights, dtype=np.float64)
    posture_p = posture_p / posture_p.sum()
    postures = list(Posture)
    peak_density = None if prior is None else float(prior.ring_densities.max())
    templates = {p: _body_boxes(p, config.target_size_m) for p in postures}
    half_extent = {p: np.abs(templates[p][:, :, :2]).max(axis=(0, 1)) for p in postures}

    placed_centres: list[np.ndarray] = []
    placed_axes: list[np.ndarray] = []      # (2, 2) rows: right and forward unit vectors
    placed_half: list[np.ndarray] = []      # (2,) half extents along them
    targets: list[Target] = []
    attempts = 0
    while len(targets) < n_targets:
        attempts += 1
        if attempts > _PLACEMENT_ATTEMPTS_PER_ITEM * n_targets:
            raise InputError("", "n_targets",
                             f"placed only {len(targets)} of {n_targets} targets under the crowns "
                             "without overlaps; lower n_targets or raise trees_per_hectare")
        k = int(rng.choice(len(trees), p=tree_p))
        rho = config.target_crown_fraction * crown_r[k] * math.sqrt(rng.uniform())
        phi = rng.uniform(0.0, 2.0 * np.pi)
        centre = trunk_xy[k] + rho * np.array([math.cos(phi), math.sin(phi)])
        if (prior is not None and rng.uniform() * peak_density
                >= prior.density(centre[None, :])[0]):
            continue
        heading_deg = float(rng.uniform(0.0, 360.0))
        posture = postures[int(rng.choice(len(postures), p=posture_p))]
        heading = math.radians(heading_deg)
        axes = np.array([[math.cos(heading), -math.sin(heading)],     # right
                         [math.sin(heading), math.cos(heading)]])     # forward (compass)
        half = half_extent[posture]
        corners = centre + (_UNIT_CORNERS * half) @ axes
        if (corners.min(axis=0) < 0.0).any() or (corners.max(axis=0) > (width, depth)).any():
            continue
        # Trunks: distance from each trunk centre to the footprint rectangle.
        local = (trunk_xy - centre) @ axes.T
        gap = np.maximum(np.abs(local) - half, 0.0)
        if (np.hypot(gap[:, 0], gap[:, 1]) < trunk_r).any():
            continue
        if placed_centres and _overlaps_any(centre, axes, half + config.target_clearance_m / 2,
                                            np.array(placed_centres), np.array(placed_axes),
                                            np.array(placed_half)):
            continue
        vertices, faces = _target_mesh(templates[posture], centre, axes, terrain)
        if vertices[:, 2].max() > trees[k].crown_base_z_m - _TARGET_CROWN_MARGIN_M:
            continue
        ground = float(terrain.height_m(centre[None, :])[0])
        targets.append(Target(index=len(targets), vertices_m=vertices, faces=faces,
                              centre_m=(float(centre[0]), float(centre[1]), ground),
                              heading_deg=heading_deg, posture=posture))
        placed_centres.append(centre)
        placed_axes.append(axes)
        placed_half.append(half + config.target_clearance_m / 2)
    return tuple(targets)


_UNIT_CORNERS = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])


def _overlaps_any(centre: np.ndarray, axes: np.ndarray, half: np.ndarray,
                  centres: np.ndarray, all_axes: np.ndarray, all_half: np.ndarray) -> bool:
    """Separating-axis test of one oriented rectangle against many (2D footprints)."""
    offset = centres - centre                                       # (M, 2)
    near = np.hypot(*offset.T) < np.hypot(*half) + np.hypot(*all_half.T)
    if not near.any():
        return False
    offset, others, other_half = offset[near], all_axes[near], all_half[near]
    separated = np.zeros(len(offset), dtype=bool)
    for m in range(2):
        # Axes of the new rectangle.
        axis = axes[m]
        radius_b = (np.abs(others @ axis) * other_half).sum(axis=1)
        separated |= np.abs(offset @ axis) > half[m] + radius_b
        # Axes of the placed rectangles.
        axis_b = others[:, m, :]                                      # (M', 2)
        radius_a = np.abs(axis_b @ axes.T) @ half
        separated |= np.abs((offset * axis_b).sum(axis=1)) > other_half[:, m] + radius_a
    return bool((~separated).any())


def _target_mesh(boxes: np.ndarray, centre: np.ndarray, axes: np.ndarray, terrain: Terrain
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The body's boxes in the world, draped over the terrain.

    Every vertex keeps its height above the ground under it, less :data:`TARGET_SINK_M`: on
    flat ground the boxes stay boxes; on a slope they bend with it, as a body lying there would.
    """
    vertices, faces = [], []
    for lower, upper in boxes:
        v, f = _box_mesh(lower, upper)
        faces.append(f + 8 * len(vertices))
        vertices.append(v)
    local = np.concatenate(vertices)
    world_xy = centre + local[:, :2] @ axes
    world_z = terrain.height_m(world_xy) + local[:, 2] - TARGET_SINK_M
    return np.column_stack([world_xy, world_z]), np.concatenate(faces).astype(np.int64)


# --- helpers -----------------------------------------------------------------------------------

def _concatenate(parts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vertices, faces, labels, offset = [], [], [], 0
    for v, f, label in parts:
        vertices.append(v)
        faces.append(f + offset)
        labels.append(np.full(len(f), int(label), dtype=np.uint8))
        offset += len(v)
    return np.concatenate(vertices), np.concatenate(faces), np.concatenate(labels)


def _scene_exact(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray) -> Scene:
    """A Scene whose faces are exactly the given ones (target ids are aligned with them)."""
    scene = Scene.from_arrays(vertices, faces, labels)
    if scene.dropped_faces:
        raise RuntimeError(f"generated mesh had {scene.dropped_faces} degenerate faces")
    return scene
