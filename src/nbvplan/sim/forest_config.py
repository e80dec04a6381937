"""The simulated forest's configuration: every knob of :func:`nbvplan.sim.forest.generate_forest`,
with the calibrated defaults (see :mod:`nbvplan.sim.forest` for the calibration) and their
ranges, checked on construction.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import StrEnum

from nbvplan.checks import (
    check_choice,
    check_integer,
    check_interval,
    check_number,
    check_numbers,
)
from nbvplan.errors import InputError

MAX_SLOPE_WAVELENGTHS = 4.0
"""The relief's shortest wavelength is at least this many times its height, so that high relief
makes hills rather than spikes: over seeds 0-5 of the default forest, slopes of at most 33-40
degrees at 10 m of relief and above, where a 25 m wavelength would make 70."""


class CrownShape(StrEnum):
    """The envelope inside which a crown's leaves are scattered."""

    ELLIPSOID = "ellipsoid"
    CONE = "cone"
    IRREGULAR = "irregular"


class Posture(StrEnum):
    """How a target person rests on the ground."""

    LYING = "lying"
    SITTING = "sitting"


@dataclass(frozen=True)
class ForestConfig:
    """Everything that shapes a random forest; defaults give the paper's 30 m x 30 m scene.

    Ranges are ``(low, high)`` tuples sampled uniformly. The defaults make about 42 000 faces
    and 44 000 vertices (ground 7 200 faces, trunks 1 300, leaf clusters the rest);
    :data:`BENCHMARK_CONFIG` makes about 200 000 faces with the same trees and opacity.
    """

    area_size_m: tuple[float, float] = (30.0, 30.0)
    """(width along x, depth along y) of the area of interest in metres; the area is
    ``[0, width] x [0, depth]``. Each side in [2, 1000]."""
    terrain_relief_m: float = 0.0
    """Largest height of the terrain above or below its mean, in metres (0 = flat); in
    [0, 100]. The relief is a sum of three low-frequency sinusoids with random directions and
    phases: gentle terrain at 1-2 m, hills at 10-50 m (at 30 m, seeds 0-5 of the default
    forest put 7-22 m of height between the highest and the lowest ground of its 30 m area,
    twice that over the planner's pose box with its margin)."""
    terrain_wavelength_m: float = 25.0
    """Shortest wavelength of the relief's sinusoids in metres (the others are up to twice as
    long); in [5, 1000]. With relief a and wavelength L the steepest slope is about 2 pi a / L;
    the wavelength used is at least ``MAX_SLOPE_WAVELENGTHS`` times the relief
    (:attr:`effective_wavelength_m`), so that high relief makes hills (slopes of 40 degrees
    at most), not spikes."""
    ground_spacing_m: float = 0.5
    """Spacing of the ground grid in metres, in (0, 10]; rounded so that cells tile the area."""
    trees_per_hectare: float = 650.0
    """Tree density; the number of trees is this times the area in hectares, rounded.
    In [0, 5000]."""
    min_trunk_spacing_m: float = 1.5
    """Smallest distance between two trunks in metres; in [0, 20]."""
    trunk_height_m: tuple[float, float] = (7.0, 12.0)
    """Trunk height above the ground in metres, clipped to 90 % of the way up its crown so that
    no trunk pokes out of the crown's top. Low end >= the crown base's high end, so every trunk
    reaches its crown."""
    trunk_radius_m: tuple[float, float] = (0.12, 0.25)
    """Trunk radius at the ground in metres (the top is 60 % of it); in (0, 2]."""
    trunk_sides: int = 8
    """Number of flat sides of a trunk's prism; in [3, 64]."""
    crown_shape_weights: tuple[float, float, float] = (0.4, 0.3, 0.3)
    """Relative frequency of ellipsoid, cone and irregular crowns; >= 0, not all 0."""
    crown_radius_m: tuple[float, float] = (2.5, 4.5)
    """Horizontal radius of a crown (its footprint's radius) in metres; in (0, 20]."""
    crown_height_m: tuple[float, float] = (3.0, 6.0)
    """Vertical extent of a crown in metres; in (0, 50]."""
    crown_base_height_m: tuple[float, float] = (2.5, 5.0)
    """Height of a crown's lowest point (its lowest leaf) above the ground at its trunk in
    metres; in [1.5, 50]. The open space under the crowns is what oblique views look through."""
    leaf_area_density_m2_per_m3: float = 3.0
    """Leaf area (one side) per cubic metre of crown volume; sets how opaque the crowns are.
    A ray crossing d metres of crown gets through with probability about exp(-G * LAD * d),
    G = the leaves' mean projected share (about 0.5 for random orientations, near 1 for flat
    leaves and vertical rays). In [0, 50]."""
    leaf_cluster_radius_m: float = 1.0
    """Radius of a leaf cluster in metres: a crumpled fan of triangles around a centre vertex
    they share, standing for a bunch of leaves. Smaller clusters at the same leaf area density
    mean more faces and the same opacity (but more, smaller gaps). In (0, 5]."""
    leaf_cluster_triangles: int = 6
    """Triangles per leaf cluster (the fan has one more vertex than triangles); in [3, 32]."""
    leaf_cluster_crumple: float = 0.25
    """Out-of-plane jitter of a cluster's rim vertices, as a fraction of its radius; in [0, 1]."""
    leaf_max_tilt_deg: float = 30.0
    """A cluster's plane normal lies within this angle of the vertical, uniform over that cap;
    90 = random orientation. Flat clusters (most broadleaf trees hold their leaves so) block
    near-vertical rays better per face and let near-horizontal rays through. In [0, 90]."""
    n_targets: int = 100
    """Number of targets placed under the crowns (exact); in [0, 10000]."""
    target_crown_fraction: float = 0.6
    """Targets stand within this fraction of their tree's crown radius from its trunk (uniform
    over that disc); near a crown's rim the canopy above is thin. In (0, 1]."""
    target_size_m: tuple[float, float, float] = (1.8, 0.5, 0.3)
    """(length, width, thickness) of a target person in metres, each in (0, 5]. A lying target
    is length x width x thickness; a sitting one has a footprint thickness + length / 2 long
    and width wide and stands 0.52 * length tall."""
    posture_weights: tuple[float, float] = (0.5, 0.5)
    """Relative frequency of lying and sitting targets; >= 0, not both 0."""
    target_clearance_m: float = 0.1
    """Smallest horizontal gap between a target and a trunk or another target, in [0, 5]."""

    def __post_init__(self) -> None:
        _check_pair(self, "area_size_m", 2, 2.0, 1000.0)
        _check_number(self, "terrain_relief_m", 0.0, 100.0)
        _check_number(self, "terrain_wavelength_m", 5.0, 1000.0)
        _check_number(self, "ground_spacing_m", 0.0, 10.0, low_open=True)
        _check_number(self, "trees_per_hectare", 0.0, 5000.0)
        _check_number(self, "min_trunk_spacing_m", 0.0, 20.0)
        _check_range(self, "trunk_height_m", 0.0, 100.0)
        _check_range(self, "trunk_radius_m", 0.0, 2.0)
        _check_integer(self, "trunk_sides", 3, 64)
        _check_weights(self, "crown_shape_weights", 3)
        _check_range(self, "crown_radius_m", 0.0, 20.0)
        _check_range(self, "crown_height_m", 0.0, 50.0)
        _check_range(self, "crown_base_height_m", 1.5, 50.0, low_open=False)
        if self.trunk_height_m[0] < self.crown_base_height_m[1]:
            raise InputError("", "trunk_height_m",
                             f"low end {self.trunk_height_m[0]:g} m must be >= the crown base's "
                             f"high end {self.crown_base_height_m[1]:g} m so that every trunk "
                             "reaches its crown")
        _check_number(self, "leaf_area_density_m2_per_m3", 0.0, 50.0)
        _check_number(self, "leaf_cluster_radius_m", 0.0, 5.0, low_open=True)
        _check_integer(self, "leaf_cluster_triangles", 3, 32)
        _check_number(self, "leaf_cluster_crumple", 0.0, 1.0)
        _check_number(self, "leaf_max_tilt_deg", 0.0, 90.0)
        _check_integer(self, "n_targets", 0, 10000)
        _check_number(self, "target_crown_fraction", 0.0, 1.0, low_open=True)
        _check_pair(self, "target_size_m", 3, 0.0, 5.0, low_open=True)
        _check_weights(self, "posture_weights", 2)
        _check_number(self, "target_clearance_m", 0.0, 5.0)
        if 2.0 * self.ground_spacing_m > min(self.area_size_m):
            raise InputError("", "ground_spacing_m",
                             f"{self.ground_spacing_m:g} m leaves fewer than 2 cells across the "
                             f"area {self.area_size_m}")

    @property
    def effective_wavelength_m(self) -> float:
        """The shortest wavelength the relief uses: ``terrain_wavelength_m``, or
        ``MAX_SLOPE_WAVELENGTHS`` times the relief where that is longer."""
        return max(self.terrain_wavelength_m, MAX_SLOPE_WAVELENGTHS * self.terrain_relief_m)

    @property
    def n_trees(self) -> int:
        """Number of trees: the density times the area in hectares, rounded."""
        return round(self.trees_per_hectare * self.area_size_m[0] * self.area_size_m[1] / 1e4)


