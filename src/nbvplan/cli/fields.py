"""The options that set a field of a run's options tree, each field's help written once.

:data:`FIELD_HELP` holds the help of every such option, keyed by the field: the dataclass that
defines it and the field's name (``(PoseBoxOptions, "margin_m")``), so that ``plan``,
``select``, ``coverage``, ``simulate``, ``demo`` and ``forest`` show one text for one field
(the study's planner and pose box are the plan's classes: ``simulate --exact`` is
``(PlannerConfig, "exact")``). :func:`tree_option`
makes a command's option of the field at a dotted path below the command's options class
(``tree_option(PlanOptions, "pose_box.margin_m", "--margin")``) with that help; the option's
default is the parameter's, written from the tree (``= PLAN_DEFAULTS.pose_box.margin_m``),
in the option's unit (:attr:`TreeField.to_option`). tests/cli/test_option_tree.py checks that
every option made here has its field's help and default.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import typer

from nbvplan import altitude, known_space
from nbvplan.fitness import PriorDiscount
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner_config import DEFAULT_SEARCH_VERTICES, PlannerConfig
from nbvplan.pose_box import DEFAULT_BAND_HEIGHT_M, PoseBoxOptions
from nbvplan.runs.coverage import CoverageOptions, GroundOptions
from nbvplan.runs.inputs import SceneModel
from nbvplan.runs.plan import PlanOptions
from nbvplan.runs.prior import PriorOptions
from nbvplan.runs.select import SelectOptions
from nbvplan.sim.ceiling import MIN_CEILING_POSES
from nbvplan.sim.forest_config import ForestConfig
from nbvplan.sim.study import StudyConfig


def same(value: object) -> object:
    """An option in the field's own unit and type."""
    return value


def cm_of_m(value: float | None) -> float | None:
    """A length in metres as the option's centimetres (the CLI's conversion back is
    :func:`nbvplan.cli.common.gsd_limit_m`)."""
    return None if value is None else 100.0 * value


def numbers_text(value: tuple[float, ...] | None) -> str | None:
    """A tuple of numbers as the option's text, ``-90,-20``."""
    return None if value is None else ",".join(f"{v:g}" for v in value)


def list_text(value: tuple | None) -> str | None:
    """A tuple of names or whole numbers as the option's text, ``truth,reconstruction``."""
    return None if value is None else ",".join(str(v) for v in value)


_RADIUS = f"{altitude.DEFAULT_CLEARANCE_RADIUS_M:g}"
_MAX_AGL = f"{PoseBoxOptions().max_agl_m:g}"

MAX_GSD_HELP = (
    "Resolution on the ground, centimetres per pixel: a camera counts as seeing a vertex only "
    "where its ground sample distance there (the footprint of one pixel at that distance and "
    "incidence, along its longest side) is at most this; J_v, J_d, the view counts and the "
    "coverage layers all use it. Default: off (the paper's rule: any pixel counts).")
THREADS_HELP = "Threads (default: all cores)."
EXACT_HELP = (
    "Score every candidate with exact ray queries to every vertex (the reference path; 10x "
    f"slower or more). By default candidates are scored on a sample of {DEFAULT_SEARCH_VERTICES} "
    "vertices from a per-scene depth table (the distance each vertex sees along each "
    "direction, for cameras anywhere) and the best few re-scored exactly.")
COLUMN_CLEARANCE_HELP = (
    "Let views stand below the default band's floor where open sky reaches down through a "
    "canopy gap, as long as the view's vertical column up to the floor keeps M metres from "
    "every face of the mesh (5 = export's 3 m clearance plus 2 m of GNSS error); the flight "
    "climbs that column before it flies on. Default: off.")
ROBUST_COPIES_HELP = ("Perturbed copies per candidate with --robust (search time grows with "
                      "them).")
P_VIEW_HELP = (
    "Probability that one camera seeing a ground cell finds a person there; a cell seen by k "
    "cameras has POD 1 - (1 - p_view)^k. With --prior and --prior-discount detection it also "
    "sets how fast the planner discounts an already seen vertex.")
