"""What photogrammetry of the first flight would recover: a 2.5D surface mesh.

The planner should plan on what the initial nadir photos reconstructed, not on the true forest.
This module models that reconstruction the way OpenDroneMap builds its default mesh (a 2.5D
mesh from a digital surface model), in four steps:

1. **Observation.** Every ``pixel_stride``-th pixel of each camera casts a ray through its
   centre (:meth:`Camera.pixel_rays_w`, the renderer's rays) into the true scene; the first hit
   is a candidate 3D point. A stride of s keeps the pixels ``(s // 2 + k s, s // 2 + l s)``.
2. **Multi-view test.** Dense matching needs a surface patch in at least two photos: a point
   counts only where at least ``min_views`` distinct cameras have a first hit in the same cubic
   cell of side ``cell_m`` (cell index ``floor(p / cell_m)``, mesh frame). A leaf glimpsed by one
   camera, or the ground seen through one gap only, is not reconstructed.
3. **Surface model.** Per square xy cell of side ``cell_m`` (the same ``floor(x / cell_m)``
   grid) the HIGHEST kept point's z: a 2.5D surface that cannot hold anything under an
   overhang, so a closed roof hides the ground beneath it and a crown hides what is under its
   top.
4. **Holes and mesh.** A cell that some ray hit but where no point survived the multi-view test
   is a hole and is interpolated from the cells around it (:func:`nbvplan.ground.fill_holes`,
   a membrane that never leaves the range of its surroundings; ODM fills the gaps of its DSM
   too, by inverse-distance weighting). So is a cell that no ray hit but that cells with hits
   enclose (:func:`nbvplan.ground.enclosed`: on both sides along its row and its column),
   which sparse sampling leaves now and then. Any other cell lies outside the survey and is
   left out: no vertex. Each known cell centre becomes a vertex at its height, two triangles
   per 2 x 2 block of cells (:func:`nbvplan.ground.heightfield_mesh`).

The mesh has no face labels: a real reconstruction has none. There is no randomness: the same
scene and cameras give the same mesh, bit for bit.

Cost, default forest (44 000 faces, 36 nadir cameras of 640 x 480 30 m up), one core: about
0.45 s per million rays, casts and binning together; see :data:`DEFAULT_PIXEL_STRIDE`.

What the model leaves out: matching errors and noise (hits are exact), texture (a uniform
surface matches as well as a textured one), occlusion between the two views of a match (a
cell counts when each camera hits it, not when both see the same point), and meshing
artefacts beyond the 2.5D grid.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nbvplan.camera import Camera
from nbvplan.checks import check_integer, check_number
from nbvplan.errors import InputError
from nbvplan.ground import MAX_GRID_CELLS, GroundModel, enclosed, fill_holes, heightfield_mesh
from nbvplan.scene import Scene
from nbvplan.visibility import single_threaded_blas

DEFAULT_PIXEL_STRIDE = 4
"""Every 4th pixel along each image axis: on the default forest (36 cameras of 640 x 480) that
is 691 200 rays, about 0.3 s on one core (seed 1: 4 750 vertices, 9 160 faces). A pixel covers
6.6 cm of ground from 30 m up, so a stride of 4 spaces one camera's rays 26 cm apart and every
0.5 m cell gets a few rays from each of the many cameras that see it. Stride 2 costs four times
as much (1.5 s) for the same surface within 1 cm (median); stride 8, a quarter (0.1 s), fills
three times as many holes."""


@dataclass(frozen=True)
class ReconstructionConfig:
    """How the photogrammetry model samples, matches and grids."""

    pixel_stride: int = DEFAULT_PIXEL_STRIDE
    """Cast a ray through every ``pixel_stride``-th pixel along each image axis; in [1, 1000].
    Larger is faster and sparser: keep a few rays per camera per ``cell_m`` cell."""
    min_views: int = 2
    """A point counts where at least this many distinct cameras hit the same 3D cell; in
    [1, 1000]. 2 is what two-view stereo matching needs; 1 keeps every first hit."""
    cell_m: float = 0.5
    """Side of the 3D cells of the multi-view test and of the xy cells of the surface model
    (the mesh's vertex spacing), metres; in [0.01, 100]. At 0.5 m the default forest's mesh
    has about 4 800 vertices (its crowns reach past the 30 m x 30 m area)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "pixel_stride",
                           check_integer("pixel_stride", self.pixel_stride, 1, 1000))
        object.__setattr__(self, "min_views", check_integer("min_views", self.min_views, 1, 1000))
        object.__setattr__(self, "cell_m", check_number("cell_m", self.cell_m, 0.01, 100.0))


