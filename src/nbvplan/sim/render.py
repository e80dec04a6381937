"""Ray-cast renderer (Embree through :meth:`Scene.cast_rays`) and the paper's target detection.

Pixel (u, v) is column u, row v; its ray goes through the pixel centre (u + 0.5, v + 0.5), from
the camera centre along :meth:`Camera.pixel_rays_w`. Images are (height, width) arrays, row 0 at
the top of the image.

Detection (paper, "Simulation Setup"): a target is seen by a camera when at least one pixel of
that camera's image, rendered with only that target present, shows it; other targets never hide
it. :func:`detect_targets` gets the same pixel counts as :func:`detect_targets_full_render` while
casting rays only inside each target's projected bounding box.

Resolution matters: a pixel counts when the ray through its centre hits the target, so at a
lower resolution a target glimpsed through a gap narrower than a pixel is missed more often and
pixel counts drop with the pixel area; at a higher one more tiny glimpses count. On default
forests the 36 nadir views see on average 34 targets at 640 x 480, 32 at 320 x 240 and 27 at
160 x 120. Compare detection numbers only at one image size.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nbvplan.camera import Camera
from nbvplan.errors import InputError
from nbvplan.scene import Scene
from nbvplan.sim.forest import Forest
from nbvplan.visibility import single_threaded_blas

SUN_DIRECTION_W = np.array([-0.35, -0.45, 0.82]) / np.linalg.norm([-0.35, -0.45, 0.82])
"""(3,) unit vector towards the sun, world frame: in the south-west, 55 degrees up."""

AMBIENT = 0.35
"""Share of a face's colour it keeps when it faces away from the sun."""

LABEL_RGB = np.array([
    [150, 150, 150],   # UNKNOWN: grey
    [125, 95, 60],     # GROUND: brown
    [70, 45, 25],      # TRUNK: dark brown
    [55, 125, 45],     # FOLIAGE: green
    [230, 25, 25],     # TARGET: red
], dtype=np.float64)
"""(5, 3) base colour per :class:`FaceLabel` value, RGB 0-255."""

SKY_RGB = np.array([175, 205, 235], dtype=np.uint8)
"""Colour of pixels whose ray hits nothing (light blue)."""

for _constant in (SUN_DIRECTION_W, LABEL_RGB, SKY_RGB):
    _constant.setflags(write=False)


@dataclass(frozen=True, eq=False)
class Render:
    """One rendered image, per pixel, as (height, width) arrays."""

    labels: np.ndarray
    """(H, W) uint8 :class:`FaceLabel` of the face seen; 0 where the ray hits nothing (sky),
    and also 0 (UNKNOWN) on unlabelled scenes: tell them apart by ``depth_m``."""
    target_ids: np.ndarray
    """(H, W) int32 target id of the face seen, -1 where no target (or no ids were given)."""
    depth_m: np.ndarray
    """(H, W) float32 distance in metres from the camera centre to the hit along the pixel's ray
    (range, not z-depth), inf where the ray hits nothing."""
    rgb: np.ndarray
    """(H, W, 3) uint8 colour image: label colour with Lambert shading, sky light blue."""
    face_index: np.ndarray
    """(H, W) int64 index of the face seen in the scene, -1 where the ray hits nothing."""


def pixel_rays(camera: Camera) -> np.ndarray:
    """Unit ray directions through every pixel centre.

    Returns
    -------
    (H * W, 3) float64, world frame, row-major: pixel (u, v) at index ``v * W + u``.
    """
    k = camera.intrinsics
    u, v = np.meshgrid(np.arange(k.width_px) + 0.5, np.arange(k.height_px) + 0.5)
    return camera.pixel_rays_w(np.column_stack([u.ravel(), v.ravel()]))


def render(scene: Scene, camera: Camera, face_target_id: np.ndarray | None = None) -> Render:
    """Ray-cast one image of a scene at the camera's own intrinsics.

    Parameters
    ----------
    scene : the mesh; its ``face_labels`` colour the image (grey where it has none)
    camera : pose and intrinsics; for another image size give it ``intrinsics.scaled(factor)``
    face_target_id : (F,) int, per face a target id or -1, optional

    Returns
    -------
    :class:`Render` of shape (height_px, width_px).
    """
    if not isinstance(scene, Scene):
        raise InputError("", "scene", "must be a Scene")
    if not isinstance(camera, Camera):
        raise InputError("", "camera", "must be a Camera")
    if face_target_id is not None:
        face_target_id = np.asarray(face_target_id)
        if face_target_id.shape != (scene.n_faces,):
            raise InputError("", "face_target_id",
                             f"expected shape ({scene.n_faces},), got {face_target_id.shape}")
    k = camera.intrinsics
    shape = (k.height_px, k.width_px)
    directions = pixel_rays(camera)
    face, distance = scene.cast_rays(camera.center_w, directions)
    hit = face >= 0
    hit_faces = face[hit]

    labels = np.zeros(face.shape, dtype=np.uint8)
    if scene.face_labels is not None:
        labels[hit] = scene.face_labels[hit_faces]
    target_ids = np.full(face.shape, -1, dtype=np.int32)
    if face_target_id is not None:
        target_ids[hit] = face_target_id[hit_faces]

    corners = scene.vertices_m[scene.faces[hit_faces]]                # (n, 3, 3)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    # Leaves are single triangles seen from either side: light both sides alike.
    lambert = np.abs(normals @ SUN_DIRECTION_W)
    shade = AMBIENT + (1.0 - AMBIENT) * lambert
    rgb = np.empty((face.size, 3), dtype=np.uint8)
    rgb[:] = SKY_RGB
    rgb[hit] = np.clip(np.rint(LABEL_RGB[labels[hit]] * shade[:, None]), 0, 255).astype(np.uint8)

    return Render(labels=labels.reshape(shape), target_ids=target_ids.reshape(shape),
                  depth_m=distance.astype(np.float32).reshape(shape),
                  rgb=rgb.reshape(*shape, 3), face_index=face.reshape(shape))


