"""Random forest scenes for the simulation study: terrain, trees with see-through crowns, an
understory, targets.

A forest is a triangulated ground heightfield, tapered trunks, and crowns made of leaf clusters
(small crumpled fans of triangles) scattered inside an ellipsoid, a cone or an irregular union of
smaller ellipsoids. The crowns are not closed hulls: rays pass between the clusters, so the
canopy is partly see-through, as a real one is from a drone. The targets (the paper's manikins:
people lying or sitting on the ground) are a few boxes each, placed under the crowns where
top-down photos miss them; the open space between the ground and the crown bases is where
oblique views find them.

The search area is ``[0, width] x [0, depth]``; by default the forest goes on
:attr:`ForestConfig.surround_m` beyond it on every side (trees, relief and understory at the
same density and kind; the targets stay inside the area), and under the crowns grows an
understory: shrubs and regeneration (ellipsoids of leaf clusters, as see-through as the
crowns), dead lower branches (thin spikes on the trunks below the crowns), fallen logs, and a
ground rough by a decimetre. :func:`~nbvplan.sim.forest_config.island` is the paper's world:
the area alone, its trunk space clean. Every part but the targets is drawn from its own random
stream, so the stand inside the area (trees, leaves, targets) is the same in the island and in
the forest around it, and the two compare pair by pair (:func:`generate_forest`).

World frame as everywhere (docs/architecture.md): local ENU in metres, x east, y north, z up;
the area of interest is ``[0, width] x [0, depth]`` with its lower-left corner at the origin.

Calibration of the defaults, on the island. Detection as in
:func:`nbvplan.sim.render.detect_targets` at 640 x 480, the 36 nadir views of
:func:`initial_nadir_cameras` 30 m up, seeds 0-9, 100 targets; "oblique" is a ring of 20 views
at pitch -45, 15 m up, 22 m from the area's centre, facing it:

    trees_per_hectare   seen by the nadir grid       missed by it, seen by the oblique ring
                        mean   min   max
    450                 56     44    68              41 of 44
    650 (default)       34     21    54              47 of 66
    850                 11      7    15              37 of 89

(the paper: about 35 on average, at most 55). Density is the strongest knob, about -11 targets
per +100 trees/ha near the default; leaf area density comes next (3.5 instead of 3.0 m2/m3:
about 6 fewer), then the leaf cluster size (larger clusters at the same density leave fewer
gaps). At 320 x 240 the nadir grid sees about 2 fewer, at 160 x 120 about 7 fewer. The same
stands in the default world (seeds 0-9, the same ring): the surround alone, 33 seen by the
nadir grid (20-53), the ring reveals 39 of the 67 missed (its views now look through the
surround's crowns); the understory alone, 33 (19-52), 49 of 67; both (the default), 32
(18-51), 40 of 68.

Size, seed 1: the island 47 000 faces and 50 000 vertices (ground 7 200 faces, trunks 1 300,
crowns 38 800), generated in 0.3 s; the default 277 000 faces and 294 000 vertices (ground
39 200, trunks 7 000, crowns 178 100, shrubs 46 800, dead branches 4 900, logs 560) in about
1 s, four fifths of them in the surround.

Layout: the configuration lives in :mod:`nbvplan.sim.forest_config`; this module (about 1 300
lines) keeps the scene's dataclasses and the generator's steps (terrain, trees, targets,
understory) together, because each step's private mesh builders take those dataclasses and feed
the next step, and the understory's shrubs are built as the crowns are: split further, the
pieces would import each other in a cycle.
"""

from __future__ import annotations

import dataclasses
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
    """(x, y) of grid vertex ``origin_index`` in metres."""
    spacing_m: tuple[float, float]
    """(dx, dy) grid spacing in metres."""
    heights_m: np.ndarray
    """(ny + 1, nx + 1) float64, metres: the height of vertex (row j along y, column i along x)."""
    origin_index: tuple[int, int] = (0, 0)
    """(i, j) of the vertex at ``origin_m``: the grid reaches that many cells west and south of
    it. A forest's grid has the area's corner there and its surround beyond, so that a point
    inside the area has exactly the same height at every surround (the arithmetic of
    :meth:`height_m` and :meth:`vertices_faces` runs from that corner)."""

    def __post_init__(self) -> None:
        heights = np.asarray(self.heights_m, dtype=np.float64)
        if heights.ndim != 2 or min(heights.shape) < 2 or not np.isfinite(heights).all():
            raise InputError("", "heights_m",
                             "must be a finite (ny + 1, nx + 1) grid, at least 2 x 2")
        spacing = tuple(float(d) for d in self.spacing_m)
        if len(spacing) != 2 or not all(math.isfinite(d) and d > 0 for d in spacing):
            raise InputError("", "spacing_m", f"must be two numbers > 0, got {self.spacing_m!r}")
        index = tuple(self.origin_index)
        if (len(index) != 2 or not all(isinstance(k, int | np.integer) and not isinstance(k, bool)
                                       for k in index)
                or not (0 <= index[0] < heights.shape[1] and 0 <= index[1] < heights.shape[0])):
            raise InputError("", "origin_index",
                             f"must be the (i, j) of a grid vertex, got {self.origin_index!r}")
        heights.setflags(write=False)
        object.__setattr__(self, "heights_m", heights)
        object.__setattr__(self, "spacing_m", spacing)
        object.__setattr__(self, "origin_m", tuple(float(c) for c in self.origin_m))
        object.__setattr__(self, "origin_index", (int(index[0]), int(index[1])))

    @property
    def shape(self) -> tuple[int, int]:
        """(nx, ny): cells along x and along y."""
        return self.heights_m.shape[1] - 1, self.heights_m.shape[0] - 1

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the grid in metres."""
        (nx, ny), (i0, j0) = self.shape, self.origin_index
        (x, y), (dx, dy) = self.origin_m, self.spacing_m
        return x - i0 * dx, y - j0 * dy, x + (nx - i0) * dx, y + (ny - j0) * dy

    def vertices_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """The ground mesh: (V, 3) float64 world vertices and (F, 3) int64 faces, normals up."""
        nx, ny = self.shape
        i0, j0 = self.origin_index
        xs = self.origin_m[0] + self.spacing_m[0] * (np.arange(nx + 1) - i0)
        ys = self.origin_m[1] + self.spacing_m[1] * (np.arange(ny + 1) - j0)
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
        i0, j0 = self.origin_index
        # Cell coordinates from the origin vertex, then shifted by whole cells: the same
        # arithmetic for a point inside the area whatever the grid holds around it.
        gx = np.clip((points[:, 0] - self.origin_m[0]) / self.spacing_m[0], -i0, nx - i0)
        gy = np.clip((points[:, 1] - self.origin_m[1]) / self.spacing_m[1], -j0, ny - j0)
        i = np.minimum(np.floor(gx).astype(np.int64), nx - i0 - 1)
        j = np.minimum(np.floor(gy).astype(np.int64), ny - j0 - 1)
        s, t = gx - i, gy - j
        i, j = i + i0, j + j0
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
    in_area: bool = True
    """Whether the trunk stands inside the area (drawn as on the island) or in the surround."""

    @property
    def crown_base_z_m(self) -> float:
        """World z of the crown's lowest point in metres."""
        return self.base_m[2] + self.crown_base_height_m


