"""What the greedy planners take and return: :class:`PlannerConfig` (the fitness and the
search's settings, checked once here) and the :class:`Plan` of :class:`PlannedView` s that
:func:`nbvplan.planner.plan_views` and :func:`nbvplan.planner.select_views` give back, with
the defaults and limits of the search's own settings.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from nbvplan.camera import Camera
from nbvplan.checks import check_choice, check_integer, check_number
from nbvplan.fitness import FITNESS_KINDS, GeometryPrior, PriorDiscount, VisibilityWeights
from nbvplan.optimize import EvolutionConfig, GenerationStats, SearchBounds
from nbvplan.pose_box import table_grid_for
from nbvplan.pose_noise import check_pose_noise
from nbvplan.scene import DEFAULT_SEGMENT_EPSILON, Scene

DEFAULT_SEARCH_VERTICES = 16384
"""Vertices the default search scores each candidate on. The error of a sampled sum shrinks
with the sample's size, not the mesh's, so one size serves meshes of 40 thousand and 2 million
vertices. On the 6 forests of benchmarks/plan_quality.py (with the former sky table, G = 32),
8192 reached 99.5 % (J_v) and 98.8 % (J_d) of the exact search's fitness, 12288 100.0 % and
99.5 %, 16384 100.3 % and 99.9 %."""

MAX_GSD_M = 1000.0
"""Largest accepted resolution rule, metres per pixel (beyond it the rule is a unit mistake,
not a limit)."""



def check_max_gsd_m(value: float | None) -> float | None:
    """A resolution rule (:attr:`PlannerConfig.max_gsd_m`, metres per pixel) checked: None
    (off), or in (0, :data:`MAX_GSD_M`]; the one check of every options class that holds
    one."""
    if value is None:
        return None
    return check_number("max_gsd_m", value, 0.0, MAX_GSD_M, low_open=True)


DEFAULT_ROBUST_COPIES = 8
"""Perturbed copies a robust search scores each candidate on (``PlannerConfig.robust``)."""


@dataclass(frozen=True)
class PlannerConfig:
    """What to optimise and how; defaults are the paper's."""

    fitness: str = "visibility"
    """``visibility`` (J_v) or ``geometry`` (J_d)."""
    weights: VisibilityWeights = field(default_factory=VisibilityWeights)
    """alpha(m) of J_v."""
    prior: GeometryPrior = field(default_factory=GeometryPrior)
    """The log-det prior of J_d."""
    prior_discount: PriorDiscount = field(default_factory=PriorDiscount)
    """With a lost-person prior: how a vertex's weight shrinks with the views that saw it."""
    evolution: EvolutionConfig = field(default_factory=EvolutionConfig)
    """Settings of the evolutionary search (ignored by brute force)."""
    segment_epsilon: float = DEFAULT_SEGMENT_EPSILON
    """Relative shortening of camera-to-vertex segments."""
    n_threads: int | None = None
    """Threads over the candidates of a batch; None = every core."""
    exact: bool = False
    """Score every candidate of the search with exact ray queries to every vertex (the
    reference path). When False, the search scores candidates on a sample of
    ``search_vertices`` vertices from the scene's depth table (for cameras anywhere) and
    re-scores its finalists exactly."""
    table_grid: int | None = None
    """Direction bins per side of the depth table (G x G bins over the sphere per vertex,
    cast on demand, kept on the scene); None: chosen for the pose box by
    :func:`nbvplan.pose_box.table_grid_for`."""
    finalists: int = 8
    """How many of the search's best distinct candidates are re-scored by rays to the sample
    (no bin error; cheap: the sample is small) ..."""
    exact_finalists: int = 3
    """... and how many of those, the best, on every vertex of the region (the exact fitness);
    the best of these is placed. On 3 default forests (20 views, terrain-following band) this
    reached 0.990 of the exact search's J_v, re-scoring all 8 exactly 0.991, for a third of
    the exact rays: on the 200k-face forest the low oblique views of the band see 100 000
    vertices each, and their exact scores had been half the plan's time."""
    search_vertices: int = DEFAULT_SEARCH_VERTICES
    """Unless ``exact``: the search scores candidates on a spatially stratified sample of this
    many vertices of the region of interest (its sum scaled up to the whole region), and
    re-scores its finalists on every vertex. 0 = every vertex."""
    robust: tuple[float, float] | None = None
    """(sigma_m, sigma_deg): views that survive pose error. Every candidate is scored by its
    mean fitness over ``robust_copies`` perturbed copies of its pose (the pose-error model of
    :mod:`nbvplan.pose_noise`), the same copies for every candidate of a view; the
    finalists are ranked by that mean, re-scored the same way (rays to the sample, then
    exactly). The view placed, and the state updated, is the unperturbed pose: what the
    drone is told to fly. None: each candidate is scored as it is."""
    robust_copies: int = DEFAULT_ROBUST_COPIES
    """Perturbed copies per candidate with ``robust``."""
    max_gsd_m: float | None = None
    """The resolution rule, metres per pixel: a camera sees a vertex only where its ground
    sample distance there (:func:`nbvplan.camera.pixel_footprint_m`) is at most this, in J_v,
    J_d, the view counts m_i of the initial and placed cameras, the depth-table search and the
    exact re-scores alike. None = off (the paper's rule: any pixel counts)."""

    def __post_init__(self) -> None:
        check_choice("fitness", self.fitness, FITNESS_KINDS)
        check_max_gsd_m(self.max_gsd_m)
        check_number("segment_epsilon", self.segment_epsilon, 0.0, 0.1, low_open=True,
                     high_open=True)
        for name, low, high in (("finalists", 1, 10_000), ("exact_finalists", 1, 10_000),
                                ("search_vertices", 0, 1 << 40)):
            check_integer(name, getattr(self, name), low, high)
        if self.table_grid is not None:
            check_integer("table_grid", self.table_grid, 2, 256)
        if self.n_threads is not None:
            check_integer("n_threads", self.n_threads, 1)
        if self.robust is not None:
            object.__setattr__(self, "robust", check_pose_noise("robust", self.robust))
        check_integer("robust_copies", self.robust_copies, 1, 1000)

    def search_table_grid(self, scene: Scene, bounds: SearchBounds) -> int | None:
        """The depth table's bins per side a search in ``bounds`` uses: ``table_grid`` where
        given, else :func:`table_grid_for` the box; None when ``exact`` (no table)."""
        if self.exact:
            return None
        return table_grid_for(scene, bounds) if self.table_grid is None else self.table_grid