def detect_targets(forest: Forest, cameras: Sequence[Camera],
                   resolution_scale: float = 1.0, with_extents: bool = False
                   ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Pixels of each target each camera sees, every target rendered alone with the forest.

    Per camera, each target's axis-aligned bounding box is projected (its 8 corners) and clipped
    to the image; only the pixels inside cast rays: against the target's own small scene
    (:meth:`Forest.target_scenes`), then, where that hits, against the forest. A pixel shows the
    target when the target's hit is nearer than the forest's. A target wholly behind the camera
    is skipped; one whose box straddles the camera plane (the camera inside or beside it) gets
    the whole image. The counts equal :func:`detect_targets_full_render`'s.

    Cost: one ray per box pixel into a 36-face scene plus one per target-hit pixel into the
    forest; the 36 nadir + 20 oblique views of a default forest take about 2 s on one core.

    Parameters
    ----------
    forest : the forest and its targets
    cameras : the views; each renders at ``intrinsics.scaled(resolution_scale)``
    resolution_scale : > 0; 1 means each camera's own image size. Lower resolutions count fewer
        tiny glimpses (see the module docstring), so compare numbers at one scale only.
    with_extents : also return each target's longest extent in each view (see
        :func:`pixel_extent`)

    Returns
    -------
    (n_cameras, n_targets) int64: target pixels per camera; ``> 0`` means seen. With
    ``with_extents``, also (n_cameras, n_targets) float64: the longest extent in pixels of the
    part of each target that each camera sees (0 where it sees none).
    """
    cameras = _scaled_cameras(forest, cameras, resolution_scale)
    n_targets = len(forest.targets)
    counts = np.zeros((len(cameras), n_targets), dtype=np.int64)
    extents = np.zeros((len(cameras), n_targets))
    if n_targets == 0:
        return (counts, extents) if with_extents else counts
    target_scenes = forest.target_scenes()
    bounds = np.stack([t.bounds_m for t in forest.targets])                # (T, 2, 3)
    corner_pick = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    box_corners = bounds[:, corner_pick, [0, 1, 2]]                       # (T, 8, 3)
    rays = _RayCache()
    with single_threaded_blas():
        for c, camera in enumerate(cameras):
            boxes = _pixel_boxes(camera, box_corners)
            visible = np.flatnonzero((boxes[:, 1] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 2]))
            if len(visible) == 0:
                continue
            k = camera.intrinsics
            directions = rays.get(camera)
            # Targets first (tiny scenes, cheap): the forest is only asked about pixels where a
            # target is hit at all, about a quarter of the boxes' pixels.
            hits = []
            needed = np.zeros(k.height_px * k.width_px, dtype=bool)
            for t in visible:
                pixels = _box_pixels(boxes[t], k.width_px)
                target_depth = target_scenes[t].cast_rays(camera.center_w, directions[pixels])[1]
                hit = np.isfinite(target_depth)
                if hit.any():
                    hits.append((t, pixels[hit], target_depth[hit]))
                    needed[pixels[hit]] = True
            if not hits:
                continue
            needed = np.flatnonzero(needed)
            forest_depth = np.full(len(directions), np.inf)
            forest_depth[needed] = forest.scene.cast_rays(camera.center_w, directions[needed])[1]
            for t, pixels, target_depth in hits:
                shown = target_depth < forest_depth[pixels]
                counts[c, t] = int(np.count_nonzero(shown))
                if with_extents and counts[c, t]:
                    extents[c, t] = pixel_extent(pixels[shown], k.width_px)
    return (counts, extents) if with_extents else counts


EXTENT_DIRECTIONS = 32
"""Directions over a half turn along which :func:`pixel_extent` measures (5.6 degrees apart:
the measured extent is within 0.4 % of the true one along any direction)."""


def pixel_extent(pixels: np.ndarray, width_px: int) -> float:
    """The longest extent in pixels of a set of pixels: the largest spread of their centres along
    any direction (the blob's Feret diameter, measured along :data:`EXTENT_DIRECTIONS`), plus
    one pixel for the pixels' own width. A single pixel is 1; a person lying straight below a
    camera spans its length in pixels, which is what detection criteria count (Johnson: about
    4 pixels along the longest extent to detect, 15 to recognise, 25 to identify).

    Parameters
    ----------
    pixels : (P,) int flat row-major pixel indices, P >= 1
    width_px : the image's width
    """
    rows, cols = np.divmod(np.asarray(pixels, dtype=np.int64), width_px)
    points = np.column_stack([cols, rows]).astype(np.float64)
    angles = np.linspace(0.0, np.pi, EXTENT_DIRECTIONS, endpoint=False)
    along = points @ np.stack([np.cos(angles), np.sin(angles)])
    return float((along.max(axis=0) - along.min(axis=0)).max() + 1.0)


def detect_targets_full_render(forest: Forest, cameras: Sequence[Camera],
                               resolution_scale: float = 1.0) -> np.ndarray:
    """Reference for :func:`detect_targets`: render the whole image once per camera and target
    with only that target added to the forest, and count the pixels that show it. Slow (builds
    one combined scene per target); for tests.

    Returns
    -------
    (n_cameras, n_targets) int64 target pixels per camera.
    """
    cameras = _scaled_cameras(forest, cameras, resolution_scale)
    counts = np.zeros((len(cameras), len(forest.targets)), dtype=np.int64)
    with single_threaded_blas():
        for t in range(len(forest.targets)):
            scene, face_target_id = forest.scene_with_target(t)
            for c, camera in enumerate(cameras):
                image = render(scene, camera, face_target_id)
                counts[c, t] = int(np.count_nonzero(image.target_ids == t))
    return counts


class _RayCache:
    """Pixel rays depend only on the intrinsics and the orientation: a nadir grid shares one set.

    Both detectors take their rays from :func:`pixel_rays`, so that they agree to the bit.
    """

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._directions: np.ndarray | None = None

    def get(self, camera: Camera) -> np.ndarray:
        key = (camera.intrinsics, camera.pitch_deg, camera.yaw_deg)
        if key != self._key:
            self._key, self._directions = key, pixel_rays(camera)
        return self._directions


def _scaled_cameras(forest: Forest, cameras: Sequence[Camera],
                    resolution_scale: float) -> list[Camera]:
    if not isinstance(forest, Forest):
        raise InputError("", "forest", "must be a Forest")
    if (isinstance(resolution_scale, bool)
            or not isinstance(resolution_scale, int | float | np.floating | np.integer)
            or not np.isfinite(resolution_scale) or resolution_scale <= 0):
        raise InputError("", "resolution_scale", f"must be a number > 0, got {resolution_scale!r}")
    cameras = list(cameras)
    for i, camera in enumerate(cameras):
        if not isinstance(camera, Camera):
            raise InputError("", f"cameras[{i}]", "must be a Camera")
    if resolution_scale == 1:
        return cameras
    return [Camera(c.position_m, c.pitch_deg, c.yaw_deg, c.intrinsics.scaled(resolution_scale),
                   c.name) for c in cameras]


def _pixel_boxes(camera: Camera, corners_w: np.ndarray) -> np.ndarray:
    """Pixel ranges that can show each box.

    Parameters
    ----------
    camera : the view
    corners_w : (T, 8, 3) float, metres, world frame: each box's corners

    Returns
    -------
    (T, 4) int64 ``(u0, u1, v0, v1)``, half-open column and row ranges clipped to the image;
    empty (u0 >= u1 or v0 >= v1) where the box cannot be seen.
    """
    k = camera.intrinsics
    n = len(corners_w)
    points_c = camera.to_camera_frame(corners_w.reshape(-1, 3)).reshape(n, 8, 3)
    depth = points_c[:, :, 2]
    # Every pixel ray has a positive z in the camera frame: a box with no corner in front can
    # never be hit, and a box with corners on both sides projects to an unbounded region.
    in_front = depth > 0
    all_front = in_front.all(axis=1)
    straddles = in_front.any(axis=1) & ~all_front
    boxes = np.zeros((n, 4), dtype=np.int64)
    boxes[straddles] = (0, k.width_px, 0, k.height_px)
    if all_front.any():
        p = points_c[all_front]
        u = k.focal_px * p[:, :, 0] / p[:, :, 2] + k.cx_px
        v = k.focal_px * p[:, :, 1] / p[:, :, 2] + k.cy_px
        # A pixel counts when its centre (i + 0.5) falls in [min, max]; one pixel of margin
        # on each side absorbs rounding between this projection and the ray directions.
        limits = np.column_stack([
            np.floor(u.min(axis=1) - 0.5) - 1, np.floor(u.max(axis=1) - 0.5) + 2,
            np.floor(v.min(axis=1) - 0.5) - 1, np.floor(v.max(axis=1) - 0.5) + 2])
        upper = np.array([k.width_px, k.width_px, k.height_px, k.height_px])
        boxes[all_front] = np.clip(limits, 0, upper).astype(np.int64)
    return boxes


def _box_pixels(box: np.ndarray, width_px: int) -> np.ndarray:
    """Flat row-major pixel indices of a half-open (u0, u1, v0, v1) box."""
    u0, u1, v0, v1 = (int(b) for b in box)
    return (np.arange(v0, v1)[:, None] * width_px + np.arange(u0, u1)[None, :]).ravel()