@dataclass(frozen=True)
class Shrub:
    """A shrub or a young tree of the understory: an ellipsoid of leaf clusters on the ground."""

    centre_m: tuple[float, float, float]
    """(x, y, z): the centre of its footprint, at the ground's height there, metres."""
    radius_m: float
    """Radius of its footprint (the ellipsoid's horizontal semi-axis), metres."""
    height_m: float
    """Height of its top above ``centre_m``, metres (the ellipsoid spans the ground to it)."""


@dataclass(frozen=True)
class Log:
    """A fallen log: a straight cylinder lying on the ground, a fifth of it sunk in."""

    ends_m: tuple[tuple[float, float, float], tuple[float, float, float]]
    """Its axis's two ends, (x, y, z) metres, world frame."""
    radius_m: float
    """Its radius, metres."""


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
    """The forest without targets; ``face_labels`` are GROUND, TRUNK (trunks and fallen logs)
    and FOLIAGE (crowns, shrubs and dead branches). Its faces come in the order of
    :attr:`face_ranges`."""
    targets: tuple[Target, ...]
    """The targets, ``targets[k].index == k``; all inside the area."""
    trees: tuple[Tree, ...]
    """The trees: those inside the area (as on the island), then those of the surround."""
    terrain: Terrain
    """The ground heightfield, roughness included (its mesh is the first part of ``scene``)."""
    area_m: tuple[float, float, float, float]
    """(x_min, y_min, x_max, y_max) of the area of interest in metres; the mesh reaches
    :attr:`ForestConfig.surround_m` beyond it (``terrain.extent_m``)."""
    config: ForestConfig
    """The configuration the forest was generated from."""
    target_prior: RingPrior | None = None
    """The lost-person prior the targets were drawn from, when they were (see
    :func:`generate_forest`); None: uniformly under the crowns."""
    shrubs: tuple[Shrub, ...] = ()
    """The understory's shrubs, those of the area first."""
    logs: tuple[Log, ...] = ()
    """The fallen logs, those of the area first."""
    face_ranges: dict = field(default_factory=dict)
    """Per part of ``scene`` its faces, ``name -> (first, end)``, in this order: ``ground``,
    ``trunks``, ``surround trunks``, ``logs``, ``surround logs``, ``crowns``, ``surround
    crowns``, ``shrubs``, ``surround shrubs``, ``branches``, ``surround branches`` (a part the
    forest lacks has an empty range). The island's scene is ground, trunks, crowns."""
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

    The generator draws from six independent child streams spawned from ``rng``: terrain,
    trees, leaves and targets (the island's four, drawn as they were before the forest had a
    surround or an understory), then the surround and the understory. So the trees, their
    leaves and the targets inside the area are the same at every ``surround_m`` and every
    understory, an island and its forest compare pair by pair, and changing the number of
    targets leaves the trees as they were.

    Steps: the relief over the whole grid (area and surround; a function of x and y, so the
    surround's hills continue the area's); the area's trunks by dart throwing and the trees'
    shapes; the targets under the area's crowns; the surround's trunks by dart throwing
    against the area's, outside a strip along the area's edge (a trunk radius and the
    targets' clearance wide, so no target near the edge touches a surround trunk); the
    ground's roughness, on which trees and targets are then set (the targets' placement
    looks at the relief alone, so that it does not change with the roughness); the
    understory. The understory makes way for the targets: a shrub's leaf cluster, a dead
    branch or a log that would touch a target's body is left out, so that no target is
    buried inside one (a target may lie under a shrub: hidden from the side, seen from
    above through the shrub's gaps). So the understory, and only it, changes with the
    targets.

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
        When ``rng`` is missing, or the trees, the targets or the logs do not fit (names the
        field to relax).
    """
    config = ForestConfig() if config is None else config
    if not isinstance(config, ForestConfig):
        raise InputError("", "config", "must be a ForestConfig")
    if not isinstance(rng, np.random.Generator):
        raise InputError("", "rng", "pass an explicit np.random.Generator")
    # Generator.spawn draws the next children of the seed's SeedSequence: the first four are
    # the island's streams whatever follows them.
    terrain_rng, tree_rng, leaf_rng, target_rng, surround_rng, understory_rng = rng.spawn(6)
    surround_tree_rng, surround_leaf_rng, surround_understory_rng = surround_rng.spawn(3)
    width, depth = config.area_size_m
    area = _Region((0.0, 0.0), (width, depth))
    relief = _make_terrain(config, terrain_rng)
    area_trees, area_blobs = _place_trees(config, relief, tree_rng, area, config.n_trees)

    prior = None
    if target_rings_m is not None:
        ipp = target_rng.uniform((0.0, 0.0), (width, depth))
        prior = RingPrior((float(ipp[0]), float(ipp[1])), target_rings_m)
    roughness_rng, *understory_rngs = understory_rng.spawn(4)
    ground = _roughened(relief, config, roughness_rng)
    targets = _place_targets(config, relief, area_trees, target_rng, prior, ground)

    x0, y0, x1, y1 = relief.extent_m
    surround = None if config.surround_m == 0 else _Region((x0, y0), (x1, y1),
                                                           hole=(0.0, 0.0, width, depth))
    surround_trees, surround_blobs = (), []
    if surround is not None:
        strip = config.trunk_radius_m[1] + config.target_clearance_m
        n_surround = round(config.trees_per_hectare * surround.area_m2 / 1e4)
        surround_trees, surround_blobs = _place_trees(
            config, relief, surround_tree_rng, surround.with_hole_grown(strip), n_surround,
            existing=np.array([t.base_m[:2] for t in area_trees]).reshape(-1, 2))
    area_trees = _on_ground(area_trees, ground)
    surround_trees = _on_ground(surround_trees, ground)

    shrub_rng, branch_rng, log_rng = understory_rngs
    layers = {"area": (area, area_trees, shrub_rng, branch_rng, log_rng)}
    if surround is not None:
        layers["surround"] = (surround, surround_trees, *surround_understory_rng.spawn(3))
    shrubs, logs = {}, {}
    branch_parts, shrub_parts = {}, {}
    all_trees = area_trees + surround_trees
    for name, (region, trees, shrubs_rng, branches_rng, logs_rng) in layers.items():
        shrubs[name] = _place_shrubs(config, region, shrubs_rng, ground)
        shrub_parts[name] = _fan_mesh(_keep_clear(
            _shrub_fans(config, shrubs[name], shrubs_rng, ground), targets, config, ground))
        branch_parts[name] = _branch_mesh(_keep_clear(
            _dead_branches(config, trees, branches_rng, ground), targets, config, ground))
        # Area logs avoid the area's trunks (they lie wholly inside it, and the surround's
        # trunks stand outside the strip); the surround's avoid every trunk.
        logs[name] = _place_logs(config, region, logs_rng, ground,
                                 area_trees if name == "area" else all_trees, targets)

    def trunks(trees):
        return _joined([_trunk_mesh(tree, config.trunk_sides, ground) for tree in trees])

    empty = (np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    parts = {
        "ground": (*ground.vertices_faces(), FaceLabel.GROUND),
        "trunks": (*trunks(area_trees), FaceLabel.TRUNK),
        "surround trunks": (*trunks(surround_trees), FaceLabel.TRUNK),
        "logs": (*_joined([_log_mesh(log) for log in logs["area"]]), FaceLabel.TRUNK),
        "surround logs": (*_joined([_log_mesh(log) for log in logs.get("surround", ())]),
                          FaceLabel.TRUNK),
        "crowns": (*_foliage_mesh(config, area_trees, area_blobs, leaf_rng, ground),
                   FaceLabel.FOLIAGE),
        "surround crowns": (*(_foliage_mesh(config, surround_trees, surround_blobs,
                                            surround_leaf_rng, ground)
                              if surround_trees else empty), FaceLabel.FOLIAGE),
        "shrubs": (*shrub_parts["area"], FaceLabel.FOLIAGE),
        "surround shrubs": (*shrub_parts.get("surround", empty), FaceLabel.FOLIAGE),
        "branches": (*branch_parts["area"], FaceLabel.FOLIAGE),
        "surround branches": (*branch_parts.get("surround", empty), FaceLabel.FOLIAGE),
    }
    vertices, faces, labels = _concatenate(parts.values())
    ends = np.cumsum([len(f) for _, f, _ in parts.values()])
    face_ranges = {name: (int(end - len(part[1])), int(end))
                   for name, part, end in zip(parts, parts.values(), ends, strict=True)}
    return Forest(scene=_scene_exact(vertices, faces, labels), targets=targets,
                  trees=all_trees, terrain=ground,
                  area_m=(0.0, 0.0, float(width), float(depth)), config=config,
                  target_prior=prior, shrubs=shrubs["area"] + shrubs.get("surround", ()),
                  logs=logs["area"] + logs.get("surround", ()), face_ranges=face_ranges)


@dataclass(frozen=True)
class _Region:
    """Where a layer is drawn: a box, less a hole where one is given (the surround is the
    grid's box less the area)."""

    low: tuple[float, float]
    high: tuple[float, float]
    hole: tuple[float, float, float, float] | None = None
    """(x0, y0, x1, y1) inside the box, or None."""

    @property
    def area_m2(self) -> float:
        box = (self.high[0] - self.low[0]) * (self.high[1] - self.low[1])
        if self.hole is None:
            return box
        hx0, hy0, hx1, hy1 = self.hole
        return box - max(0.0, hx1 - hx0) * max(0.0, hy1 - hy0)

    def with_hole_grown(self, margin_m: float) -> _Region:
        hx0, hy0, hx1, hy1 = self.hole
        return _Region(self.low, self.high,
                       (hx0 - margin_m, hy0 - margin_m, hx1 + margin_m, hy1 + margin_m))

    def holds(self, xy: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """(N,) bool: points (N, 2) at least ``margin_m`` inside the box and outside the hole."""
        xy = np.atleast_2d(xy)
        inside = ((xy >= np.add(self.low, margin_m)).all(axis=1)
                  & (xy <= np.subtract(self.high, margin_m)).all(axis=1))
        if self.hole is None:
            return inside
        hx0, hy0, hx1, hy1 = self.hole
        in_hole = ((xy[:, 0] > hx0 - margin_m) & (xy[:, 0] < hx1 + margin_m)
                   & (xy[:, 1] > hy0 - margin_m) & (xy[:, 1] < hy1 + margin_m))
        return inside & ~in_hole


# --- terrain -----------------------------------------------------------------------------------

_ROUGHNESS_WAVES = 48
"""Plane waves summed into the ground's micro-relief: enough that its heights are close to
Gaussian (a sum of many waves of random phase), few enough to cost little."""

_ROUGHNESS_WAVELENGTHS_M = (2.0, 6.0)
"""Wavelengths of the micro-relief's waves: hummocks and hollows a metre or three across, at
least four ground cells per wave at the default 0.5 m spacing."""


def _make_terrain(config: ForestConfig, rng: np.random.Generator) -> Terrain:
    """The relief over the area's grid and the surround's whole cells beyond it."""
    width, depth = config.area_size_m
    nx = max(2, math.ceil(width / config.ground_spacing_m - 1e-9))
    ny = max(2, math.ceil(depth / config.ground_spacing_m - 1e-9))
    dx, dy = width / nx, depth / ny
    sx = math.ceil(config.surround_m / dx - 1e-9) if config.surround_m > 0 else 0
    sy = math.ceil(config.surround_m / dy - 1e-9) if config.surround_m > 0 else 0
    # The area's coordinates exactly as the island has them (linspace ends on the far edge).
    xs = np.concatenate([dx * np.arange(-sx, 0), np.linspace(0.0, width, nx + 1),
                         dx * np.arange(nx + 1, nx + sx + 1)])
    ys = np.concatenate([dy * np.arange(-sy, 0), np.linspace(0.0, depth, ny + 1),
                         dy * np.arange(ny + 1, ny + sy + 1)])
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
    return Terrain(origin_m=(0.0, 0.0), spacing_m=(dx, dy), heights_m=heights,
                   origin_index=(sx, sy))


def _roughened(relief: Terrain, config: ForestConfig, rng: np.random.Generator) -> Terrain:
    """The relief plus the ground's micro-relief: :data:`_ROUGHNESS_WAVES` plane waves of random
    direction, wavelength and phase, a function of x and y (so the same inside the area at
    every surround), scaled so that their sum's standard deviation is ``ground_roughness_m``
    (each wave of amplitude a adds a^2 / 2 to the variance). ``relief`` itself when there is
    no roughness."""
    if config.ground_roughness_m == 0:
        return relief
    angles = rng.uniform(0.0, 2.0 * np.pi, _ROUGHNESS_WAVES)
    wavelengths = rng.uniform(*_ROUGHNESS_WAVELENGTHS_M, _ROUGHNESS_WAVES)
    phases = rng.uniform(0.0, 2.0 * np.pi, _ROUGHNESS_WAVES)
    amplitude = config.ground_roughness_m * math.sqrt(2.0 / _ROUGHNESS_WAVES)
    vertices, _ = relief.vertices_faces()
    x = vertices[:, 0].reshape(relief.heights_m.shape)
    y = vertices[:, 1].reshape(relief.heights_m.shape)
    bumps = np.zeros_like(x)
    for angle, wavelength, phase in zip(angles, wavelengths, phases, strict=True):
        along = x * math.cos(angle) + y * math.sin(angle)
        bumps += np.cos(2.0 * np.pi * along / wavelength + phase)
    return Terrain(origin_m=relief.origin_m, spacing_m=relief.spacing_m,
                   heights_m=relief.heights_m + amplitude * bumps,
                   origin_index=relief.origin_index)


# --- trees -------------------------------------------------------------------------------------

def _place_trees(config: ForestConfig, terrain: Terrain, rng: np.random.Generator,
                 region: _Region, n_trees: int, existing: np.ndarray | None = None
                 ) -> tuple[tuple[Tree, ...], list[np.ndarray]]:
    """``n_trees`` trunk positions in ``region`` by dart throwing (minimum spacing, also from
    the ``existing`` (M, 2) trunks), then each tree's shape.

    Returns the trees and per tree its crown blobs (see :func:`_irregular_blobs`), used only by
    irregular crowns (empty otherwise).
    """
    in_area = region.hole is None
    existing = np.zeros((0, 2)) if existing is None else existing
    positions = np.zeros((0, 2))
    attempts = 0
    while len(positions) < n_trees:
        attempts += 1
        if attempts > _PLACEMENT_ATTEMPTS_PER_ITEM * max(n_trees, 1):
            raise InputError("", "trees_per_hectare",
                             f"could not place {n_trees} trunks {config.min_trunk_spacing_m:g} m "
                             f"apart{'' if in_area else ' in the surround'}; lower the density "
                             "or min_trunk_spacing_m")
        candidate = rng.uniform(region.low, region.high)
        if not in_area and not region.holds(candidate)[0]:
            continue
        taken = positions if in_area else np.vstack([existing, positions])
        if len(taken) and np.min(np.hypot(*(taken - candidate).T)) \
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
                          crown_height_m=height, in_area=in_area))
        blobs.append(_irregular_blobs(radius, height, rng) if shape is CrownShape.IRREGULAR
                     else np.zeros((0, 5)))
    return tuple(trees), blobs


def _on_ground(trees: tuple[Tree, ...], ground: Terrain) -> tuple[Tree, ...]:
    """The trees with their bases at the ground's height (the roughness lifts or sinks them)."""
    if not trees:
        return trees
    z = ground.height_m(np.array([t.base_m[:2] for t in trees]))
    return tuple(dataclasses.replace(t, base_m=(t.base_m[0], t.base_m[1], float(h)))
                 for t, h in zip(trees, z, strict=True))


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


def _inside_envelope(points: np.ndarray, shape: CrownShape, radius: float, height: float,
                     blobs: np.ndarray) -> np.ndarray:
    """(N,) bool: points (N, 3) relative to an envelope's base point (the centre of its lowest
    horizontal slice) lie inside a crown or shrub envelope of that shape, footprint radius and
    height (``blobs``: an irregular crown's, see :func:`_irregular_blobs`)."""
    r, h = radius, height
    if shape is CrownShape.ELLIPSOID:
        return ((points[:, 0] / r) ** 2 + (points[:, 1] / r) ** 2
                + ((points[:, 2] - h / 2.0) / (h / 2.0)) ** 2) <= 1.0
    if shape is CrownShape.CONE:
        rho = np.hypot(points[:, 0], points[:, 1])
        return (points[:, 2] >= 0.0) & (points[:, 2] <= h) & (rho <= r * (1.0 - points[:, 2] / h))
    offsets = (points[:, None, :] - blobs[None, :, :3]) / blobs[None, :, [3, 3, 4]]
    return ((offsets ** 2).sum(axis=2) <= 1.0).any(axis=1)


def _prism_faces(sides: int, bottom_cap: bool) -> np.ndarray:
    """(F, 3) int64 faces of a prism whose first ``sides`` vertices ring its bottom and the next
    ``sides`` its top (same order, counter-clockwise seen from the top end): the walls, the top
    cap, and the bottom cap where asked."""
    i = np.arange(sides)
    j = (i + 1) % sides
    walls = np.concatenate([np.column_stack([i, j, sides + j]),
                            np.column_stack([i, sides + j, sides + i])])
    caps = [np.column_stack([np.full(sides - 2, sides), sides + i[1:-1], sides + i[2:]])]
    if bottom_cap:
        caps.append(np.column_stack([np.zeros(sides - 2, dtype=np.int64), i[2:], i[1:-1]]))
    return np.concatenate([walls, *caps]).astype(np.int64)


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
    return np.vstack([bottom, top]), _prism_faces(sides, bottom_cap=False)


def _foliage_mesh(config: ForestConfig, trees: tuple[Tree, ...], blobs: list[np.ndarray],
                  rng: np.random.Generator, terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    """Leaf clusters (:func:`_leaf_fans`) with their centres uniform (Poisson) inside each crown
    envelope, at the configuration's leaf area density."""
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
        local = local[_inside_envelope(local, tree.crown_shape, r, h, tree_blobs)]
        x, y, z = tree.base_m
        centres.append(local + np.array([x, y, z + tree.crown_base_height_m]))
        floors.append(np.full(len(local), tree.crown_base_z_m))
    cluster_centres = np.concatenate(centres) if centres else np.zeros((0, 3))
    crown_floor = np.concatenate(floors) if floors else np.zeros(0)
    return _fan_mesh(_leaf_fans(config, cluster_centres, crown_floor, radius,
                                config.leaf_max_tilt_deg, rng, terrain,
                                _LEAF_GROUND_CLEARANCE_M))


def _leaf_fans(config: ForestConfig, centres: np.ndarray, floors: np.ndarray, radius,
               max_tilt_deg: float, rng: np.random.Generator, terrain: Terrain,
               ground_clearance_m: float) -> np.ndarray:
    """Leaf clusters about ``centres`` (n, 3): per cluster its centre vertex, then its rim.

    A cluster is a fan of ``m = leaf_cluster_triangles`` triangles around a centre vertex they
    share: a rim of ``m`` vertices at ``radius`` (a number, or (n,) per cluster) in the plane
    normal to the cluster's normal (within ``max_tilt_deg`` of the vertical), angles jittered,
    each rim vertex pushed out of the plane by up to ``leaf_cluster_crumple * radius``. A
    cluster whose rim hangs below its ``floors`` (n,) height, or reaches within
    ``ground_clearance_m`` of the ground, is lifted so that it does not.

    Returns
    -------
    (n, m + 1, 3) float64, metres, world frame.
    """
    m = config.leaf_cluster_triangles
    n = len(centres)
    normals = _random_normals(n, math.radians(max_tilt_deg), rng)
    first, second = _orthonormal_basis(normals)
    angles = (rng.uniform(0.0, 2.0 * np.pi, n)[:, None]
              + (np.arange(m)[None, :] + rng.uniform(-0.3, 0.3, (n, m))) * (2.0 * np.pi / m))
    lift = config.leaf_cluster_crumple * rng.uniform(-1.0, 1.0, (n, m))
    size = radius if np.ndim(radius) == 0 else np.asarray(radius)[:, None, None]
    rim = centres[:, None, :] + size * (
        np.cos(angles)[:, :, None] * first[:, None, :]
        + np.sin(angles)[:, :, None] * second[:, None, :]
        + lift[:, :, None] * normals[:, None, :])                           # (n, m, 3)
    # A cluster near the envelope's bottom may hang below it, or, on a steep slope, into the
    # ground uphill of its trunk: lift it, so that the crown base is exactly the lowest leaf,
    # the open space under the crowns stays clean and no leaf is buried.
    lift_up = np.maximum(floors - rim[:, :, 2].min(axis=1), 0.0)
    if n:
        points = np.concatenate([centres[:, None, :], rim], axis=1).reshape(-1, 3)
        buried = (terrain.height_m(points[:, :2]) + ground_clearance_m - points[:, 2])
        lift_up = np.maximum(lift_up, buried.reshape(n, m + 1).max(axis=1))
    centres = centres + lift_up[:, None] * np.array([0.0, 0.0, 1.0])
    rim[:, :, 2] += lift_up[:, None]
    return np.concatenate([centres[:, None, :], rim], axis=1)


def _fan_mesh(fans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices and (F, 3) faces of (n, m + 1, 3) leaf clusters (:func:`_leaf_fans`)."""
    n, k = fans.shape[:2]
    m = k - 1
    vertices = fans.reshape(-1, 3)
    base = k * np.arange(n, dtype=np.int64)[:, None]                         # centre vertex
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
                   rng: np.random.Generator, prior: RingPrior | None = None,
                   ground: Terrain | None = None) -> tuple[Target, ...]:
    """Targets at random points inside crown footprints, clear of trunks and of each other;
    with ``prior``, each point kept with probability density / the prior's largest density
    (rejection sampling). Placed on ``terrain`` (each target below its tree's crown base
    there), then laid on ``ground`` (default: ``terrain``), the terrain with its roughness:
    where they lie does not change with the roughness."""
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
        axes = _body_axes(heading_deg)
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
        if ground is not None and ground is not terrain:
            vertices, faces = _target_mesh(templates[posture], centre, axes, ground)
        under = float((terrain if ground is None else ground).height_m(centre[None, :])[0])
        targets.append(Target(index=len(targets), vertices_m=vertices, faces=faces,
                              centre_m=(float(centre[0]), float(centre[1]), under),
                              heading_deg=heading_deg, posture=posture))
        placed_centres.append(centre)
        placed_axes.append(axes)
        placed_half.append(half + config.target_clearance_m / 2)
    return tuple(targets)


_UNIT_CORNERS = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])


def redraw_targets(forest: Forest, rng: np.random.Generator) -> Forest:
    """The same forest with its targets drawn afresh: as many, placed as the generator places
    them (under the area's crowns, clear of trunks and of each other), from ``rng``.

    For a reference that knows where people are likely to lie but not where these ones lie
    (:mod:`nbvplan.sim.ceiling`). The understory stays as it is: it made way for the first
    targets only, so a redrawn target may lie inside a shrub, as a person may. Placed and laid
    on the ground as it is (roughness included).
    """
    x0, y0, x1, y1 = forest.area_m
    inside = tuple(t for t in forest.trees
                   if x0 <= t.base_m[0] <= x1 and y0 <= t.base_m[1] <= y1)
    targets = _place_targets(forest.config, forest.terrain, inside, rng)
    return dataclasses.replace(forest, targets=targets)


def lay_body(index: int, centre_xy: np.ndarray, heading_deg: float, posture: Posture,
             size_m: tuple[float, float, float], ground) -> Target:
    """A target body of the study's shape lying (or sitting) at ``centre_xy`` on ``ground``.

    For probes laid where a planner's own model says the ground is (``ground`` is anything
    with ``height_m((N, 2) xy) -> (N,)`` metres, e.g. an estimated ground model), not only on a
    forest's terrain. The body is draped as :func:`_place_targets` drapes it.
    """
    centre = np.asarray(centre_xy, dtype=np.float64).reshape(2)
    vertices, faces = _target_mesh(_body_boxes(posture, size_m), centre,
                                   _body_axes(heading_deg), ground)
    under = float(np.asarray(ground.height_m(centre[None, :])).reshape(-1)[0])
    return Target(index=index, vertices_m=vertices, faces=faces,
                  centre_m=(float(centre[0]), float(centre[1]), under),
                  heading_deg=float(heading_deg), posture=posture)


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


# --- understory --------------------------------------------------------------------------------

_SHRUB_RADIUS_M = (0.4, 1.2)
"""Footprint radius of a shrub, uniform over this range, metres."""

_SHRUB_LEAF_AREA_DENSITY_M2_PER_M3 = 3.0
"""Leaf area per cubic metre of shrub, as in the crowns: a ray through a metre of shrub gets
through with probability about exp(-0.5 * 3 * 1) = 0.22."""

_SHRUB_CLUSTER_RADIUS_M = 0.45
"""Radius of a shrub's leaf clusters (at most half its height), metres: smaller than the
crowns' (the leaves of a shrub are small and its envelope is)."""

_SHRUB_LEAF_MAX_TILT_DEG = 60.0
"""A shrub's clusters are tilted up to this from the horizontal: less flat than a crown's."""

_UNDERSTORY_GROUND_CLEARANCE_M = 0.03
"""A shrub's lowest leaves and a dead branch's tip stay this far above the ground."""

_BRANCH_LOWEST_M = 1.0
"""Dead branches grow from this height above the trunk's base up to the crown base; below it a
trunk is clean (browsing, snow and people break them off)."""

_BRANCH_CROWN_GAP_M = 0.1
"""The highest dead branch starts this far below the crown base."""

_BRANCH_LENGTH_M = (0.4, 1.5)
"""Length of a dead branch, uniform over this range, metres."""

_BRANCH_ELEVATION_DEG = (-35.0, 5.0)
"""A dead branch points this far above (+) or below (-) the horizontal: level or hanging."""

_BRANCH_RADIUS_M = 0.025
"""Radius of a dead branch at the trunk; it tapers to a point (a three-sided spike)."""

_LOG_LENGTH_M = (2.0, 8.0)
_LOG_RADIUS_M = (0.1, 0.25)
_LOG_SIDES = 8
_LOG_AXIS_HEIGHT = 0.6
"""A log's axis lies this many radii above the ground at each end: a fifth of it sunk in."""

_LOG_TRUNK_GAP_M = 0.05
"""Smallest gap between a log and a trunk, metres."""

_UNDERSTORY_TARGET_GAP_M = 0.05
"""A leaf cluster, branch or log this close to a target's bounding box is left out."""


def _place_shrubs(config: ForestConfig, region: _Region, rng: np.random.Generator,
                  ground: Terrain) -> tuple[Shrub, ...]:
    """Shrubs as a Boolean model over ``region``: centres Poisson with the density at which
    discs of :data:`_SHRUB_RADIUS_M` cover ``shrub_cover`` of the ground (the share of ground
    under no disc is exp(-density * mean disc area)), heights in ``shrub_height_m``."""
    if config.shrub_cover == 0:
        return ()
    low, high = _SHRUB_RADIUS_M
    mean_disc = math.pi * (high ** 3 - low ** 3) / (3.0 * (high - low))
    density = -math.log1p(-config.shrub_cover) / mean_disc
    box = (region.high[0] - region.low[0]) * (region.high[1] - region.low[1])
    n = int(rng.poisson(density * box))
    xy = rng.uniform(region.low, region.high, (n, 2))
    radius = rng.uniform(low, high, n)
    height = rng.uniform(*config.shrub_height_m, n)
    keep = region.holds(xy)  # the same process, restricted to the region
    z = ground.height_m(xy[keep]) if keep.any() else np.zeros(0)
    return tuple(Shrub((float(x), float(y), float(h)), float(r), float(t))
                 for (x, y), h, r, t in zip(xy[keep], z, radius[keep], height[keep], strict=True))


def _shrub_fans(config: ForestConfig, shrubs: tuple[Shrub, ...], rng: np.random.Generator,
                ground: Terrain) -> np.ndarray:
    """The shrubs' leaf clusters (:func:`_leaf_fans`), centres uniform (Poisson) inside each
    shrub's ellipsoid (from the ground to its top), at
    :data:`_SHRUB_LEAF_AREA_DENSITY_M2_PER_M3`."""
    m = config.leaf_cluster_triangles
    centres, floors, radii = [], [], []
    for shrub in shrubs:
        r, h = shrub.radius_m, shrub.height_m
        size = min(_SHRUB_CLUSTER_RADIUS_M, h / 2.0)
        cluster_area = 0.5 * m * size ** 2 * math.sin(2.0 * math.pi / m)
        n_box = int(rng.poisson(_SHRUB_LEAF_AREA_DENSITY_M2_PER_M3 * 4.0 * r * r * h
                                / cluster_area))
        local = rng.uniform((-r, -r, 0.0), (r, r, h), (n_box, 3))
        local = local[_inside_envelope(local, CrownShape.ELLIPSOID, r, h, np.zeros((0, 5)))]
        centres.append(local + np.array(shrub.centre_m))
        floors.append(np.full(len(local), shrub.centre_m[2]))
        radii.append(np.full(len(local), size))
    if not centres:
        return np.zeros((0, m + 1, 3))
    return _leaf_fans(config, np.concatenate(centres), np.concatenate(floors),
                      np.concatenate(radii), _SHRUB_LEAF_MAX_TILT_DEG, rng, ground,
                      _UNDERSTORY_GROUND_CLEARANCE_M)


def _dead_branches(config: ForestConfig, trees: tuple[Tree, ...], rng: np.random.Generator,
                   ground: Terrain) -> np.ndarray:
    """Dead lower branches: per tree Poisson, ``dead_branches_per_m`` per metre of bare trunk
    (from :data:`_BRANCH_LOWEST_M` up to the crown base), each a three-sided spike from inside
    the trunk outwards. A spike whose tip would reach into the ground is left out.

    Returns
    -------
    (n, 4, 3) float64: per branch its three base corners, then its tip.
    """
    blocks = []
    if config.dead_branches_per_m > 0:
        for tree in trees:
            bare = max(tree.crown_base_height_m - _BRANCH_CROWN_GAP_M - _BRANCH_LOWEST_M, 0.0)
            count = int(rng.poisson(config.dead_branches_per_m * bare))
            height = rng.uniform(_BRANCH_LOWEST_M, _BRANCH_LOWEST_M + bare, count)
            azimuth = rng.uniform(0.0, 2.0 * np.pi, count)
            elevation = np.radians(rng.uniform(*_BRANCH_ELEVATION_DEG, count))
            length = rng.uniform(*_BRANCH_LENGTH_M, count)
            out = np.column_stack([np.cos(azimuth), np.sin(azimuth), np.zeros(count)])
            direction = (np.cos(elevation)[:, None] * out
                         + np.sin(elevation)[:, None] * np.array([0.0, 0.0, 1.0]))
            # The base sits inside the tapered trunk, so that no gap shows where it grows.
            radius_here = tree.trunk_radius_m * (1.0 - 0.4 * height / tree.trunk_height_m)
            base = np.array(tree.base_m) + np.column_stack(
                [0.7 * radius_here[:, None] * out[:, :2], height])
            side = np.column_stack([-out[:, 1], out[:, 0], np.zeros(count)])  # horizontal
            up = np.cross(direction, side)
            corners = [base + _BRANCH_RADIUS_M * (math.cos(a) * side + math.sin(a) * up)
                       for a in (0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)]
            blocks.append(np.stack([*corners, base + length[:, None] * direction], axis=1))
    if not blocks:
        return np.zeros((0, 4, 3))
    spikes = np.concatenate(blocks)
    tips = spikes[:, 3]
    return spikes[tips[:, 2] >= ground.height_m(tips[:, :2]) + _UNDERSTORY_GROUND_CLEARANCE_M]


def _branch_mesh(spikes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices and (F, 3) faces of (n, 4, 3) dead branches (:func:`_dead_branches`)."""
    base = 4 * np.arange(len(spikes), dtype=np.int64)[:, None, None]
    faces = base + np.array([[0, 1, 3], [1, 2, 3], [2, 0, 3]], dtype=np.int64)[None]
    return spikes.reshape(-1, 3), faces.reshape(-1, 3)


def _keep_clear(blocks: np.ndarray, targets: tuple[Target, ...], config: ForestConfig,
                ground: Terrain) -> np.ndarray:
    """The (n, k, 3) blocks (leaf clusters, branches) that stay :data:`_UNDERSTORY_TARGET_GAP_M`
    clear of every target's body: each block's bounding box in the target's body frame (x to
    its right, y along its heading, z up from the ground, as :func:`_target_mesh` lays it)
    against the body's boxes grown by the gap. A shrub over a body keeps its leaves above it."""
    if not len(blocks) or not targets:
        return blocks
    gap = _UNDERSTORY_TARGET_GAP_M
    low, high = blocks.min(axis=1), blocks.max(axis=1)
    keep = np.ones(len(blocks), dtype=bool)
    for target in targets:
        t_low, t_high = target.bounds_m[0] - gap, target.bounds_m[1] + gap
        near = np.flatnonzero(keep & (low < t_high).all(axis=1) & (high > t_low).all(axis=1))
        if not len(near):
            continue
        points = blocks[near]
        xy = (points[..., :2] - target.centre_m[:2]) @ _body_axes(target.heading_deg).T
        z = (points[..., 2] + TARGET_SINK_M
             - ground.height_m(points[..., :2].reshape(-1, 2)).reshape(points.shape[:2]))
        local = np.concatenate([xy, z[..., None]], axis=-1)
        b_low, b_high = local.min(axis=1)[:, None, :], local.max(axis=1)[:, None, :]
        boxes = _body_boxes(target.posture, config.target_size_m)             # (3, 2, 3)
        touches = ((b_low < boxes[None, :, 1] + gap) & (b_high > boxes[None, :, 0] - gap)
                   ).all(axis=-1).any(axis=-1)
        keep[near[touches]] = False
    return blocks[keep]


def _body_axes(heading_deg: float) -> np.ndarray:
    """(2, 2) rows: a body's right and forward unit vectors (x, y) for its compass heading."""
    heading = math.radians(heading_deg)
    return np.array([[math.cos(heading), -math.sin(heading)],
                     [math.sin(heading), math.cos(heading)]])


def _place_logs(config: ForestConfig, region: _Region, rng: np.random.Generator,
                ground: Terrain, trees: tuple[Tree, ...], targets: tuple[Target, ...]
                ) -> tuple[Log, ...]:
    """``logs_per_hectare`` logs in ``region`` (each wholly inside it), random lengths, radii
    and headings, clear of ``trees``' trunks and of the targets' bounding boxes (by
    :data:`_UNDERSTORY_TARGET_GAP_M`; a log drawn there is drawn again, so that the density
    holds); each end's axis :data:`_LOG_AXIS_HEIGHT` radii above the ground there."""
    n_logs = round(config.logs_per_hectare * region.area_m2 / 1e4)
    trunk_xy = np.array([t.base_m[:2] for t in trees]).reshape(-1, 2)
    trunk_r = np.array([t.trunk_radius_m for t in trees])
    # Each body's footprint in its own frame: the segment is put there and clipped to it.
    bodies = [(np.array(t.centre_m[:2]), _body_axes(t.heading_deg),
               np.abs(_body_boxes(t.posture, config.target_size_m)[:, :, :2]).max(axis=(0, 1)))
              for t in targets]
    logs: list[Log] = []
    attempts = 0
    while len(logs) < n_logs:
        attempts += 1
        if attempts > _PLACEMENT_ATTEMPTS_PER_ITEM * n_logs:
            raise InputError("", "logs_per_hectare", f"could not place {n_logs} logs clear of "
                             "the trunks and targets; lower logs_per_hectare")
        centre = rng.uniform(region.low, region.high)
        length = rng.uniform(*_LOG_LENGTH_M)
        radius = rng.uniform(*_LOG_RADIUS_M)
        heading = rng.uniform(0.0, 2.0 * np.pi)
        half = 0.5 * length * np.array([math.cos(heading), math.sin(heading)])
        a, b = centre - half, centre + half
        if not region.holds(np.stack([a, b]), margin_m=radius).all() or (
                region.hole is not None and _segment_meets_box(a, b, region.hole, radius)):
            continue
        if len(trunk_xy) and (_segment_distance(a, b, trunk_xy)
                              < trunk_r + radius + _LOG_TRUNK_GAP_M).any():
            continue
        if any(_segment_meets_box((a - at) @ axes.T, (b - at) @ axes.T, (*-half, *half),
                                  radius + _UNDERSTORY_TARGET_GAP_M)
               for at, axes, half in bodies):
            continue
        ends = np.stack([a, b])
        z = ground.height_m(ends) + _LOG_AXIS_HEIGHT * radius
        logs.append(Log(tuple(tuple(float(v) for v in (*xy, h)) for xy, h in zip(ends, z,
                                                                                strict=True)),
                        float(radius)))
    return tuple(logs)


def _log_mesh(log: Log) -> tuple[np.ndarray, np.ndarray]:
    """A log as a capped prism of :data:`_LOG_SIDES` sides along its axis."""
    a, b = np.array(log.ends_m)
    axis = (b - a) / np.linalg.norm(b - a)
    side = np.cross(axis, (0.0, 0.0, 1.0))
    side /= np.linalg.norm(side)
    up = np.cross(side, axis)
    angles = 2.0 * np.pi * np.arange(_LOG_SIDES) / _LOG_SIDES
    ring = log.radius_m * (np.cos(angles)[:, None] * side + np.sin(angles)[:, None] * up)
    return np.vstack([a + ring, b + ring]), _prism_faces(_LOG_SIDES, bottom_cap=True)


def _segment_distance(a: np.ndarray, b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,) distances from (N, 2) points to the segment from ``a`` to ``b`` (2D)."""
    along = b - a
    t = np.clip(((points - a) @ along) / float(along @ along), 0.0, 1.0)
    return np.hypot(*(points - (a + t[:, None] * along)).T)


def _segment_meets_box(a: np.ndarray, b: np.ndarray, box, margin_m: float) -> bool:
    """Whether the segment from ``a`` to ``b`` (2D) meets the box (x0, y0, x1, y1) grown by
    ``margin_m`` (square corners: a little more than the true margin there), by clipping it
    to the box's slabs (Liang and Barsky)."""
    x0, y0, x1, y1 = box
    low, high = np.array([x0 - margin_m, y0 - margin_m]), np.array([x1 + margin_m, y1 + margin_m])
    enter, leave = 0.0, 1.0
    for k in range(2):
        step = b[k] - a[k]
        if step == 0.0:
            if not low[k] <= a[k] <= high[k]:
                return False
            continue
        t0, t1 = sorted(((low[k] - a[k]) / step, (high[k] - a[k]) / step))
        enter, leave = max(enter, t0), min(leave, t1)
        if enter > leave:
            return False
    return True


# --- helpers -----------------------------------------------------------------------------------

def _joined(meshes) -> tuple[np.ndarray, np.ndarray]:
    """One mesh of many ``(vertices, faces)`` pairs, faces renumbered; empty for none."""
    vertices, faces, offset = [np.zeros((0, 3))], [np.zeros((0, 3), dtype=np.int64)], 0
    for v, f in meshes:
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.concatenate(vertices), np.concatenate(faces)


def _concatenate(parts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One labelled mesh of ``(vertices, faces, label)`` parts, in order."""
    parts = list(parts)
    vertices, faces = _joined((v, f) for v, f, _ in parts)
    labels = np.concatenate([np.full(len(f), int(label), dtype=np.uint8) for _, f, label in parts])
    return vertices, faces, labels


def _scene_exact(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray) -> Scene:
    """A Scene whose faces are exactly the given ones (target ids are aligned with them)."""
    scene = Scene.from_arrays(vertices, faces, labels)
    if scene.dropped_faces:
        raise RuntimeError(f"generated mesh had {scene.dropped_faces} degenerate faces")
    return scene