# The config's checks set each checked field to its plain float (or int, tuple) value.


def _check_number(config, name: str, low: float, high: float, low_open: bool = False) -> None:
    object.__setattr__(config, name, check_number(name, getattr(config, name), low, high,
                                                  low_open=low_open))


def _check_integer(config, name: str, low: int, high: int) -> None:
    object.__setattr__(config, name, check_integer(name, getattr(config, name), low, high))


def _check_pair(config, name: str, count: int, low: float, high: float,
                low_open: bool = False) -> None:
    object.__setattr__(config, name, check_numbers(name, getattr(config, name), count, low,
                                                   high, low_open=low_open))


def _check_range(config, name: str, low: float, high: float, low_open: bool = True) -> None:
    """A (low, high) sampling range inside the allowed interval, with low <= high."""
    object.__setattr__(config, name, check_interval(name, getattr(config, name), low, high,
                                                    low_open=low_open))


def _check_weights(config, name: str, count: int) -> None:
    values = check_numbers(name, getattr(config, name), count, 0.0)
    if sum(values) <= 0:
        raise InputError("", name, f"must be {count} weights >= 0, not all 0, got {values}")
    object.__setattr__(config, name, values)


CROWN_KINDS = ("mixed", "broadleaf", "conifer")
"""Kinds of crowns :func:`forest_kind` makes: ``mixed`` (the calibrated default: ellipsoid,
cone and irregular crowns, flat leaf clusters), ``broadleaf`` (wide ellipsoid and irregular
crowns of flat leaves) and ``conifer`` (narrow, tall, dense cones of needle clusters tilted up
to 60 degrees)."""
CROWN_BASE_KINDS = ("default", "low", "high")
"""Heights of the crown bases :func:`forest_kind` makes: the default 2.5 to 5 m, ``low`` 1.5
to 3 m (little open space under the crowns), ``high`` 4 to 7 m."""


