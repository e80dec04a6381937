"""The lost-person prior: where the missing person most likely is, as a weight per vertex.

A search manager's probability map ranks the ground by how likely the person is there; the
planner weights each vertex's term of J_v and of J_d (its log-det gain) by that vertex's prior
weight w_i, discounted by the views that already saw it (by default w_i (1 - p)^m_i, the
probability the person is there and still undetected; :class:`nbvplan.fitness.PriorDiscount`),
so the views look where the person most likely is and has not been looked for yet
(:class:`nbvplan.fitness.CoverageState` applies it, on every scoring path).

The prior is a map: a vertex takes the density at its horizontal position (x, y) in the mesh
frame, whatever its height (a crown vertex weighs what the ground under it weighs: the person
lies there). Two sources, both reduced to a density per vertex before planning:

- **distance rings about the initial planning point (IPP)**, as lost-person behaviour
  statistics give them (Koester, *Lost Person Behavior*, 2008, from the ISRID database: per
  subject category the distances from the IPP within which 25, 50, 75 and 95 % of subjects
  were found). :class:`RingPrior`: 25 % of the probability uniformly (per area) in the disc
  of radius r25 and in each of the annuli r25-r50 and r50-r75, 20 % in r75-r95, and the last
  5 % uniformly in the outer ring r95-2 r95 (:data:`TAIL_FACTOR`); nothing beyond.
- **a probability raster** (a GIS layer from a SAR tool): the adapter (:mod:`nbvplan.io.prior`)
  maps each vertex into the raster and takes its cell's value (:func:`raster_cells`).

:func:`vertex_weights` turns the densities of the region's vertices into weights with mean 1
over the region, so J_v and J_d keep the magnitudes they have without a prior (a uniform prior
gives every weight 1, and with the ``alpha`` discount the very same plan).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nbvplan.checks import check_numbers
from nbvplan.errors import InputError

RING_SHARES = (0.25, 0.25, 0.25, 0.20, 0.05)
"""Probability in the disc to r25, the annuli r25-r50, r50-r75, r75-r95, and the outer ring."""
TAIL_FACTOR = 2.0
"""The outer ring, which holds the 5 % found beyond r95, reaches out to this times r95."""


@dataclass(frozen=True)
class RingPrior:
    """Distance rings about an initial planning point, in the mesh frame."""

    centre_m: tuple[float, float]
    """(x, y) of the IPP in the mesh frame, metres."""
    radii_m: tuple[float, float, float, float]
    """(r25, r50, r75, r95): horizontal distances from the IPP within which 25, 50, 75 and 95 %
    of subjects are found, metres, increasing and > 0."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre_m", check_numbers("centre_m", self.centre_m, 2))
        object.__setattr__(self, "radii_m", check_rings(self.radii_m))

    @property
    def edges_m(self) -> np.ndarray:
        """(6,) ring edges 0, r25, r50, r75, r95, TAIL_FACTOR * r95, metres."""
        return np.array([0.0, *self.radii_m, TAIL_FACTOR * self.radii_m[3]])

    @property
    def ring_densities(self) -> np.ndarray:
        """(5,) probability per square metre within each ring."""
        edges = self.edges_m
        return np.array(RING_SHARES) / (math.pi * (edges[1:] ** 2 - edges[:-1] ** 2))

    def density(self, points_m: np.ndarray) -> np.ndarray:
        """(N,) float64 probability per square metre at the (x, y) of (N, >=2) mesh-frame
        points, 0 beyond the outer ring."""
        points = np.asarray(points_m, dtype=np.float64)
        distance = np.hypot(points[:, 0] - self.centre_m[0], points[:, 1] - self.centre_m[1])
        ring = np.searchsorted(self.edges_m[1:], distance, side="right")
        values = np.append(self.ring_densities, 0.0)
        return values[ring]


def check_rings(radii_m: object, field: str = "prior_rings_m", source: str = ""
                ) -> tuple[float, float, float, float]:
    """(r25, r50, r75, r95) as floats: four finite radii, > 0 and strictly increasing."""
    radii = check_numbers(field, radii_m, 4, 0.0, 1e7, source=source)
    if radii[0] <= 0 or any(b <= a for a, b in zip(radii, radii[1:], strict=False)):
        raise InputError(source, field, "needs four distances R25,R50,R75,R95 in metres, > 0 "
                         f"and increasing, got {','.join(f'{r:g}' for r in radii)}")
    return radii


def raster_cells(values: np.ndarray, columns: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(N,) the values of the raster cells that (N,) fractional pixel positions fall in.

    Parameters
    ----------
    values : (H, W) float64 cell values (nodata already 0)
    columns, rows : (N,) float64 pixel coordinates, GDAL's convention: cell (r, c) covers
        [c, c + 1) x [r, r + 1); positions outside the raster take 0

    Nearest cell, not interpolated: a probability map's cell holds the probability of the
    person being in that cell, so every point of the cell has it.
    """
    values = np.asarray(values, dtype=np.float64)
    height, width = values.shape
    column = np.floor(np.asarray(columns, dtype=np.float64))
    row = np.floor(np.asarray(rows, dtype=np.float64))
    inside = (column >= 0) & (column < width) & (row >= 0) & (row < height)
    out = np.zeros(len(column))
    out[inside] = values[row[inside].astype(np.int64), column[inside].astype(np.int64)]
    return out


def vertex_weights(density: np.ndarray, source: str = "") -> np.ndarray:
    """(K,) float64 prior weights of the region's K vertices: ``density`` scaled to mean 1.

    Raises InputError (``source``, ``prior``) where a density is negative or not finite, or
    where every vertex of the region has density 0 (the prior does not overlap the region).
    """
    density = np.asarray(density, dtype=np.float64)
    if density.ndim != 1 or len(density) == 0:
        raise InputError(source, "prior", "needs one density per vertex of the region")
    if not np.isfinite(density).all() or (density < 0).any():
        raise InputError(source, "prior", "densities must be finite and >= 0")
    total = float(density.sum())
    if total <= 0:
        raise InputError(source, "prior", "is 0 at every vertex of the region of interest: "
                         "the prior does not overlap the mesh")
    return density * (len(density) / total)


__all__ = ["RING_SHARES", "TAIL_FACTOR", "RingPrior", "check_rings", "raster_cells",
           "vertex_weights"]