@dataclass(frozen=True, eq=False)
class Reconstruction:
    """A modelled photogrammetry mesh and the surface grid it was triangulated from."""

    vertices_m: np.ndarray
    """(N, 3) float64, metres, mesh frame: one vertex per known surface cell, at its centre."""
    faces: np.ndarray
    """(F, 3) int64 indices into ``vertices_m``, normals up; no labels."""
    origin_m: tuple[float, float]
    """(x, y) of the centre of surface cell (0, 0), metres, mesh frame."""
    cell_m: float
    """Side of a surface cell in metres."""
    heights_m: np.ndarray
    """(ny, nx) float64 surface heights, row j along +y, column i along +x; NaN outside the
    survey (cells that no ray hit and that cells with hits do not enclose)."""
    filled: np.ndarray
    """(ny, nx) bool: cells whose height was interpolated (holes), not observed."""
    n_rays: int
    """Rays cast, all cameras together."""
    n_points: int
    """First hits that passed the multi-view test."""

    def __post_init__(self) -> None:
        for array in (self.vertices_m, self.faces, self.heights_m, self.filled):
            array.setflags(write=False)


def reconstruct(scene: Scene, cameras: Sequence[Camera],
                config: ReconstructionConfig | None = None) -> Reconstruction:
    """Model the 2.5D photogrammetry mesh that ``cameras`` would give of ``scene``.

    Parameters
    ----------
    scene : the true scene (mesh frame, metres); its labels are ignored
    cameras : the photos taken, e.g. :func:`nbvplan.sim.forest.initial_nadir_cameras`; at least
        ``config.min_views`` of them
    config : sampling and gridding; None means ``ReconstructionConfig()``

    Returns
    -------
    :class:`Reconstruction`; see the module docstring for the model.

    Raises
    ------
    InputError
        Wrong argument types, fewer cameras than ``min_views``, or nothing reconstructed (no
        3D cell seen by ``min_views`` cameras).
    """
    config = ReconstructionConfig() if config is None else config
    if not isinstance(config, ReconstructionConfig):
        raise InputError("", "config", "must be a ReconstructionConfig")
    if not isinstance(scene, Scene):
        raise InputError("", "scene", "must be a Scene")
    cameras = list(cameras)
    for i, camera in enumerate(cameras):
        if not isinstance(camera, Camera):
            raise InputError("", f"cameras[{i}]", "must be a Camera")
    if len(cameras) < config.min_views:
        raise InputError("", "cameras", f"{len(cameras)} cameras cannot satisfy "
                         f"min_views={config.min_views}")

    with single_threaded_blas():
        points, camera_ids, n_rays = _first_hits(scene, cameras, config.pixel_stride)
    if len(points) == 0:
        raise InputError("", "cameras", "no camera ray hits the scene")
    cell = config.cell_m
    voxels = np.floor(points / cell).astype(np.int64)
    keep = _multi_view(voxels, camera_ids, len(cameras), config.min_views)
    if not keep.any():
        raise InputError("", "cameras", f"no {cell:g} m cell is seen by {config.min_views} "
                         "cameras: nothing to reconstruct")

    # The surface grid spans every observed xy cell; cell (j, i) has its centre at
    # ((low_x + i + 0.5) * cell, (low_y + j + 0.5) * cell).
    low = voxels[:, :2].min(axis=0)
    nx, ny = (voxels[:, :2].max(axis=0) - low + 1).tolist()
    if nx * ny > MAX_GRID_CELLS:
        raise InputError("", "cell_m", f"{cell:g} m cells over the observed area make a "
                         f"{nx} x {ny} grid, more than {MAX_GRID_CELLS}")
    flat = (voxels[:, 1] - low[1]) * nx + (voxels[:, 0] - low[0])
    observed = np.zeros(nx * ny, dtype=bool)
    observed[flat] = True
    top = np.full(nx * ny, -np.inf)
    np.maximum.at(top, flat[keep], points[keep, 2])
    known = np.isfinite(top)
    heights = fill_holes(np.where(known, top, 0.0).reshape(ny, nx), known.reshape(ny, nx))
    survey = enclosed(observed.reshape(ny, nx))
    heights = np.where(survey, heights, np.nan)
    filled = survey & ~known.reshape(ny, nx)

    origin = (float((low[0] + 0.5) * cell), float((low[1] + 0.5) * cell))
    vertices, faces = heightfield_mesh(origin, cell, heights)
    return Reconstruction(vertices_m=vertices, faces=faces, origin_m=origin, cell_m=cell,
                          heights_m=heights, filled=filled, n_rays=n_rays,
                          n_points=int(keep.sum()))


DEFAULT_GAP_WINDOW_M = 2.5
"""Side of the square over which :func:`nadir_gap_fraction` pools its rays, metres: a crown's
scale, wide enough that the rays of the 36-camera grid through it number in the hundreds."""