def forest_kind(config: ForestConfig | None = None, crowns: str = "mixed",
                crown_base: str = "default") -> ForestConfig:
    """``config`` (default: the calibrated forest) with the crowns and crown bases of a kind
    (:data:`CROWN_KINDS`, :data:`CROWN_BASE_KINDS`); every other field is kept."""
    config = ForestConfig() if config is None else config
    check_choice("crowns", crowns, CROWN_KINDS)
    check_choice("crown_base", crown_base, CROWN_BASE_KINDS)
    changes: dict = {}
    if crowns == "broadleaf":
        changes.update(crown_shape_weights=(0.6, 0.0, 0.4), crown_radius_m=(3.0, 5.0),
                       crown_height_m=(3.0, 6.0), leaf_max_tilt_deg=30.0)
    elif crowns == "conifer":
        # Needles are denser than leaves and less flat; at 6 m2/m3 the nadir grid sees about
        # 47 of 100 targets (seeds 1, 2), near the mixed forest's 34.
        changes.update(crown_shape_weights=(0.0, 1.0, 0.0), crown_radius_m=(2.0, 3.5),
                       crown_height_m=(5.0, 10.0), leaf_area_density_m2_per_m3=6.0,
                       leaf_max_tilt_deg=60.0)
    if crown_base == "low":
        changes.update(crown_base_height_m=(1.5, 3.0))
    elif crown_base == "high":
        changes.update(crown_base_height_m=(4.0, 7.0))
    return dataclasses.replace(config, **changes)


BENCHMARK_CONFIG = ForestConfig(ground_spacing_m=0.25, leaf_cluster_radius_m=0.45)
"""A forest of about 200 000 faces and 215 000 vertices with the default's trees and leaf area
(five times as many, smaller leaf clusters and a finer ground), for timing the planner on a
realistic mesh size. Its smaller clusters leave more, smaller gaps: the nadir grid sees more
targets there (about 60 of 100), so calibrated numbers come from the default configuration."""
