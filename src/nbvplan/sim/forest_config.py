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

DEFAULT_SURROUND_M = 20.0
"""The forest goes on this far beyond the area by default, metres: the planner's pose box
(the area grown by :data:`nbvplan.pose_box.DEFAULT_AREA_MARGIN_M`, 15 m) lies over forest, and
so do the crowns of the trees just beyond it (radii up to 4.5 m)."""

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
    """Everything that shapes a random forest; the defaults give a 30 m x 30 m search area
    inside a forest that goes on (:attr:`surround_m`) with an understory under its crowns.

    :func:`island` gives the paper's world: the same area with nothing around it and a clean
    trunk space (no shrubs, dead branches, logs or ground roughness); its stand inside the area
    is the default's, tree for tree and target for target.

    Ranges are ``(low, high)`` tuples sampled uniformly. The island makes about 42 000 faces
    and 44 000 vertices (ground 7 200 faces, trunks 1 300, leaf clusters the rest); the
    default, with the surround and the understory, about 277 000 (see
    :mod:`nbvplan.sim.forest`). :data:`BENCHMARK_CONFIG` makes about 200 000 faces on the
    island with the same trees and opacity.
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
    surround_m: float = DEFAULT_SURROUND_M
    """How far the forest goes on beyond the area on every side, metres, in [0, 200]
    (rounded up to whole ground cells): trees at the same density and of the same kind,
    terrain and understory continue; targets stay inside the area. 0 = the paper's island.
    The surround is drawn from its own random stream, so the stand inside the area is the
    same at every value."""
    shrub_cover: float = 0.25
    """Share of the ground under shrubs and tree regeneration (their footprints, overlaps
    counted once), in [0, 0.95]. The shrubs are ellipsoids of leaf clusters, as see-through
    as the crowns are, with heights in :attr:`shrub_height_m` and footprint radii of
    0.4-1.2 m. The default, 25 %, lies in the middle of the 10-40 % shrub-layer cover that
    is common in temperate forests; see :data:`UNDERSTORY_KINDS` for the source."""
    shrub_height_m: tuple[float, float] = (0.2, 2.0)
    """Height of a shrub's top above the ground, metres; within [0.1, 5]."""
    dead_branches_per_m: float = 2.0
    """Dead lower branches per metre of bare trunk (from 1 m above the ground up to the
    crown base), in [0, 20]: thin spikes 0.4-1.5 m long, level or hanging down."""
    logs_per_hectare: float = 40.0
    """Fallen logs (2-8 m long, 0.1-0.25 m in radius) per hectare, in [0, 1000]."""
    ground_roughness_m: float = 0.1
    """Standard deviation of the ground's micro-relief (hummocks and hollows 2-6 m across)
    added to the terrain, metres, in [0, 1]."""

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
        _check_number(self, "surround_m", 0.0, 200.0)
        _check_number(self, "shrub_cover", 0.0, 0.95)
        _check_range(self, "shrub_height_m", 0.1, 5.0, low_open=False)
        _check_number(self, "dead_branches_per_m", 0.0, 20.0)
        _check_number(self, "logs_per_hectare", 0.0, 1000.0)
        _check_number(self, "ground_roughness_m", 0.0, 1.0)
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
        """Number of trees inside the area: the density times the area in hectares, rounded."""
        return round(self.trees_per_hectare * self.area_size_m[0] * self.area_size_m[1] / 1e4)

    @property
    def has_understory(self) -> bool:
        """Whether anything grows or lies under the crowns: shrubs, dead branches, logs, or a
        rough ground."""
        return any(getattr(self, name) > 0 for name in _UNDERSTORY_FIELDS)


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


