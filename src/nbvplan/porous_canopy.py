"""A 2.5D canopy that transmits light: the crowns of a reconstruction read as a turbid medium.

The planner's canopy slab (:class:`~nbvplan.planning_scene.CanopyModel`) is opaque: a ray that
enters it is stopped. Real crowns are porous: part of a ray's chance of reaching the ground
survives every metre of foliage it crosses. This module models the reconstructed canopy the way
canopy optics does (Beer-Lambert, the turbid-medium model behind gap-fraction LAI estimates:
Nilson 1971, *Agricultural Meteorology* 8, 25-38): the canopy fills, in each cell of the ground
model's grid, the volume from its underside (the slab's: the ground plus
``crown_base_fraction`` of the canopy's height) up to its top surface, with an extinction
coefficient k (1 / metres) per cell, and a segment that crosses a length L_c of the volume in
cell c keeps the transmission

    T = exp(-sum_c k_c L_c).

k is one number (:data:`DEFAULT_EXTINCTION_PER_M`: T = exp(-L / 0.5 m), the issue's
measurement on another generator), or per cell from the first flight's own photos
(:func:`extinction_from_gap_fraction`: the share of nadir rays that reached the ground through
each cell's crowns, as a canopy-cover survey reads it).

Frames: the mesh frame, metres, z up (docs/architecture.md). Pure core: arrays in, arrays out;
the marching kernel is :func:`nbvplan.kernels.canopy_optical_depth`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nbvplan.checks import check_number
from nbvplan.errors import InputError
from nbvplan.ground import GroundModel
from nbvplan.planning_scene import CanopyModel, canopy_volume_m
from nbvplan.scene import Scene

DEFAULT_EXTINCTION_PER_M = 2.0
"""k of a canopy read with one coefficient: T = exp(-L / 0.5 m) along the path L inside it
(the issue's measurement: a greedy on a 2.5D model with this canopy revealed as many people as
one on the true forest)."""
MIN_GAP_FRACTION = 0.01
"""The least gap fraction :func:`extinction_from_gap_fraction` reads: a cell where no nadir ray
reached the ground is taken as 1 % open (k finite: a longer path still costs more)."""
DEFAULT_STEP_M = 0.25
"""Marching step along a segment, metres: half the default ground cell (0.5 m)."""
_GROUND_TOLERANCE_M = 0.3
"""A marching sample this far below the ground model is inside the ground (blocked); less is
the model's own bilinear error on rough ground."""
_END_SKIP_M = 1.0
"""The last metre before the target is never tested against the ground: the target lies on
it."""


