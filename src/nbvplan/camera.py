"""Pinhole camera on a roll-free gimbal: pose, projection, in-image test, projection Jacobian.

Frames (docs/architecture.md): the world is local ENU in metres (x east, y north, z up); the
camera frame is OpenCV's (x right, y down, z forward). A pose is a position, a gimbal pitch
(0 = horizon, -90 = nadir) and a compass yaw (degrees clockwise from north, +y); roll is fixed at 0.
Degrees live only in the public fields (``*_deg``); the maths below works in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from nbvplan.checks import check_integer, check_number
from nbvplan.errors import InputError

PITCH_LIMIT_DEG = 90.0
"""Gimbal pitch must lie in [-90, 90] degrees (straight down to straight up)."""

YAW_LIMIT_DEG = 360.0
"""Yaw is accepted in [-360, 360] degrees, the widest range drone firmware reports."""

MAX_IMAGE_SIDE_PX = 1_000_000
"""Largest accepted image width or height in pixels."""

MIN_HFOV_DEG = 1e-3
"""Smallest accepted horizontal field of view (a smaller one is a unit mistake)."""


@dataclass(frozen=True)
class Intrinsics:
    """Undistorted pinhole intrinsics."""

    width_px: int
    """Image width in pixels (> 0)."""
    height_px: int
    """Image height in pixels (> 0)."""
    focal_px: float
    """Focal length in pixels, the same along both axes (> 0)."""
    cx_px: float | None = None
    """Principal point x in pixels; None means the image centre."""
    cy_px: float | None = None
    """Principal point y in pixels; None means the image centre."""

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            object.__setattr__(self, name,
                               check_integer(name, getattr(self, name), 1, MAX_IMAGE_SIDE_PX))
        object.__setattr__(self, "focal_px",
                           check_number("focal_px", self.focal_px, 0.0, low_open=True))
        if self.cx_px is None:
            object.__setattr__(self, "cx_px", self.width_px / 2.0)
        if self.cy_px is None:
            object.__setattr__(self, "cy_px", self.height_px / 2.0)
        for name in ("cx_px", "cy_px"):
            object.__setattr__(self, name, check_number(name, getattr(self, name)))

    @classmethod
    def from_hfov(cls, width_px: int, height_px: int, hfov_deg: float) -> Intrinsics:
        """Intrinsics from a horizontal field of view in degrees, in (0, 180)."""
        check_number("hfov_deg", hfov_deg, MIN_HFOV_DEG, 180.0, high_open=True)
        check_integer("width_px", width_px, 1, MAX_IMAGE_SIDE_PX)
        focal_px = (width_px / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width_px=width_px, height_px=height_px, focal_px=focal_px)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view in degrees (for a centred principal point)."""
        return math.degrees(2.0 * math.atan(self.width_px / (2.0 * self.focal_px)))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees (for a centred principal point)."""
        return math.degrees(2.0 * math.atan(self.height_px / (2.0 * self.focal_px)))

    def scaled(self, factor: float) -> Intrinsics:
        """The same field of view at ``factor`` times the resolution (for renders)."""
        return Intrinsics(
            width_px=max(1, round(self.width_px * factor)),
            height_px=max(1, round(self.height_px * factor)),
            focal_px=self.focal_px * factor,
            cx_px=self.cx_px * factor,
            cy_px=self.cy_px * factor,
        )


def rotation_cam_from_world(pitch_rad: np.ndarray | float,
                            yaw_rad: np.ndarray | float) -> np.ndarray:
    """Rotation taking world (ENU) vectors into the OpenCV camera frame, roll = 0.

    Parameters
    ----------
    pitch_rad : (...,) float, radians; 0 = horizon, -pi/2 = nadir
    yaw_rad : (...,) float, radians; compass heading, clockwise from north (+y)

    Returns
    -------
    (..., 3, 3) float64; its rows are the camera's right, down and forward axes in the world.
    """
    pitch = np.asarray(pitch_rad, dtype=np.float64)
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sy, cy = np.sin(yaw), np.cos(yaw)
    zero = np.zeros_like(sp * sy)
    right = np.stack([cy + zero, -sy + zero, zero], axis=-1)
    down = np.stack([sp * sy, sp * cy, -cp + zero], axis=-1)  # forward x right
    forward = np.stack([cp * sy, cp * cy, sp + zero], axis=-1)
    return np.stack([right, down, forward], axis=-2)


@dataclass(frozen=True)
class Camera:
    """A camera pose plus its intrinsics; positions in metres in the mesh's frame."""

    position_m: tuple[float, float, float]
    """Camera centre (x, y, z) in metres, world frame."""
    pitch_deg: float
    """Gimbal pitch in degrees: 0 = horizon, -90 = straight down; in [-90, 90]."""
    yaw_deg: float
    """Compass heading in degrees clockwise from north (+y); in [-360, 360]."""
    intrinsics: Intrinsics
    """Pinhole intrinsics of the image this camera takes."""
    name: str = ""
    """A label for files and reports (a photo's file name, ``nbv_03``...)."""
    _rotation: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            position = tuple(float(c) for c in
                             np.asarray(self.position_m, dtype=np.float64).ravel())
        except (TypeError, ValueError):
            raise InputError("", "position_m", f"must be 3 numbers, got {self.position_m!r}"
                             ) from None
        if len(position) != 3:
            raise InputError("", "position_m", f"needs 3 coordinates, got {len(position)}")
        if not all(math.isfinite(c) for c in position):
            raise InputError("", "position_m", f"must be finite, got {position}")
        object.__setattr__(self, "position_m", position)
        for name, limit in (("pitch_deg", PITCH_LIMIT_DEG), ("yaw_deg", YAW_LIMIT_DEG)):
            object.__setattr__(self, name, check_number(name, getattr(self, name), -limit, limit))
        if not isinstance(self.intrinsics, Intrinsics):
            raise InputError("", "intrinsics", "must be an Intrinsics")
        rotation = rotation_cam_from_world(math.radians(self.pitch_deg), math.radians(self.yaw_deg))
        rotation.setflags(write=False)
        object.__setattr__(self, "_rotation", rotation)

    @property
    def center_w(self) -> np.ndarray:
        """(3,) float64, metres, world frame: the camera centre."""
        return np.array(self.position_m)

    @property
    def rotation_cam_from_world(self) -> np.ndarray:
        """(3, 3) float64: ``n_c = R @ (n_w - center_w)``."""
        return self._rotation

    @property
    def forward_w(self) -> np.ndarray:
        """(3,) float64: unit viewing direction in the world frame."""
        return self._rotation[2].copy()

    def with_pose(self, position_m, pitch_deg: float, yaw_deg: float,
                  name: str | None = None) -> Camera:
        """A camera with the same intrinsics at another pose."""
        return Camera(position_m, pitch_deg, yaw_deg, self.intrinsics,
                      self.name if name is None else name)

    def to_camera_frame(self, points_w: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N, 3) camera-frame points (metres, OpenCV axes)."""
        return (np.asarray(points_w, dtype=np.float64) - self.center_w) @ self._rotation.T

    def project(self, points_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points to pixels.

        Parameters
        ----------
        points_w : (N, 3) float, metres, world frame

        Returns
        -------
        pixels : (N, 2) float64, (u, v) in pixels; meaningless where depth <= 0
        depth_m : (N,) float64, z in the camera frame (metres along the viewing direction)
        """
        points_c = self.to_camera_frame(points_w)
        depth = points_c[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / depth
        k = self.intrinsics
        pixels = np.column_stack([k.focal_px * points_c[:, 0] * inv + k.cx_px,
                                  k.focal_px * points_c[:, 1] * inv + k.cy_px])
        return pixels, depth

    def in_image(self, points_w: np.ndarray, min_depth_m: float = 1e-3) -> np.ndarray:
        """(N,) bool: in front of the camera (depth > min_depth_m) and inside the image."""
        pixels, depth = self.project(points_w)
        return image_mask(pixels, depth, self.intrinsics, min_depth_m)

    def projection_jacobian(self, points_w: np.ndarray) -> np.ndarray:
        """d(u, v)/d(point_w): the paper's A_ki, (N, 2, 3) float64 in pixels per metre."""
        return projection_jacobian(self.to_camera_frame(points_w), self._rotation,
                                   self.intrinsics.focal_px)

    def footprint_m(self, points_w: np.ndarray, normals_w: np.ndarray) -> np.ndarray:
        """(N,) float64 ground sample distance in metres of world points with world-frame unit
        normals ((N, 3) each; see :func:`pixel_footprint_m`); the points must lie in front."""
        return pixel_footprint_m(self.to_camera_frame(points_w),
                                 np.asarray(normals_w, dtype=np.float64) @ self._rotation.T,
                                 self.intrinsics.focal_px)

    def pixel_rays_w(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) pixel coordinates -> (N, 3) unit ray directions in the world frame."""
        pixels = np.asarray(pixels, dtype=np.float64)
        k = self.intrinsics
        dirs_c = np.column_stack([(pixels[:, 0] - k.cx_px) / k.focal_px,
                                  (pixels[:, 1] - k.cy_px) / k.focal_px,
                                  np.ones(len(pixels))])
        dirs_w = dirs_c @ self._rotation  # R^T applied to row vectors
        return dirs_w / np.linalg.norm(dirs_w, axis=1, keepdims=True)


def image_mask(pixels: np.ndarray, depth_m: np.ndarray, intrinsics: Intrinsics,
               min_depth_m: float = 1e-3) -> np.ndarray:
    """(N,) bool: depth > min_depth_m and the pixel lies in [0, width) x [0, height)."""
    with np.errstate(invalid="ignore"):
        return ((depth_m > min_depth_m)
                & (pixels[:, 0] >= 0.0) & (pixels[:, 0] < intrinsics.width_px)
                & (pixels[:, 1] >= 0.0) & (pixels[:, 1] < intrinsics.height_px))


def projection_jacobian(points_c: np.ndarray, rotation_cam_from_world: np.ndarray,
                        focal_px: float) -> np.ndarray:
    """Jacobian of the pinhole projection with respect to the world point.

    ``A = (f / z') [[1, 0, -x'/z'], [0, 1, -y'/z']] R_cam_from_world``

    Parameters
    ----------
    points_c : (N, 3) float, camera-frame points (x', y', z'), z' > 0
    rotation_cam_from_world : (3, 3) float
    focal_px : float

    Returns
    -------
    (N, 2, 3) float64, pixels per metre.
    """
    inv_z = 1.0 / points_c[:, 2]
    a = points_c[:, 0] * inv_z
    b = points_c[:, 1] * inv_z
    scale = (focal_px * inv_z)[:, None]
    r0, r1, r2 = rotation_cam_from_world
    row_u = scale * (r0[None, :] - a[:, None] * r2[None, :])
    row_v = scale * (r1[None, :] - b[:, None] * r2[None, :])
    return np.stack([row_u, row_v], axis=1)


def pixel_footprint_m(points_c: np.ndarray, normals_c: np.ndarray,
                      focal_px: float) -> np.ndarray:
    """Ground sample distance: the length on the surface that one pixel covers along its most
    stretched direction, metres.

    Derivation. The projection's Jacobian is ``A = (f / z) B`` with
    ``B = [[1, 0, -a], [0, 1, -b]] R`` (a = x/z, b = y/z of the camera-frame point, see
    :func:`projection_jacobian`). A step t along the surface (t perpendicular to the unit
    normal n) moves the pixel by ``|A t|``, so one pixel spans ``1 / |A t|`` metres along t,
    and the footprint's longest side is ``1 / sigma``, sigma = the smallest singular value of A
    restricted to the surface's tangent plane: ``gsd = z / (f sqrt(lambda))`` with lambda the
    smaller eigenvalue of the 2 x 2 form ``B^T B`` on that plane. In camera axes (where
    ``B t = (t_x - a t_z, t_y - b t_z)``) ``B^T B`` has rank 2, its null vector the ray
    ``q = (a, b, 1)``, and its non-zero eigenvalues multiply to ``det(B B^T) = |q|^2``; on the
    plane normal to n its determinant is therefore ``D = |q|^2 (n . q / |q|)^2 = (n . q)^2``.
    With the form's entries p, s, r in an orthonormal tangent basis (t1, t2), the larger
    eigenvalue is ``(p + s + sqrt((p - s)^2 + 4 r^2)) / 2`` and lambda = D / that: no
    difference of near-equal numbers where the two eigenvalues meet (a surface parallel to
    the image plane), where the trace-and-determinant root would lose half the digits.

    Checks (tests/test_camera.py, against a singular value decomposition too): a surface
    parallel to the image plane (n = (0, 0, 1) in camera axes) anywhere in the image gives
    p = s = 1, r = 0, D = 1, gsd = z / f, the footprint of a nadir camera over flat ground, the
    same in the corner as in the centre; a plane tilted by theta on the optical axis gives
    ``z / (f cos theta)``. The simpler ``z / (f |n . r|)`` (r the unit ray) bounds it from
    above: equal on the optical axis, up to 1 / cos(phi) too large at phi off the axis
    (``h / (f cos phi)`` over flat ground). A grazing view (n . q = 0) gives ``inf``.

    Parameters
    ----------
    points_c : (N, 3) float, camera-frame points (OpenCV axes, metres), z > 0
    normals_c : (N, 3) float, unit surface normals in camera axes (either sign); a zero
        vector (an ill-defined normal, :meth:`nbvplan.scene.Scene.vertex_normals`) counts as
        a surface facing the camera: gsd = z / f

    Returns
    -------
    (N,) float64, metres per pixel. :func:`nbvplan.kernels._footprint` is the same
    arithmetic for one vertex.
    """
    points = np.asarray(points_c, dtype=np.float64)
    normals = np.asarray(normals_c, dtype=np.float64)
    z = points[:, 2]
    a, b = points[:, 0] / z, points[:, 1] / z
    nx, ny, nz = normals[:, 0], normals[:, 1], normals[:, 2]
    # t1 = n x (the axis least aligned with n), t2 = n x t1: an orthonormal tangent basis.
    least = np.argmin(np.abs(normals), axis=1)
    zero = np.zeros_like(nx)
    t1 = np.where((least == 0)[:, None], np.column_stack([zero, nz, -ny]),
                  np.where((least == 1)[:, None], np.column_stack([-nz, zero, nx]),
                           np.column_stack([ny, -nx, zero])))
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = t1 / np.sqrt(t1[:, 0] ** 2 + t1[:, 1] ** 2 + t1[:, 2] ** 2)[:, None]
        t2 = np.column_stack([ny * t1[:, 2] - nz * t1[:, 1], nz * t1[:, 0] - nx * t1[:, 2],
                              nx * t1[:, 1] - ny * t1[:, 0]])
        u1, v1 = t1[:, 0] - a * t1[:, 2], t1[:, 1] - b * t1[:, 2]
        u2, v2 = t2[:, 0] - a * t2[:, 2], t2[:, 1] - b * t2[:, 2]
        p, s, r = u1 * u1 + v1 * v1, u2 * u2 + v2 * v2, u1 * u2 + v1 * v2
        largest = 0.5 * (p + s + np.sqrt((p - s) ** 2 + 4.0 * r * r))
        det = (a * nx + b * ny + nz) ** 2
        gsd = z / (focal_px * np.sqrt(det / largest))
    ill_defined = (nx == 0.0) & (ny == 0.0) & (nz == 0.0)
    return np.where(ill_defined, z / focal_px, np.where(det > 0.0, gsd, np.inf))


ROLL_FREE_COS_PITCH = 1e-9
"""Below this cos(pitch) (within 6e-8 degrees of straight up or down) the heading and the roll
turn the image about the same axis, so the whole turn is reported as yaw and roll as 0."""

_ROTATION_TOLERANCE = 1e-6
"""Largest deviation of ``R @ R.T`` from the identity accepted as a rotation."""


def pose_angles_from_rotation(rotation_cam_from_world) -> tuple[float, float, float]:
    """Gimbal pitch, compass yaw and roll of a camera-from-world rotation, in degrees.

    The exact inverse of :func:`rotation_cam_from_world` when roll is 0. Roll is a turn of the
    camera about its optical axis (camera z) after pitch and yaw::

        R = [[cos r, sin r, 0], [-sin r, cos r, 0], [0, 0, 1]] @ rotation_cam_from_world(p, y)

    so a positive roll turns the image's right edge down (right wing down, as for an aircraft).

    Parameters
    ----------
    rotation_cam_from_world : (3, 3) float, a proper rotation (orthonormal to 1e-6, det +1) whose
        rows are the camera's right, down and forward axes in the world (ENU) frame

    Returns
    -------
    pitch_deg in [-90, 90] (0 = horizon, -90 = nadir), yaw_deg in (-180, 180] (clockwise from
    north), roll_deg in (-180, 180]. Looking straight down or up, heading and roll cannot be told
    apart: roll is then 0 and the image's turn is all in yaw (image-up = north for yaw 0).

    Raises
    ------
    InputError
        When the matrix is not a finite 3x3 proper rotation.
    """
    rotation = np.asarray(rotation_cam_from_world, dtype=np.float64)
    if rotation.shape != (3, 3) or not np.isfinite(rotation).all():
        raise InputError("", "rotation_cam_from_world",
                         f"must be a finite 3x3 matrix, got shape {rotation.shape}")
    if (np.abs(rotation @ rotation.T - np.eye(3)).max() > _ROTATION_TOLERANCE
            or np.linalg.det(rotation) < 0):
        raise InputError("", "rotation_cam_from_world",
                         "is not a rotation (orthonormal with determinant +1)")
    right, down, forward = rotation
    cos_pitch = math.hypot(forward[0], forward[1])
    pitch = math.atan2(forward[2], cos_pitch)
    if cos_pitch < ROLL_FREE_COS_PITCH:
        roll = 0.0
        level_right = right
    else:
        # Without roll the right axis is horizontal; roll tilts it by sin(roll) * cos(pitch)
        # downwards and the down axis's vertical part is -cos(roll) * cos(pitch).
        roll = math.atan2(-right[2], -down[2])
        level_right = math.cos(roll) * right - math.sin(roll) * down
    # A roll-free right axis is (cos yaw, -sin yaw, 0).
    yaw = math.atan2(-level_right[1], level_right[0])
    return math.degrees(pitch), _half_turn_deg(math.degrees(yaw)), _half_turn_deg(
        math.degrees(roll))


def _half_turn_deg(angle_deg: float) -> float:
    """An angle in degrees folded into (-180, 180]."""
    folded = math.remainder(angle_deg, 360.0)
    return 180.0 if folded == -180.0 else folded


def nearest_roll_free_pose(cam_from_world) -> tuple[float, float, float]:
    """The roll-free pose nearest to a camera-from-world rotation, for cameras our model cannot
    hold exactly (photogrammetry gives every camera some roll).

    "Nearest" is the smallest rotation angle between the two cameras. Dropping the roll of
    :func:`pose_angles_from_rotation` instead would keep the viewing direction but, near nadir,
    where heading and roll are hardly separable, turn the image by up to 180 degrees: a nadir
    photo tilted by 0.3 degrees comes out of photogrammetry with its yaw pointing wherever the
    tilt does and a roll that turns it back. The nearest pose keeps such a photo's image
    orientation and moves its viewing direction by less than the tilt. For a roll-free rotation
    it is the exact inverse of :func:`rotation_cam_from_world`.

    Parameters
    ----------
    cam_from_world : (3, 3) float, a proper rotation taking world (ENU) vectors into the OpenCV
        camera frame (rows: the camera's right, down and forward axes in the world)

    Returns
    -------
    pitch_deg in [-90, 90], yaw_deg in (-180, 180], and turn_deg: the angle in degrees between
    the given camera and the roll-free one (0 for a roll-free rotation).

    Raises
    ------
    InputError
        When the matrix is not a finite 3x3 proper rotation.
    """
    pose_angles_from_rotation(cam_from_world)  # validates the matrix
    rotation = np.asarray(cam_from_world, dtype=np.float64)
    right, down, forward = rotation

    # A roll-free camera with yaw y has right axis h = (cos y, -sin y, 0) and, with u = (sin y,
    # cos y, 0), down = sin(p) u - cos(p) z and forward = cos(p) u + sin(p) z. The agreement
    # trace(R0 R^T) is then h.right + a sin p + b cos p: best over p at sqrt(a^2 + b^2) (or at
    # |a| where b < 0, pitch at +-90 degrees), which leaves one angle, y, to search.
    def terms(yaw):
        sy, cy = np.sin(yaw), np.cos(yaw)
        a = sy * down[0] + cy * down[1] + forward[2]
        b = sy * forward[0] + cy * forward[1] - down[2]
        level = cy * right[0] - sy * right[1]
        return a, b, level

    def score(yaw):
        a, b, level = terms(yaw)
        return level + np.where(b >= 0, np.hypot(a, b), np.abs(a))

    def slope(yaw: float) -> float:
        a, b, _ = terms(yaw)
        sy, cy = math.sin(yaw), math.cos(yaw)
        da = cy * down[0] - sy * down[1]
        db = cy * forward[0] - sy * forward[1]
        d_level = -(sy * right[0] + cy * right[1])
        if b >= 0:
            norm = math.hypot(a, b)
            return d_level + ((a * da + b * db) / norm if norm > 0 else 0.0)
        return d_level + math.copysign(da, a)

    step = 2 * math.pi / 1440
    grid = np.arange(1440) * step - math.pi
    best = float(grid[int(np.argmax(score(grid)))])
    low, high = best - step, best + step
    if slope(low) > 0 > slope(high):
        # Bisection on the slope: its root is well conditioned where the score is flat.
        for _ in range(64):
            middle = 0.5 * (low + high)
            if slope(middle) > 0:
                low = middle
            else:
                high = middle
        best = 0.5 * (low + high)
    a, b, _ = terms(best)
    pitch = math.atan2(a, b) if b >= 0 else math.copysign(math.pi / 2, a)
    between = rotation_cam_from_world(pitch, best).T @ rotation
    # The angle of a rotation from both its trace and its skew part (acos alone is coarse
    # near 0).
    skew = np.array([between[2, 1] - between[1, 2], between[0, 2] - between[2, 0],
                     between[1, 0] - between[0, 1]])
    turn = math.degrees(math.atan2(0.5 * float(np.linalg.norm(skew)),
                                   0.5 * (float(np.trace(between)) - 1.0)))
    return math.degrees(pitch), _half_turn_deg(math.degrees(best)), turn
