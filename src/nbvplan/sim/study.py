"""The paper's simulated evaluation, with the baselines a team would otherwise fly.

One run: a new random forest and its 36 nadir cameras; then, for each method, 20 more views
(planned by J_v, by J_d, by J_v on the ground only, or a baseline); after every added view,
the targets seen by at least one camera and the target pixels summed over cameras and targets.
The planner sees the forest without its targets. Runs are independent and seeded from one
``np.random.SeedSequence``, so a run's result does not depend on how runs are spread over
processes or machines.

Every added view is judged as the drone would fly it: one that stands within export's clearance
of the true forest or under its lowest height above the surface (inside a crown, among the
trunks) detects nothing, and each method's count of such views is kept
(:func:`flyable_views`). With ``StudyConfig.ceiling_poses`` each forest also gets its ceiling,
oracle and informed reference (:mod:`nbvplan.sim.ceiling`), from a seed stream of its own,
its time apart from the methods'.

With ``StudyConfig.prior_rings_m`` the targets are drawn from a lost-person prior (distance
rings about an initial planning point drawn uniformly in each forest's area,
:func:`nbvplan.sim.forest.generate_forest`), and each planned method runs twice from the same
seed: without the prior and with it (``"... with prior"``: every vertex's fitness term weighted
by the same prior, :mod:`nbvplan.prior`, discounted as the planner template's
``prior_discount`` says).

The planned methods' settings are one :class:`~nbvplan.planner_config.PlannerConfig`, the
study's template (``StudyConfig.planner``, in the core's units), and their pose box one
:class:`~nbvplan.pose_box.PoseBoxOptions` (``StudyConfig.pose_box``), each checked where it
is defined; the study fills in only what it sets per method, variant and run
(:data:`STUDY_SET_FIELDS`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from nbvplan.camera import Camera, Intrinsics
from nbvplan.camera_presets import camera_preset
from nbvplan.checks import check_choice, check_integer
from nbvplan.errors import InputError
from nbvplan.flight import SafetyConfig, flyable_points
from nbvplan.ground import GroundModel, estimate_ground
from nbvplan.planner import PlannerConfig, plan_views
from nbvplan.planning_scene import CanopyModel, planning_scene
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.pose_noise import check_pose_noise, perturbed_poses
from nbvplan.prior import check_rings
from nbvplan.scene import Scene
from nbvplan.sim.baselines import (
    oblique_grid_views,
    perimeter_ring_views,
    random_nadir_views,
    random_views,
)
from nbvplan.sim.ceiling import MIN_CEILING_POSES, CeilingConfig, CeilingResult, forest_ceiling
from nbvplan.sim.forest import (
    DEFAULT_NADIR_ALTITUDE_M,
    Forest,
    ForestConfig,
    default_intrinsics,
    generate_forest,
    initial_nadir_cameras,
)
from nbvplan.sim.reconstruction import reconstruct
from nbvplan.sim.render import detect_targets

PLANNED_METHODS = {"visibility": ("visibility", "all"), "geometry": ("geometry", "all"),
                   "ground-visibility": ("visibility", "ground")}
"""Planned methods: name -> (fitness, region of interest)."""
BASELINES = ("random", "nadir", "oblique-grid", "perimeter-ring")
ALL_METHODS = (*PLANNED_METHODS, *BASELINES)
"""Every method, in the order of their seeds: a run's seed sequence spawns the forest's, then
one per method in this order, so a method added at the end leaves every other's stream as it
was."""
HEADLINE_EXTENT_PX = 4
"""The detection criterion of the summary's headline table where the study counts it: the
Johnson criteria's detect (4 pixels along a target's longest visible extent in one view); a
study without it heads with its first criterion."""
CEILING_STREAM = 1000
"""The ceiling's seed: this child of a run's seed sequence, far beyond the forest's and the
methods' (the first ``1 + len(ALL_METHODS)``), so that the ceiling draws from a stream of its
own and a study without it is what it was, whatever methods are added later."""
FLIGHT_SAFETY = SafetyConfig()
"""Export's checks that every added view must pass on the true forest to count
(:func:`flyable_views`)."""
MODEL_KINDS = ("truth", "reconstruction")
"""What the planned methods plan on: ``truth``, the simulated forest's own mesh (every leaf,
the ground under every crown, labelled); ``reconstruction``, what photogrammetry of the initial
nadir photos recovers (:mod:`nbvplan.sim.reconstruction`: a 2.5D surface without labels), with
the ground estimated from it (:func:`nbvplan.ground.estimate_ground`) and its canopy read as
``StudyConfig.reconstruction_canopy`` says. Detection is always judged in the true forest."""
RECONSTRUCTION_SUFFIX = " on reconstruction"
"""A planned method's result name when it planned on the reconstruction."""
PRIOR_SUFFIX = " with prior"
"""A planned method's result name when its fitness was weighted by the lost-person prior."""
ROBUST_SUFFIX = "-robust"
"""A planned method's name when it planned robustly (``StudyConfig.robust``)."""
STUDY_SET_FIELDS = ("fitness", "robust", "n_threads")
"""The fields of the planner template (``StudyConfig.planner``) the study sets itself: the
fitness per method (:data:`PLANNED_METHODS`), the pose error per variant (plain, or
``StudyConfig.robust``) and the threads per run; the template leaves them at their defaults."""