def nadir_gap_fraction(scene: Scene, cameras: Sequence[Camera], ground: GroundModel,
                       window_m: float = DEFAULT_GAP_WINDOW_M,
                       pixel_stride: int = DEFAULT_PIXEL_STRIDE,
                       ground_band_m: float = 0.5) -> np.ndarray:
    """(ny, nx) float64 on ``ground``'s grid: the share of the photos' rays aimed at each
    ground cell that reached the ground; NaN where no ray was aimed.

    What a canopy-cover survey reads from the first flight (the gap fraction): every
    ``pixel_stride``-th pixel's first hit (the depth its photo's dense matching gives it) either
    lies within ``ground_band_m`` of the ground model (the ray reached the ground) or above it
    (foliage stopped it); the ray is counted at the cell where it meets the ground (continued
    through the foliage to the ground height beneath its hit), pooled over the
    ``window_m`` square about each cell.

    Parameters
    ----------
    scene : the true scene the photos were taken of; cameras : the photos (looking down)
    ground : the ground model estimated from the reconstruction (mesh frame)
    window_m : in [cell, 100]; pixel_stride : in [1, 1000]; ground_band_m : in [0, 10]
    """
    window = check_number("window_m", window_m, ground.cell_m, 100.0)
    band = check_number("ground_band_m", ground_band_m, 0.0, 10.0)
    stride = check_integer("pixel_stride", pixel_stride, 1, 1000)
    with single_threaded_blas():
        points, camera_ids, _ = _first_hits(scene, list(cameras), stride)
    centres = np.array([c.center_w for c in cameras])[camera_ids]
    under = ground.height_at(points[:, :2])
    known = np.isfinite(under)
    points, centres, under = points[known], centres[known], under[known]
    reached = points[:, 2] - under <= band
    direction = points - centres
    with np.errstate(divide="ignore", invalid="ignore"):
        run = np.where(direction[:, 2] < 0, (under - points[:, 2]) / direction[:, 2], 0.0)
    aimed = points[:, :2] + run[:, None] * direction[:, :2]
    ny, nx = ground.shape
    i = np.rint((aimed[:, 0] - ground.origin_m[0]) / ground.cell_m).astype(np.int64)
    j = np.rint((aimed[:, 1] - ground.origin_m[1]) / ground.cell_m).astype(np.int64)
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    flat = j[inside] * nx + i[inside]
    total = np.bincount(flat, minlength=nx * ny).reshape(ny, nx).astype(np.float64)
    hits = np.bincount(flat, weights=reached[inside], minlength=nx * ny).reshape(ny, nx)
    radius = int(round(window / ground.cell_m / 2))
    total, hits = _box_sum(total, radius), _box_sum(hits, radius)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, hits / total, np.nan)


def _box_sum(grid: np.ndarray, radius: int) -> np.ndarray:
    """(ny, nx): the sum over the (2 radius + 1)^2 square about each cell (zero beyond)."""
    padded = np.pad(grid, radius + 1)
    summed = padded.cumsum(axis=0).cumsum(axis=1)
    size = 2 * radius + 1
    ny, nx = grid.shape
    a = summed[size:size + ny, size:size + nx]
    b = summed[:ny, size:size + nx]
    c = summed[size:size + ny, :nx]
    d = summed[:ny, :nx]
    return a - b - c + d


def strided_pixels(width_px: int, height_px: int, stride: int) -> np.ndarray:
    """(M, 2) float64 centres (u + 0.5, v + 0.5) of every ``stride``-th pixel, row-major,
    starting ``stride // 2`` pixels in so that the samples sit centred in the image."""
    us = np.arange(stride // 2, width_px, stride) + 0.5
    vs = np.arange(stride // 2, height_px, stride) + 0.5
    gu, gv = np.meshgrid(us, vs)
    return np.column_stack([gu.ravel(), gv.ravel()])


def _first_hits(scene: Scene, cameras: list[Camera], stride: int
                ) -> tuple[np.ndarray, np.ndarray, int]:
    """First hits of every camera's strided rays.

    Returns (P, 3) float64 points in the mesh frame, (P,) int64 the camera index of each, and
    the number of rays cast.
    """
    points, ids, n_rays = [], [], 0
    pixels_for: dict[tuple[int, int], np.ndarray] = {}
    for c, camera in enumerate(cameras):
        k = camera.intrinsics
        size = (k.width_px, k.height_px)
        if size not in pixels_for:
            pixels_for[size] = strided_pixels(k.width_px, k.height_px, stride)
        directions = camera.pixel_rays_w(pixels_for[size])
        face, distance = scene.cast_rays(camera.center_w, directions)
        n_rays += len(directions)
        hit = face >= 0
        points.append(camera.center_w + distance[hit, None] * directions[hit])
        ids.append(np.full(int(hit.sum()), c, dtype=np.int64))
    return np.concatenate(points), np.concatenate(ids), n_rays


def _multi_view(voxels: np.ndarray, camera_ids: np.ndarray, n_cameras: int,
                min_views: int) -> np.ndarray:
    """(P,) bool: points whose 3D cell holds first hits of at least ``min_views`` cameras."""
    if min_views <= 1:
        return np.ones(len(voxels), dtype=bool)
    low = voxels.min(axis=0)
    span = voxels.max(axis=0) - low + 1
    if float(np.prod(span.astype(np.float64))) * n_cameras >= 2.0 ** 62:
        raise InputError("", "cell_m", "the cells over the observed volume are too many to "
                         "index; use larger cells")
    cell_id = np.ravel_multi_index((voxels - low).T, tuple(span.tolist()))
    # Each (cell, camera) pair once, then the number of cameras per cell.
    pairs = np.unique(cell_id * n_cameras + camera_ids)
    cells, counts = np.unique(pairs // n_cameras, return_counts=True)
    return np.isin(cell_id, cells[counts >= min_views])