PRIOR_DISCOUNT_HELP = (
    "With a prior: how a vertex's prior weight shrinks with the views that already saw it. "
    "detection (search theory): w (1 - p_view)^m, the probability the person there is still "
    "undetected after m views (--p-view), on J_v's and J_d's terms; alpha: w alpha(m) on "
    "J_v's terms (the paper's alpha, which discounts repeat looks little), w on J_d's.")
CAMERA_HELP = (
    "The drone camera, a preset (nbvplan cameras presets lists them, e.g. m30t-thermal): the "
    "camera of the planned photos, and of sources without intrinsics (unless --camera-model "
    "gives them).")
SIM_CAMERA_HELP = (
    "The drone camera: default (640 x 480, 70 degrees) or a preset (nbvplan cameras presets "
    "lists them, e.g. m30t-thermal).")
SEGMENTS_HELP = (
    "Search segments: polygons in GeoJSON or KML (as CalTopo/SARTopo export them); writes a "
    "table per segment of ground area, share seen by >= 1 and >= 3 cameras and probability "
    "of detection, before and after the planned views.")

FIELD_HELP: dict[tuple[type, str], str] = {
    (PlanOptions, "views"): "How many next best views to plan.",
    (PlanOptions, "roi"): "Vertices the fitness counts: all, or ground (where people lie).",
    (PlanOptions, "seed"): "Random seed; the same seed gives the same plan.",
    (PlanOptions, "camera"): CAMERA_HELP,
    (PlanOptions, "segments"): SEGMENTS_HELP,
    (SelectOptions, "segments"): SEGMENTS_HELP,
    (SelectOptions, "views"): "How many candidates to pick.",
    (SelectOptions, "roi"): "Vertices the fitness counts.",
    (PlannerConfig, "fitness"): "visibility = J_v (paper eq. 4), geometry = J_d.",
    (PlannerConfig, "n_threads"): THREADS_HELP,
    (PlannerConfig, "exact"): EXACT_HELP,
    (PlannerConfig, "search_vertices"): (
        "Vertices the default search scores candidates on; 0 = every vertex (about 1.6x "
        "slower on the default forest, nearer --exact where large dense crowns make the "
        "sample noisy)."),
    (PlannerConfig, "table_grid"): (
        "Direction bins per side of the default search's depth table. Default: 32 where the "
        "pose box reaches below the mesh's surface (among the crowns, 32 halves the "
        "estimate's error for about 1.4x the time), else 16."),
    (PlannerConfig, "robust"): (
        "SIGMA_M,SIGMA_DEG: views that survive pose error. Score each candidate by its mean "
        "fitness over --robust-copies perturbed copies of its pose (x, y off by SIGMA_M, z by "
        "half of it, gimbal pitch and heading by SIGMA_DEG; the same copies for every "
        "candidate of a view); the unperturbed pose is planned. A consumer drone: about "
        "2,1.5."),
    (PlannerConfig, "robust_copies"): ROBUST_COPIES_HELP,
    (PlannerConfig, "max_gsd_m"): MAX_GSD_HELP,
    (EvolutionConfig, "population"): "EA population size.",
    (EvolutionConfig, "generations"): "EA generations.",
    (PoseBoxOptions, "area_m"): (
        "X0,Y0,X1,Y1: camera x/y bounds in metres (default: the search area's bounding box, "
        "else the mesh footprint, grown by --margin)."),
    (PoseBoxOptions, "margin_m"): (
        "Metres the default x/y bounds extend beyond the search area (else the mesh "
        "footprint), so views can look in from outside."),
    (PoseBoxOptions, "z_range_m"): (
        "ZMIN,ZMAX: a fixed camera altitude band, z in the mesh frame (default: "
        "terrain-following, see --agl-range)."),
    (PoseBoxOptions, "agl_range_m"): (
        "MIN,MAX: camera height above the ground beneath it, metres (the mesh's lowest "
        "surface, or the --ground model). Default: terrain-following and safe, from "
        f"--floor-clearance above the highest surface (canopy included) within {_RADIUS} m of "
        f"the camera up to {DEFAULT_BAND_HEIGHT_M:g} m higher, never more than --max-agl "
        f"({_MAX_AGL} m) above the ground."),
    (PoseBoxOptions, "clearance_m"): (
        f"Metres the default band's floor stands above the highest surface within {_RADIUS} m "
        "of the camera (a height; export's --min-distance is the exact distance a flight "
        "keeps from every face)."),
    (PoseBoxOptions, "max_agl_m"): (
        "Above-ground limit, metres: no default view flies higher above the ground beneath "
        "it, and --agl-range may not reach above it."),
    (PoseBoxOptions, "unknown_clearance_m"): (
        "Let views stand over ground the mesh does not cover, at least this many metres above "
        f"the highest surface within {known_space.DEFAULT_UNKNOWN_RADIUS_M:g} m of the mesh's "
        "nearest covered cell (default: never over it, whatever --area or --margin allow)."),
    (PoseBoxOptions, "column_clearance_m"): COLUMN_CLEARANCE_HELP,
    (PoseBoxOptions, "pitch_range_deg"): "MIN,MAX gimbal pitch in degrees (-90 = nadir).",
    (SceneModel, "ground"): (
        "The ground under the mesh, which the fitness of --roi ground sums over while the "
        "mesh occludes: none (the mesh's own), auto (estimated from the mesh: lowest surface "
        "seen through gaps, interpolated under the crowns), or a DTM GeoTIFF (in the mesh "
        "frame's CRS: --crs, an OpenDroneMap mesh's UTM zone; else in the mesh frame itself) "
        "or a ground mesh."),
    (SceneModel, "canopy"): (
        "mesh: the canopy as the mesh has it; slab: a 2.5D photogrammetry canopy read as a "
        "slab over open space between the trunks (walls of gaps dropped; needs --ground)."),
    (GroundOptions, "cell_m"): "Ground cell side of the GIS layers and the segment table, "
                               "metres.",
    (GroundOptions, "p_view"): P_VIEW_HELP,
    (PriorOptions, "prior"): (
        "Lost-person prior that weights each vertex's fitness term, so the first views look "
        "where the person most likely is: ipp:LAT,LON (WGS84; distance rings about the "
        "initial planning point, see --prior-rings) or a probability raster (GeoTIFF, any "
        "CRS; nodata counts 0). Needs the mesh frame's geography (--origin or --crs)."),
    (PriorOptions, "prior_rings_m"): (
        "R25,R50,R75,R95: metres from the IPP within which 25, 50, 75 and 95 % of lost "
        "persons of the subject's category are found (lost-person behaviour statistics, e.g. "
        "Koester's ISRID tables); 25 % of the prior in each ring, the last 5 % out to 2 x "
        "R95."),
    (PriorOptions, "discount"): PRIOR_DISCOUNT_HELP,
    # The coverage's fields of the same meaning share the planner's texts; the study's prior
    # discount (the planner template's) shares the plan's.
    (CoverageOptions, "n_threads"): THREADS_HELP,
    (CoverageOptions, "max_gsd_m"): MAX_GSD_HELP,
    (PriorDiscount, "kind"): PRIOR_DISCOUNT_HELP,
    (PriorDiscount, "p_view"): P_VIEW_HELP,
    # The study's own fields and its forest's.
    (StudyConfig, "runs"): "Independent random forests.",
    (StudyConfig, "views"): "Views added per method and forest.",
    (StudyConfig, "methods"): (
        "Comma-separated methods: visibility, geometry, ground-visibility (J_v on the ground "
        "only) and the baselines random, nadir, oblique-grid and perimeter-ring (views around "
        "the area at the planner's lowest height, facing its centre)."),
    (StudyConfig, "models"): (
        "What the planned methods plan on, comma-separated: truth (the simulated forest's "
        "mesh) and/or reconstruction (a 2.5D photogrammetry-like surface of what the nadir "
        "photos see, with the ground estimated under it). Detection is always judged in the "
        "true forest."),
    (StudyConfig, "reconstruction_canopy"): (
        "How planners read the reconstruction's canopy: slab (over open space between the "
        "trunks) or mesh (as it is)."),
    (StudyConfig, "detect_extent_px"): (
        "Detection criteria, comma-separated: a target counts as detected when one view shows "
        "at least this many pixels along its longest visible extent (1 = the paper's one "
        "pixel; 4, 15, 25 = the Johnson criteria's detect, recognise, identify). The summary "
        "heads with 4 where it is given."),
    (StudyConfig, "camera"): SIM_CAMERA_HELP,
    (StudyConfig, "pose_noise"): (
        "SIGMA_M,SIGMA_DEG: also judge the views as a drone flies them, each pose off by "
        "Gaussian errors (x, y: SIGMA_M; z: half of it; gimbal pitch and heading: SIGMA_DEG), "
        "the same errors for every method's k-th view."),
    (StudyConfig, "prior_rings_m"): (
        "R25,R50,R75,R95 metres: draw each forest's targets from a lost-person prior of these "
        "distance rings (25 % of the probability in each of the first three, 20 % in the "
        "fourth, 5 % out to 2 x R95) about an initial planning point drawn uniformly in the "
        "area, and run each planned method also with that prior (\"... with prior\")."),
    (StudyConfig, "robust"): (
        "SIGMA_M,SIGMA_DEG: also plan every planned method robustly (as plan --robust does), "
        "its results as METHOD-robust beside the plain ones, from the same seed; with "
        "--pose-noise both are flown with the same errors."),
    (StudyConfig, "ceiling_poses"): (
        "Per forest, also read what is reachable at all from N seeded poses (N >= "
        f"{MIN_CEILING_POSES}) over the pose box that export could fly on the true forest: "
        "the ceiling (targets any of them sees), the oracle (the best views of them, knowing "
        "the targets) and the informed reference (knowing where targets are likely to lie); "
        "about 2 to 5 minutes per forest at 3000 on one core, stated apart from the study's "
        "time."),
    (StudyConfig, "seed"): "Study seed (forests and searches).",
    (ForestConfig, "area_size_m"): (
        "W,D: the forest's area in metres (the 6 x 6 nadir grid spreads over it)."),
    (ForestConfig, "trees_per_hectare"): "Tree density.",
    (ForestConfig, "terrain_relief_m"): (
        "Terrain relief amplitude in metres, 0 to 100: 2 makes gentle terrain (slopes of "
        "about 27 degrees), 30 hills (7 to 22 m of height over the 30 m area, slopes up to "
        "about 40 degrees; the hills' wavelength grows with the relief)."),
    (ForestConfig, "surround_m"): (
        "Metres of forest beyond the search area on every side: trees, terrain and "
        "understory go on at the same density and kind; the targets stay inside the area. "
        "The default puts the planner's pose box (the area and its "
        f"{PoseBoxOptions().margin_m:g} m margin) over forest; 0 is the paper's island, with "
        "nothing around it."),
}
"""The help of each option that sets a field, keyed by (the class defining the field, its
name); texts in the option's units, naming options (the CLI's words)."""


@dataclass(frozen=True)
class TreeField:
    """The field an option sets: ``path`` (dotted) below an instance of ``root``."""

    root: type
    path: str
    to_option: Callable[[object], object] = same
    """The field's value as the option takes it (centimetres, text)."""

    def owner(self) -> tuple[type, str]:
        """(the dataclass that defines the field, its name): the key of its help."""
        *parents, name = self.path.split(".")
        tree = self.root()
        for parent in parents:
            tree = getattr(tree, parent)
        return type(tree), name

    def default(self) -> object:
        """The field's default in the tree, as the option takes it."""
        value = self.root()
        for name in self.path.split("."):
            value = getattr(value, name)
        return self.to_option(value)


def tree_option(root: type, path: str, *names: str, to_option: Callable = same, **kwargs):
    """The typer option ``names`` of the field at ``path`` below ``root``, with its help from
    :data:`FIELD_HELP` (``kwargs``: typer's other settings); the field rides along as
    ``tree_field``, for the test that checks help and default."""
    field = TreeField(root, path, to_option)
    option = typer.Option(*names, help=FIELD_HELP[field.owner()], **kwargs)
    option.tree_field = field
    return option