def result_name(method: str, model: str, prior: bool = False, robust: bool = False) -> str:
    """The name a method's results go under: the method itself on the truth, with
    :data:`ROBUST_SUFFIX` when planned robustly, then `` with prior`` and `` on
    reconstruction`` where they apply (``visibility-robust on reconstruction``)."""
    name = method + (ROBUST_SUFFIX if robust else "") + (PRIOR_SUFFIX if prior else "")
    return name if model == "truth" else name + RECONSTRUCTION_SUFFIX


def method_of(name: str) -> tuple[str, str]:
    """(method, model) of a result name (:func:`result_name`; a robust method keeps its
    suffix, ``visibility-robust``; :func:`uses_prior` tells the prior)."""
    model = "reconstruction" if name.endswith(RECONSTRUCTION_SUFFIX) else "truth"
    return name.removesuffix(RECONSTRUCTION_SUFFIX).removesuffix(PRIOR_SUFFIX), model


def uses_prior(name: str) -> bool:
    """Whether a result name's method planned with the lost-person prior."""
    return name.removesuffix(RECONSTRUCTION_SUFFIX).endswith(PRIOR_SUFFIX)


@dataclass(frozen=True)
class StudyConfig:
    """What one study runs; defaults are the paper's simulation setup."""

    runs: int = 18
    """Independent forests."""
    views: int = 20
    """Views added per method and run."""
    methods: tuple[str, ...] = ALL_METHODS
    """Which of :data:`ALL_METHODS` to run."""
    models: tuple[str, ...] = ("truth", "reconstruction")
    """What the planned methods plan on, each of :data:`MODEL_KINDS` (baselines plan on
    nothing and run once): by default the true forest and what a team has, the reconstruction
    of the nadir photos."""
    pose_noise: tuple[float, float] | None = None
    """(sigma_m, sigma_deg): also judge every method's views as a drone would fly them, each
    pose off by :func:`nbvplan.pose_noise.perturbed_poses` (a consumer drone: about 1-3 m and
    1-2 degrees); None: only as planned."""
    robust: tuple[float, float] | None = None
    """(sigma_m, sigma_deg): also plan every planned method robustly
    (``PlannerConfig.robust``, with the template's ``robust_copies``), its results under the
    method's name with :data:`ROBUST_SUFFIX`, from the same seed as the plain plan; with
    ``pose_noise`` both are flown with the same errors. None: plain plans only."""
    camera: str = "default"
    """The camera every view of the study flies: ``default`` (the simulator's 640 x 480,
    70 degrees) or a :data:`~nbvplan.camera_presets.PRESETS` name. A thermal preset renders the
    same geometry (no heat model is simulated) at its own image size and field of view."""
    detect_extent_px: tuple[int, ...] = (1, HEADLINE_EXTENT_PX)
    """Detection criteria, in pixels along a target's longest visible extent in one view: 1 is
    the paper's rule (one pixel), 4, 15 and 25 are the Johnson criteria's detect, recognise and
    identify. ``targets_seen`` counts at 1 pixel whatever this holds; the summary heads with 4
    where it is here (:data:`HEADLINE_EXTENT_PX`), the 1 pixel column kept for the paper."""
    reconstruction_canopy: str = "slab"
    """How a planner reads the reconstruction's canopy: ``slab`` (a slab over open space,
    :class:`~nbvplan.planning_scene.CanopyModel`) or ``mesh`` (as it is)."""
    forest: ForestConfig = field(default_factory=ForestConfig)
    """The random forest of each run (its seed comes from the study's)."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """The planned methods' settings, a template in the core's units (the search, ``exact``,
    the resolution rule in metres per pixel, the robust plans' ``robust_copies``, the prior's
    ``prior_discount``, ...): each plan takes it with the fields of :data:`STUDY_SET_FIELDS`
    filled in. The resolution rule changes what the planned
    methods plan for only; detection is still judged by rendered pixels, and the baselines do
    not change."""
    pose_box: PoseBoxOptions = field(default_factory=PoseBoxOptions)
    """The pose box of the planned and random views (and of the perimeter ring and the
    ceiling): by default the search area's bounding box grown by its ``margin_m``, the
    terrain-following band over the mesh each plans on, its ``pitch_range_deg``; with
    ``column_clearance_m`` also down canopy gaps whose column keeps that distance from every
    surface of that mesh."""
    nadir_altitude_m: float = DEFAULT_NADIR_ALTITUDE_M
    """Altitude of the initial grid and of the nadir and oblique baselines, above ground."""
    search_area: str | None = None
    """The search area in the forest's mesh frame, as the WKT of a Polygon or MultiPolygon
    (metres); None: the forest's own area, ``Forest.area_m``, where its targets lie. The pose
    box of the planned and random views is its bounding box grown by the pose box's
    ``margin_m``."""
    search_area_roi: bool = True
    """The planned methods count only the vertices in the search area (``ground-visibility``:
    the ground in it), so that where the forest goes on beyond the area they do not chase
    what lies outside; False: every vertex of the mesh they plan on, as before."""
    resolution_scale: float = 1.0
    """Render resolution for detection, relative to the default 640 x 480."""
    prior_rings_m: tuple[float, float, float, float] | None = None
    """(r25, r50, r75, r95) metres: draw each forest's targets from a lost-person prior of
    these rings about an IPP drawn uniformly in its area, and run each planned method with and
    without that prior (discounted by the views that saw a vertex as ``planner``'s
    ``prior_discount`` says); None: targets uniformly under the crowns, no prior."""
    ceiling_poses: int | None = None
    """Per forest, also read the ceiling, the oracle and the informed reference from this many
    safe poses on the true forest (:mod:`nbvplan.sim.ceiling`; at least
    :data:`~nbvplan.sim.ceiling.MIN_CEILING_POSES`), from a seed stream of its own
    (:data:`CEILING_STREAM`); its time is kept apart from the methods'. None: no ceiling."""
    flyable_only: bool = True
    """Count only the added views that export could fly on the true forest
    (:func:`flyable_views`): one within its clearance of a face or below its lowest height
    above the surface detects nothing (its rows are zeros); the views themselves and their
    count (``MethodResult.unflyable_views``) are kept. False: every view counts, as in the
    studies before this check (their results.json lack the field and read back so)."""
    seed: int = 0
    """Seeds every forest and every search of the study."""

    def __post_init__(self) -> None:
        for name in ("runs", "views"):
            check_integer(name, getattr(self, name), 1)
        check_integer("seed", self.seed, 0)
        if not self.methods:
            raise InputError("", "methods", "choose at least one method")
        unknown = [m for m in self.methods if m not in ALL_METHODS]
        if unknown:
            raise InputError("", "methods", f"unknown {', '.join(unknown)}; choose from "
                             f"{', '.join(ALL_METHODS)}")
        if len(set(self.methods)) != len(self.methods):
            raise InputError("", "methods", "a method is listed twice")
        if not self.models or len(set(self.models)) != len(self.models):
            raise InputError("", "models", "choose each model once, at least one")
        for model in self.models:
            check_choice("models", model, MODEL_KINDS)
        check_choice("reconstruction_canopy", self.reconstruction_canopy, ("mesh", "slab"))
        if self.camera != "default":
            camera_preset(self.camera)
        if self.pose_noise is not None:
            object.__setattr__(self, "pose_noise", check_pose_noise("pose_noise",
                                                                    self.pose_noise))
        if self.robust is not None:
            object.__setattr__(self, "robust", check_pose_noise("robust", self.robust))
            if not any(m in PLANNED_METHODS for m in self.methods):
                raise InputError("", "robust", "needs a planned method ("
                                 f"{', '.join(PLANNED_METHODS)})")
        extents = self.detect_extent_px
        if (not isinstance(extents, tuple) or not extents
                or tuple(sorted(set(extents))) != extents):
            raise InputError("", "detect_extent_px", "must be increasing pixel counts, at "
                             f"least one, got {extents!r}")
        for extent in extents:
            check_integer("detect_extent_px", extent, 1, 10_000)
        template = PlannerConfig()
        for name in STUDY_SET_FIELDS:
            if getattr(self.planner, name) != getattr(template, name):
                raise InputError("", f"planner.{name}", "the study sets it for each plan; "
                                 "leave it at its default" + (" (to plan robustly too, set "
                                 "`robust`)" if name == "robust" else ""))
        if self.search_area is not None:
            study_search_area(self, (0.0, 0.0, *self.forest.area_size_m))
        if not (self.resolution_scale > 0):
            raise InputError("", "resolution_scale", "must be > 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError("", "seed", f"must be an integer >= 0, got {self.seed!r}")
        if self.prior_rings_m is not None:
            object.__setattr__(self, "prior_rings_m", check_rings(self.prior_rings_m))
        if self.ceiling_poses is not None:
            check_integer("ceiling_poses", self.ceiling_poses, MIN_CEILING_POSES, 1_000_000)
        if not isinstance(self.flyable_only, bool):
            raise InputError("", "flyable_only", f"must be true or false, got "
                             f"{self.flyable_only!r}")

    def method_planner(self, method: str, robust: bool = False,
                       n_threads: int | None = None) -> PlannerConfig:
        """The planner settings of the planned ``method`` (one of :data:`PLANNED_METHODS`):
        the template with its fitness, the pose error of the robust plans where ``robust``,
        and ``n_threads``."""
        return dataclasses.replace(self.planner, fitness=PLANNED_METHODS[method][0],
                                   robust=self.robust if robust else None,
                                   n_threads=n_threads)


@dataclass(frozen=True)
class MethodResult:
    """One method's views in one run and what they revealed."""

    method: str
    cameras: tuple[Camera, ...]
    """The added views, in order."""
    targets_seen: tuple[int, ...]
    """Targets seen by at least one camera after 0, 1, ..., V added views."""
    target_pixels: tuple[int, ...]
    """Target pixels summed over all cameras and targets after 0, 1, ..., V added views."""
    fitness: tuple[float, ...] = ()
    """Per planned view its fitness (empty for baselines)."""
    histories: tuple[tuple[tuple[float, float], ...], ...] = ()
    """Per planned view the (max, mean) fitness of each generation (empty for baselines)."""
    seconds: float = 0.0
    """Wall time to place this method's views."""
    pixels_per_camera: tuple[tuple[int, ...], ...] = ()
    """(V, n_targets) target pixels of each added view."""
    extents_per_camera: tuple[tuple[float, ...], ...] = ()
    """(V, n_targets) longest extent in pixels of what each added view sees of each target
    (:func:`nbvplan.sim.render.pixel_extent`; 0 where it sees none), to 0.1 pixel."""
    targets_seen_flown: tuple[int, ...] = ()
    """With ``StudyConfig.pose_noise``: ``targets_seen`` of the views as flown (perturbed)."""
    targets_detected: dict[int, tuple[int, ...]] = field(default_factory=dict)
    """Per detection extent E of the study: targets seen in at least one camera with at least E
    pixels along their longest visible extent (one view, not summed over views), after 0, 1,
    ..., V added views."""
    unflyable_views: tuple[int, ...] = ()
    """Indices (0-based, into ``cameras``) of the added views that fail export's checks on the
    true forest (:func:`flyable_views`); with ``StudyConfig.flyable_only`` they detect
    nothing: their rows of ``pixels_per_camera`` and ``extents_per_camera`` are zeros."""

    def detected(self, extent_px: int) -> tuple[int, ...]:
        """Targets detected after 0..V added views at ``extent_px`` pixels along their longest
        visible extent: ``targets_seen`` at 1 (the paper's rule), else ``targets_detected``
        (one of the study's ``detect_extent_px``)."""
        return self.targets_seen if extent_px == 1 else self.targets_detected[extent_px]


@dataclass(frozen=True)
class RunResult:
    """One forest and every method's views in it."""

    run: int
    initial: tuple[Camera, ...]
    initial_pixels: tuple[tuple[int, ...], ...]
    """(36, n_targets) target pixels of each initial camera."""
    methods: dict[str, MethodResult]
    n_faces: int
    n_targets: int
    seconds: float
    """Wall time of the run: its forest, its models and every method's views and detection,
    seconds (the ceiling's is its own: ``ceiling.seconds``)."""
    initial_extents: tuple[tuple[float, ...], ...] = ()
    """(36, n_targets) longest visible extent in pixels of each target in each initial camera."""
    ceiling: CeilingResult | None = None
    """With ``StudyConfig.ceiling_poses``: the forest's ceiling, oracle and informed reference
    per detection criterion (its own ``seconds``, not in ``seconds`` above)."""


def study_intrinsics(config: StudyConfig) -> Intrinsics:
    """The intrinsics of the study's camera."""
    return default_intrinsics() if config.camera == "default" else camera_preset(
        config.camera).intrinsics()


def run_seeds(config: StudyConfig) -> list[np.random.SeedSequence]:
    """One independent seed sequence per run, all from ``config.seed``."""
    return np.random.SeedSequence(config.seed).spawn(config.runs)


def ceiling_seed(config: StudyConfig, run: int) -> np.random.SeedSequence:
    """The seed of run ``run``'s ceiling: the :data:`CEILING_STREAM` child of the run's seed
    sequence, as if spawned that far, without spawning (which would move every later spawn)."""
    parent = run_seeds(config)[run]
    return np.random.SeedSequence(parent.entropy,
                                  spawn_key=(*parent.spawn_key, CEILING_STREAM))


def flyable_views(scene: Scene, cameras: Sequence[Camera],
                  safety: SafetyConfig = FLIGHT_SAFETY) -> np.ndarray:
    """(V,) bool: each camera's position passes export's checks on ``scene`` (the true forest):
    at least ``safety.clearance_m`` from every face (the exact distance,
    :func:`nbvplan.flight.mesh_distance_m`) and at least ``safety.min_agl_m`` above the
    surface beneath (:func:`nbvplan.flight.height_above_surface_m`). A view that fails stands
    where the drone cannot fly (inside a crown, among the trunks); export would lift or drop
    it, so the study does not count what it sees."""
    points = np.array([c.position_m for c in cameras], dtype=np.float64).reshape(-1, 3)
    return flyable_points(scene, points, safety)


def make_forest(config: StudyConfig, run: int) -> Forest:
    """The forest of run ``run`` (the same one :func:`run_once` uses)."""
    forest_seed = run_seeds(config)[run].spawn(1 + len(ALL_METHODS))[0]
    return generate_forest(config.forest, np.random.default_rng(forest_seed),
                           config.prior_rings_m)


def study_search_area(config: StudyConfig, area_m: tuple[float, float, float, float]):
    """The search area of a forest whose area is ``area_m`` (x0, y0, x1, y1), as a shapely
    polygon in its mesh frame: ``config.search_area``, else that box. Raises InputError
    (``search_area``) for WKT that is not a valid polygon overlapping the forest's area."""
    import shapely

    if config.search_area is None:
        return shapely.box(*area_m)
    try:
        area = shapely.from_wkt(config.search_area)
    except (shapely.errors.GEOSException, TypeError) as exc:
        raise InputError("", "search_area", f"not WKT ({str(exc)[:80]})") from None
    if area.geom_type not in ("Polygon", "MultiPolygon") or area.is_empty or not area.is_valid:
        raise InputError("", "search_area", f"must be a valid polygon, got a {area.geom_type}")
    if not area.intersects(shapely.box(*area_m)):
        x0, y0, x1, y1 = area.bounds
        raise InputError("", "search_area", f"spans x {x0:.1f}..{x1:.1f} m, y {y0:.1f}..{y1:.1f}"
                         f" m, outside the forest's area {tuple(float(v) for v in area_m)}")
    return area


def run_once(config: StudyConfig, run: int, n_threads: int | None = 1,
             on_view: Callable[[str, int], None] | None = None) -> RunResult:
    """Run ``run`` of the study: a forest, its nadir grid, every method's views, detection.

    Parameters
    ----------
    n_threads : threads for the planner's candidate batches (1 when runs go in parallel)
    on_view : progress callback ``(method, step)`` after each placed view
    """
    if not 0 <= run < config.runs:
        raise InputError("", "run", f"must be in 0..{config.runs - 1}, got {run}")
    start = time.perf_counter()
    seeds = run_seeds(config)[run].spawn(1 + len(ALL_METHODS))
    forest = generate_forest(config.forest, np.random.default_rng(seeds[0]),
                             config.prior_rings_m)
    method_seeds = dict(zip(ALL_METHODS, seeds[1:], strict=True))
    intrinsics = study_intrinsics(config)
    # The same pose errors for every method's k-th view: the methods face the same wind.
    noise = (None if config.pose_noise is None else
             np.random.default_rng(seeds[0].spawn(1)[0]).standard_normal((config.views, 5)))
    initial = initial_nadir_cameras(forest, intrinsics, config.nadir_altitude_m)
    search_area = study_search_area(config, forest.area_m)
    # The pose box is the search area's bounding box grown by the margin, wherever the forest
    # ends; the planned methods count only what lies in the area.
    counted = search_area if config.search_area_roi else None
    bounds = config.pose_box.bounds(forest.scene, search_area=search_area)
    initial_pixels, initial_extents = detect_targets(forest, initial, config.resolution_scale,
                                                     with_extents=True)
    results: dict[str, MethodResult] = {}
    for model in config.models:
        scene, ground = planning_model_and_ground(forest, initial, model,
                                                  config.reconstruction_canopy)
        model_bounds = (bounds if model == "truth" else
                        config.pose_box.bounds(scene, ground, search_area))
        # Baselines plan on nothing: once is enough.
        variants = [(method, False, False) for method in config.methods
                    if method in PLANNED_METHODS or model == config.models[0]]
        if forest.target_prior is not None:
            variants += [(method, True, False) for method in config.methods
                         if method in PLANNED_METHODS]
        if config.robust is not None:
            variants += [(method, False, True) for method in config.methods
                         if method in PLANNED_METHODS]
        for method, with_prior, robust in variants:
            name = (result_name(method, model, with_prior, robust) if method in PLANNED_METHODS
                    else method)
            method_start = time.perf_counter()
            # Every model's search of a method, plain or robust, starts from the same seed.
            rng = np.random.default_rng(method_seeds[method])
            fitness: tuple[float, ...] = ()
            histories: tuple = ()
            if method in PLANNED_METHODS:
                plan = plan_views(scene, initial, intrinsics, config.views, model_bounds, rng,
                                  config.method_planner(method, robust, n_threads),
                                  roi=PLANNED_METHODS[method][1], search_area=counted,
                                  prior=(forest.target_prior.density(scene.vertices_m)
                                         if with_prior else None),
                                  on_view=None if on_view is None else
                                  (lambda view, name=name: on_view(name, view.step)))
                cameras = [view.camera for view in plan.views]
                fitness = tuple(view.fitness for view in plan.views)
                histories = tuple(tuple((g.max_fitness, g.mean_fitness) for g in view.history)
                                  for view in plan.views)
            else:
                if method == "random":
                    cameras = random_views(bounds, config.views, intrinsics, rng)
                elif method == "nadir":
                    cameras = random_nadir_views(forest, config.views, intrinsics,
                                                 config.nadir_altitude_m, rng)
                elif method == "oblique-grid":
                    cameras = oblique_grid_views(forest, config.views, intrinsics,
                                                 config.nadir_altitude_m)
                else:
                    cameras = perimeter_ring_views(forest, bounds, config.views, intrinsics)
                if on_view is not None:
                    on_view(method, config.views)
            seconds = time.perf_counter() - method_start
            added_pixels, added_extents = detect_targets(forest, cameras,
                                                         config.resolution_scale,
                                                         with_extents=True)
            unflyable = np.flatnonzero(~flyable_views(forest.scene, cameras))
            if config.flyable_only:
                # What a view the drone cannot fly to would see is not seen; its rows stay, as
                # zeros, so that the counts after k views still mean k views planned.
                added_pixels[unflyable] = 0
                added_extents[unflyable] = 0.0
            seen, pixels = cumulative_detection(initial_pixels, added_pixels)
            flown: tuple[int, ...] = ()
            if noise is not None:
                flown_cameras = perturbed_poses(cameras, noise, *config.pose_noise)
                flown_pixels = detect_targets(forest, flown_cameras, config.resolution_scale)
                if config.flyable_only:
                    # Nor is it flown with an error: the drone never goes there.
                    flown_pixels[unflyable] = 0
                flown = cumulative_detection(initial_pixels, flown_pixels)[0]
            results[name] = MethodResult(
                method=name, cameras=tuple(cameras), targets_seen=seen, target_pixels=pixels,
                fitness=fitness, histories=histories, seconds=seconds,
                pixels_per_camera=tuple(tuple(int(p) for p in row) for row in added_pixels),
                extents_per_camera=_tenths(added_extents), targets_seen_flown=flown,
                targets_detected={e: cumulative_extent_detection(initial_extents,
                                                                 added_extents, e)
                                  for e in config.detect_extent_px},
                unflyable_views=tuple(int(i) for i in unflyable))
    seconds = time.perf_counter() - start
    ceiling = None
    if config.ceiling_poses is not None:
        # On the true forest and the planner's pose box there; after the methods, its time
        # apart from theirs.
        ceiling = forest_ceiling(forest, initial, bounds, intrinsics, config.views,
                                 config.detect_extent_px,
                                 np.random.default_rng(ceiling_seed(config, run)),
                                 CeilingConfig(n_poses=config.ceiling_poses),
                                 config.resolution_scale)
    return RunResult(run=run, initial=tuple(initial),
                     initial_pixels=tuple(tuple(int(p) for p in row) for row in initial_pixels),
                     initial_extents=_tenths(initial_extents),
                     methods=results, n_faces=forest.scene.n_faces,
                     n_targets=len(forest.targets), seconds=seconds, ceiling=ceiling)


def planning_model(forest: Forest, initial: Sequence[Camera], model: str,
                   canopy: str = "slab") -> Scene:
    """The scene a planner plans on under ``model`` (see :data:`MODEL_KINDS`)."""
    return planning_model_and_ground(forest, initial, model, canopy)[0]


def planning_model_and_ground(forest: Forest, initial: Sequence[Camera], model: str,
                              canopy: str = "slab") -> tuple[Scene, GroundModel | None]:
    """:func:`planning_model` and the ground model the planner's altitude band follows on it
    (None on the truth: its ground is its own lowest surface)."""
    if model == "truth":
        return forest.scene, None
    check_choice("model", model, MODEL_KINDS)
    reconstruction = reconstruct(forest.scene, initial)
    mesh = Scene.from_arrays(reconstruction.vertices_m, reconstruction.faces)
    ground = estimate_ground(reconstruction.vertices_m, reconstruction.faces)
    scene = planning_scene(mesh, ground, CanopyModel() if canopy == "slab" else None).scene
    return scene, ground


def cumulative_detection(initial_pixels: np.ndarray, added_pixels: np.ndarray
                         ) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Targets seen and target pixels after 0..V added views.

    Parameters
    ----------
    initial_pixels : (K, T) target pixels of the initial cameras
    added_pixels : (V, T) target pixels of the added views, in order
    """
    initial_pixels = np.asarray(initial_pixels).reshape(-1, np.shape(added_pixels)[1])
    added_pixels = np.asarray(added_pixels)
    seen = initial_pixels.sum(axis=0) > 0
    total = int(initial_pixels.sum())
    seen_counts, pixel_counts = [int(seen.sum())], [total]
    for row in added_pixels:
        seen |= row > 0
        total += int(row.sum())
        seen_counts.append(int(seen.sum()))
        pixel_counts.append(total)
    return tuple(seen_counts), tuple(pixel_counts)


def cumulative_extent_detection(initial_extents: np.ndarray, added_extents: np.ndarray,
                                extent_px: float) -> tuple[int, ...]:
    """Targets seen with at least ``extent_px`` pixels along their longest visible extent in
    at least one camera, after 0..V added views.

    Parameters
    ----------
    initial_extents : (K, T) longest visible extents of the initial cameras, pixels
    added_extents : (V, T) the same for the added views, in order
    """
    n_targets = np.shape(added_extents)[1] if np.size(added_extents) else np.shape(
        initial_extents)[-1]
    best = np.asarray(initial_extents, dtype=np.float64).reshape(-1, n_targets).max(
        axis=0, initial=0.0)
    counts = [int(np.count_nonzero(best >= extent_px))]
    for row in np.asarray(added_extents, dtype=np.float64).reshape(-1, n_targets):
        best = np.maximum(best, row)
        counts.append(int(np.count_nonzero(best >= extent_px)))
    return tuple(counts)


def _tenths(extents: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """Extents in pixels to 0.1 pixel, as stored."""
    return tuple(tuple(round(float(v), 1) for v in row) for row in np.asarray(extents))


def run_study(config: StudyConfig, jobs: int | None = None, scheduler: str | None = None,
              runs: Sequence[int] | None = None,
              on_run: Callable[[RunResult], None] | None = None) -> list[RunResult]:
    """Every run of the study (or the listed ``runs``), in parallel, results ordered by run.

    Parameters
    ----------
    jobs : local worker processes (joblib); None = every core, 1 = in this process
    scheduler : address of a Dask distributed scheduler (``tcp://host:8786``); needs the
        ``nbvplan[cluster]`` extra; runs then go to the cluster's workers instead
    on_run : called in this process as each run finishes (for progress and checkpoints)
    """
    from joblib import Parallel, delayed, parallel_backend

    from nbvplan.visibility import default_thread_count

    todo = list(range(config.runs)) if runs is None else list(runs)
    if not todo:
        return []
    if scheduler is not None:
        try:
            from dask.distributed import Client
        except ImportError:
            raise InputError("", "scheduler", "needs the cluster extra: "
                             "pip install 'nbvplan[cluster]'") from None
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError("", "scheduler", f"cannot reach {scheduler} ({exc})") from None
        with client, parallel_backend("dask"):
            return _collect(Parallel(return_as="generator_unordered")(
                delayed(run_once)(config, run, 1) for run in todo), on_run)
    workers = default_thread_count() if jobs is None else max(1, int(jobs))
    if workers == 1 or len(todo) == 1:
        # One run at a time: it may use the cores for its candidate batches.
        threads = min(workers, default_thread_count())
        results = []
        for run in todo:
            result = run_once(config, run, threads)
            if on_run is not None:
                on_run(result)
            results.append(result)
        return sorted(results, key=lambda r: r.run)
    parallel = Parallel(n_jobs=min(workers, len(todo)), return_as="generator_unordered")
    return _collect(parallel(delayed(run_once)(config, run, 1) for run in todo), on_run)


def headline_extent_px(config: StudyConfig) -> int:
    """The detection criterion the summary's headline table counts at: 4 pixels where the
    study counts it (:data:`HEADLINE_EXTENT_PX`), else its first criterion."""
    extents = config.detect_extent_px
    return HEADLINE_EXTENT_PX if HEADLINE_EXTENT_PX in extents else extents[0]


def _collect(results, on_run) -> list[RunResult]:
    collected = []
    for result in results:
        if on_run is not None:
            on_run(result)
        collected.append(result)
    return sorted(collected, key=lambda r: r.run)


def summarize(results: Sequence[RunResult], checkpoints: Sequence[int] = (0, 5, 10, 20),
              extent_px: int = 1) -> dict[str, dict[int, tuple[float, int, int]]]:
    """Per method and view count: (mean, min, max) targets seen over the runs, at
    ``extent_px`` pixels along their longest visible extent (1: ``targets_seen``; else one
    of the study's ``detect_extent_px``)."""
    summary: dict[str, dict[int, tuple[float, int, int]]] = {}
    if not results:
        return summary
    for method in results[0].methods:
        table = np.array([r.methods[method].detected(extent_px) for r in results])
        summary[method] = {v: (float(table[:, v].mean()), int(table[:, v].min()),
                               int(table[:, v].max()))
                           for v in checkpoints if v < table.shape[1]}
    return summary