SEARCH_FIELDS = ("evolution", "exact", "table_grid", "finalists", "exact_finalists",
                 "search_vertices", "robust", "robust_copies")
"""The fields of :class:`PlannerConfig` only the evolutionary search reads; brute force
(:func:`nbvplan.planner.select_views`) ignores them."""


@dataclass(frozen=True)
class PlannedView:
    """One placed view and what it brought."""

    step: int
    """1 for the first planned view."""
    camera: Camera
    fitness: float
    """J_v or J_d of this view given the views before it."""
    n_seen: int
    """Vertices (of the region of interest) this view sees."""
    n_newly_seen: int
    """Of those, how many no earlier camera saw."""
    history: tuple[GenerationStats, ...] = ()
    """Max and mean fitness per generation of the evolutionary search (empty for brute force)."""
    n_evaluations: int = 0
    """Candidate poses scored to find this view."""
    candidate_index: int | None = None
    """Index into the candidate list, for brute force."""
    robust_fitness: float | None = None
    """With ``PlannerConfig.robust``: the mean exact fitness of the perturbed copies this
    view was chosen by (``fitness`` is that of the pose itself); None without."""
    max_gsd_m: float | None = None
    """The resolution rule ``n_seen``, ``n_newly_seen`` and ``fitness`` were counted under
    (:attr:`PlannerConfig.max_gsd_m`); None: off."""


@dataclass(frozen=True)
class Plan:
    """The result of greedy planning: the initial cameras and the views placed after them."""

    initial: tuple[Camera, ...]
    views: tuple[PlannedView, ...]
    fitness: str
    n_roi_vertices: int
    """How many vertices the fitness was summed over."""
    initial_seen: int
    """Of those, how many the initial cameras see."""
    bounds: SearchBounds | None = None
    """The pose box of the evolutionary search (None for brute force)."""
    search: str = "exact"
    """How the search scored candidates: ``exact`` (ray queries to every vertex of the region)
    or ``table`` (lookups in the scene's depth table, on ``n_search_vertices`` vertices, with
    the finalists re-scored exactly)."""
    n_search_vertices: int = 0
    """How many vertices the search scored candidates on (``n_roi_vertices`` when exact)."""
    table_grid: int | None = None
    """Bins per side of the depth table the search looked up (None: exact, no table)."""

    @property
    def cameras(self) -> list[Camera]:
        """Initial cameras, then the planned ones in order."""
        return [*self.initial, *(view.camera for view in self.views)]



__all__ = ["DEFAULT_ROBUST_COPIES", "DEFAULT_SEARCH_VERTICES", "MAX_GSD_M", "Plan",
           "PlannedView", "PlannerConfig", "SEARCH_FIELDS", "check_max_gsd_m"]