@dataclass(frozen=True, eq=False)
class PorousCanopy:
    """The canopy volume and its extinction on the ground model's grid.

    Every grid is (ny, nx) float64, row j along +y, column i along +x, sample (j, i) at
    ``origin_m + (i, j) * cell_m`` (the :class:`~nbvplan.ground.GroundModel`'s grid); a point
    belongs to its nearest sample.
    """

    origin_m: tuple[float, float]
    cell_m: float
    ground_m: np.ndarray
    """Ground heights, metres; NaN unknown (no ground there to block a segment)."""
    base_m: np.ndarray
    """The canopy's underside, metres; NaN where there is no canopy."""
    top_m: np.ndarray
    """The canopy's top surface, metres; NaN where there is no canopy."""
    extinction_per_m: np.ndarray
    """k inside the volume, 1 / metres, >= 0."""

    def __post_init__(self) -> None:
        shapes = {a.shape for a in (self.ground_m, self.base_m, self.top_m,
                                    self.extinction_per_m)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 2:
            raise InputError("", "extinction_per_m", f"grids of different shapes: {shapes}")
        if not (np.nan_to_num(self.extinction_per_m) >= 0).all():
            raise InputError("", "extinction_per_m", "must be >= 0")
        for grid in (self.ground_m, self.base_m, self.top_m, self.extinction_per_m):
            grid.setflags(write=False)

    def thickness_m(self) -> np.ndarray:
        """(ny, nx) float64: the volume's height in each cell, metres (0 where none)."""
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(np.maximum(self.top_m - self.base_m, 0.0))

    def optical_depth(self, origins_m: np.ndarray, targets_m: np.ndarray,
                      step_m: float = DEFAULT_STEP_M) -> np.ndarray:
        """(N,) float64 sum of k L along each segment (inf where the ground blocks it).

        Parameters
        ----------
        origins_m, targets_m : (N, 3) or (3,) float64 segment ends, metres, mesh frame
            (broadcast against each other)
        step_m : marching step, metres, in (0, 10]
        """
        from nbvplan.kernels import canopy_optical_depth

        step = check_number("step_m", step_m, 0.0, 10.0, low_open=True)
        origins, targets = np.broadcast_arrays(np.asarray(origins_m, dtype=np.float64),
                                               np.asarray(targets_m, dtype=np.float64))
        if origins.shape[-1] != 3:
            raise InputError("", "origins_m", f"expected shape (N, 3), got {origins.shape}")
        origins = np.ascontiguousarray(origins.reshape(-1, 3))
        targets = np.ascontiguousarray(targets.reshape(-1, 3))
        if not (np.isfinite(origins).all() and np.isfinite(targets).all()):
            raise InputError("", "origins_m", "contains NaN or infinite coordinates")
        return canopy_optical_depth(origins, targets, float(self.origin_m[0]),
                                    float(self.origin_m[1]), float(self.cell_m), self.base_m,
                                    self.top_m, self.extinction_per_m, self.ground_m, step,
                                    _GROUND_TOLERANCE_M, _END_SKIP_M)

    def transmission(self, origins_m: np.ndarray, targets_m: np.ndarray,
                     step_m: float = DEFAULT_STEP_M) -> np.ndarray:
        """(N,) float64 in [0, 1]: exp(-optical depth) of each segment (Beer-Lambert)."""
        return np.exp(-self.optical_depth(origins_m, targets_m, step_m))


def porous_canopy(scene: Scene, ground: GroundModel, canopy: CanopyModel | None = None,
                  extinction_per_m: float | np.ndarray = DEFAULT_EXTINCTION_PER_M
                  ) -> PorousCanopy:
    """The porous canopy of a 2.5D mesh over its ground model.

    Parameters
    ----------
    scene : the mesh as read (a reconstruction), mesh frame
    ground : its ground model; the canopy's grid is the model's
    canopy : where the volume lies: from the ground plus ``crown_base_fraction`` of the
        canopy's height up to its top, where it stands ``min_canopy_m`` or more above the
        ground (the slab's volume); None: ``CanopyModel()``
    extinction_per_m : k, 1 / metres: one number, or an (ny, nx) grid (e.g.
        :func:`extinction_from_gap_fraction`)
    """
    base, top = canopy_volume_m(scene, ground, CanopyModel() if canopy is None else canopy)
    if np.ndim(extinction_per_m) == 0:
        k = np.full(ground.shape, check_number("extinction_per_m", float(extinction_per_m),
                                               0.0, 1e3))
    else:
        k = np.asarray(extinction_per_m, dtype=np.float64)
        if k.shape != ground.shape:
            raise InputError("", "extinction_per_m", f"grid of shape {k.shape}, the ground "
                             f"model's is {ground.shape}")
    return PorousCanopy(ground.origin_m, ground.cell_m, ground.heights_m, base, top, k)


def extinction_from_gap_fraction(gap_fraction: np.ndarray, thickness_m: np.ndarray,
                                 default_per_m: float = DEFAULT_EXTINCTION_PER_M
                                 ) -> np.ndarray:
    """(ny, nx) float64 k per cell from the nadir gap fraction: P = exp(-k h) inverted.

    Parameters
    ----------
    gap_fraction : (ny, nx) float64 in [0, 1], NaN unknown: the share of near-vertical rays
        through the cell's canopy that reached the ground (read below
        :data:`MIN_GAP_FRACTION` as that)
    thickness_m : (ny, nx) float64 the canopy volume's height h there, metres
        (:meth:`PorousCanopy.thickness_m`)
    default_per_m : k where the fraction is unknown or there is no canopy

    Only the vertical paths are measured: an oblique path through the same cell is assumed to
    meet foliage at the same density (the turbid medium's isotropy).
    """
    gap = np.asarray(gap_fraction, dtype=np.float64)
    thickness = np.asarray(thickness_m, dtype=np.float64)
    if gap.shape != thickness.shape:
        raise InputError("", "gap_fraction", f"shape {gap.shape}, thickness {thickness.shape}")
    with np.errstate(invalid="ignore", divide="ignore"):
        known = np.isfinite(gap) & (thickness > 0)
        k = -np.log(np.clip(gap, MIN_GAP_FRACTION, 1.0)) / thickness
    return np.where(known, k, default_per_m)


__all__ = ["DEFAULT_EXTINCTION_PER_M", "DEFAULT_STEP_M", "MIN_GAP_FRACTION", "PorousCanopy",
           "extinction_from_gap_fraction", "porous_canopy"]