UNDERSTORY_KINDS = ("none", "light", "default", "dense")
"""What grows and lies under the crowns, as :func:`understory_kind` sets it:

    kind      shrub cover  shrub height  dead branches  logs    ground roughness
    none      0            -             0              0       0      (the paper's world)
    light     10 %         0.2-1.2 m     1 per m        20/ha   0.05 m
    default   25 %         0.2-2 m       2 per m        40/ha   0.1 m
    dense     40 %         0.3-2 m       3 per m        80/ha   0.15 m

Shrub cover: the shrub and regeneration layer of temperate forests commonly covers 10-40 %
of the ground, less under closed canopies and more in gaps and open stands; light and dense
sit at the ends of that range and default in its middle. Sources: Landuyt et al. (2019), "The
functional role of temperate forest understorey vegetation in a changing world", Global
Change Biology 25(11):3625-3641 (a review of the temperate understorey: what it holds and how
much it varies), and Krebs, Reeves and Baggett (2019), "Predicting understory vegetation
structure in selected western forests of the United States using FIA inventory data", Forest
Ecology and Management 448:509-527 (shrub cover and height measured on over 6 700 inventory
plots). They describe the layer and its spread from stand to stand; the three percentages are
our choice within that spread, not a figure quoted from either. Logs: Germany's third national
forest inventory (Bundeswaldinventur 2012) reports about 20 m3 of dead wood per hectare; the
default's 40 logs per hectare (2-8 m long, 0.1-0.25 m in radius, 0.5 m3 each on average) hold
about as much. The dead branches' rate and the ground's roughness (a decimetre of hummocks and
hollows) are modelling choices, stated here rather than sourced."""

_UNDERSTORY_FIELDS = ("shrub_cover", "dead_branches_per_m", "logs_per_hectare",
                      "ground_roughness_m")

_UNDERSTORY_CHANGES = {
    "none": dict(shrub_cover=0.0, dead_branches_per_m=0.0, logs_per_hectare=0.0,
                 ground_roughness_m=0.0),
    "light": dict(shrub_cover=0.10, shrub_height_m=(0.2, 1.2), dead_branches_per_m=1.0,
                  logs_per_hectare=20.0, ground_roughness_m=0.05),
    "default": dict(shrub_cover=0.25, shrub_height_m=(0.2, 2.0), dead_branches_per_m=2.0,
                    logs_per_hectare=40.0, ground_roughness_m=0.1),
    "dense": dict(shrub_cover=0.40, shrub_height_m=(0.3, 2.0), dead_branches_per_m=3.0,
                  logs_per_hectare=80.0, ground_roughness_m=0.15),
}


ISLAND_FIELDS = {"surround_m": 0.0, **_UNDERSTORY_CHANGES["none"],
                 "shrub_height_m": ForestConfig.shrub_height_m}
"""The fields the surround and the understory added, at the island's values (the shrubs' height
at its default, which no shrub uses there): a configuration recorded before they existed
described a forest with these, and a record of an island need not hold them."""


def understory_kind(config: ForestConfig | None = None, kind: str = "default") -> ForestConfig:
    """``config`` (default: the default forest) with the understory of a kind
    (:data:`UNDERSTORY_KINDS`); every other field is kept. ``none`` keeps the shrubs' height
    range, which no shrub then uses."""
    config = ForestConfig() if config is None else config
    check_choice("understory", kind, UNDERSTORY_KINDS)
    return dataclasses.replace(config, **_UNDERSTORY_CHANGES[kind])


def island(config: ForestConfig | None = None) -> ForestConfig:
    """``config`` (default: the default forest) as the paper's world: no surround
    (``surround_m=0``) and no understory; its trees and targets are those of ``config``."""
    return understory_kind(dataclasses.replace(ForestConfig() if config is None else config,
                                               surround_m=0.0), "none")


BENCHMARK_CONFIG = island(ForestConfig(ground_spacing_m=0.25, leaf_cluster_radius_m=0.45))
"""An island forest of about 200 000 faces and 215 000 vertices with the default's trees and
leaf area (five times as many, smaller leaf clusters and a finer ground), for timing the
planner on a mesh size docs/performance.md's timings were measured at. Its smaller clusters leave
more, smaller gaps: the nadir grid sees more targets there (about 60 of 100), so calibrated
numbers come from the default configuration."""
