"""Search for the next best view: the evolutionary algorithm (DEAP); brute force over a finite
candidate set needs no search and lives in :func:`nbvplan.planner.select_views`.

This is the only module that imports DEAP. Its global state (``creator`` classes) stays here;
callers get our own types. Its operators are re-implemented here (:func:`_vary`), because
DEAP's draw from the stdlib's one global ``random`` generator, which any thread of the process
may draw from during a search: a Dask worker's event loop does (``dask.sizeof`` samples each
heartbeat with ``random.sample``), and a study's run there found other views than the same run
in another process. Each search draws from its own generator, seeded from its ``rng``.

An individual is a gene vector (x_m, y_m, altitude_m, pitch_deg, yaw_deg). x, y, the altitude
and pitch are clipped to their bounds after crossover and mutation; yaw wraps to [0, 360). The
altitude gene is the camera's z, or, with a terrain-following band
(:class:`~nbvplan.altitude.AltitudeBand`), its height above the surface the band follows
(:meth:`SearchBounds.positions_m`).
"""

from __future__ import annotations

import math
import random
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from nbvplan.checks import check_integer, check_interval, check_number
from nbvplan.errors import InputError

if TYPE_CHECKING:
    from nbvplan.altitude import AltitudeBand
    from nbvplan.known_space import KnownSpace

MAX_RANGE = 1e7
"""Widest accepted range of one gene (metres or degrees): beyond it is a unit mistake."""

BatchObjective = Callable[[np.ndarray], np.ndarray]
"""Scores a batch of gene vectors: (P, 5) float64 -> (P,) float64 fitness (higher is better)."""


def _check_interval(name: str, interval: tuple[float, float], lower: float = -math.inf,
                    upper: float = math.inf) -> tuple[float, float]:
    lo, hi = check_interval(name, interval, lower, upper)
    if hi - lo > MAX_RANGE:
        raise InputError("", name, f"spans {hi - lo:g}, more than {MAX_RANGE:g}")
    return lo, hi


@dataclass(frozen=True)
class SearchBounds:
    """The box of camera poses the search may propose (metres in the mesh frame, degrees)."""

    x_m: tuple[float, float]
    """Camera x range (the area of interest, east)."""
    y_m: tuple[float, float]
    """Camera y range (the area of interest, north)."""
    z_m: tuple[float, float]
    """Range of the altitude gene: the camera's z (the safe flight band) or, with
    ``altitude``, its height above the surface that band follows."""
    pitch_deg: tuple[float, float] = (-90.0, -20.0)
    """Gimbal pitch range; 0 = horizon, -90 = nadir."""
    altitude: AltitudeBand | None = None
    """A terrain-following band that turns the altitude gene into z; None: the gene is z."""
    region: KnownSpace | None = None
    """Where over the box a view may stand (:mod:`nbvplan.known_space`): first poses are
    drawn over it, repaired genes moved onto it, and over unknown ground (where the rule
    allows it) z is raised to the rule's floor; None: anywhere in the box."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "x_m", _check_interval("x_m", self.x_m))
        object.__setattr__(self, "y_m", _check_interval("y_m", self.y_m))
        object.__setattr__(self, "z_m", _check_interval("z_m", self.z_m))
        object.__setattr__(self, "pitch_deg",
                           _check_interval("pitch_deg", self.pitch_deg, -90.0, 90.0))

    @property
    def lower(self) -> np.ndarray:
        """(5,) lower gene bounds (yaw: 0)."""
        return np.array([self.x_m[0], self.y_m[0], self.z_m[0], self.pitch_deg[0], 0.0])

    @property
    def upper(self) -> np.ndarray:
        """(5,) upper gene bounds (yaw: 360)."""
        return np.array([self.x_m[1], self.y_m[1], self.z_m[1], self.pitch_deg[1], 360.0])

    @property
    def box_xy(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the box, metres."""
        return (self.x_m[0], self.y_m[0], self.x_m[1], self.y_m[1])

    def band_at_m(self, points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,), (N,) float64: the lowest and the highest z the box lets a camera stand at over
        each (x, y), metres (the altitude gene's two ends through the band and the region)."""
        points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        genes = np.zeros((len(points), 5))
        genes[:, :2] = points
        genes[:, 2] = self.z_m[0]
        low = self.positions_m(genes)[:, 2]
        genes[:, 2] = self.z_m[1]
        return low, self.positions_m(genes)[:, 2]

    def repair(self, genes: np.ndarray) -> np.ndarray:
        """(P, 5) genes clipped to the bounds, x, y moved onto the region where one is set,
        yaw wrapped to [0, 360)."""
        genes = np.array(genes, dtype=np.float64, ndmin=2)
        genes[:, :4] = np.clip(genes[:, :4], self.lower[:4], self.upper[:4])
        if self.region is not None:
            genes[:, :2] = np.clip(self.region.project(genes[:, :2]), self.lower[:2],
                                   self.upper[:2])
        genes[:, 4] = np.mod(genes[:, 4], 360.0)
        return genes

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 5) genes uniform in the bounds; with a region, x, y uniform over the part of
        the box a view may stand over (the draws of a box wholly over it are unchanged)."""
        genes = rng.uniform(self.lower, self.upper, size=(n, 5))
        if self.region is not None:
            genes[:, :2] = self.region.sample_xy(genes[:, :2], rng, self.box_xy)
        return genes

    def positions_m(self, genes: np.ndarray) -> np.ndarray:
        """(P, 3) float64 camera centres, metres, mesh frame, of (P, 5) repaired genes (genes
        left over ground the region forbids get z = +inf: :meth:`repair` first)."""
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, 5)
        positions = genes[:, :3].copy()
        if self.altitude is not None:
            positions[:, 2] = self.altitude.z_m(genes[:, :2], genes[:, 2])
        if self.region is not None:
            positions[:, 2] = np.maximum(positions[:, 2], self.region.lowest_z_m(genes[:, :2]))
        return positions


@dataclass(frozen=True)
class EvolutionConfig:
    """Evolutionary-algorithm settings; defaults are the paper's."""

    population: int = 50
    """Individuals per generation."""
    generations: int = 20
    """Generations after the random initial one."""
    tournament_size: int = 3
    """Selection: the best of this many random individuals, repeated to refill the population."""
    crossover_prob: float = 0.8
    """Probability that a consecutive pair of offspring undergoes two-point crossover."""
    mutation_prob: float = 0.2
    """Probability that an offspring undergoes Gaussian mutation."""
    mutation_gene_prob: float = 1.0
    """Within a mutated offspring, probability that each gene is perturbed."""
    mutation_sigma_fraction: float = 0.05
    """Standard deviation of the mutation as a fraction of each gene's range: with a 30 m area,
    the default 20 m altitude band, 70 degree pitch range and 360 degree yaw that is 1.5 m, 1 m,
    3.5 degrees and 18 degrees: small steps that fine-tune good poses, as the paper intends.
    (The paper's unit-variance mutation does not state its units.) Chosen over 0.1 and 0.2 and
    per-gene probabilities 0.2 and 0.5 by the worst case over 8 seeds on the test toy scene."""

    def __post_init__(self) -> None:
        for name, minimum in (("population", 2), ("generations", 0), ("tournament_size", 1)):
            check_integer(name, getattr(self, name), minimum)
        for name in ("crossover_prob", "mutation_prob", "mutation_gene_prob"):
            check_number(name, getattr(self, name), 0.0, 1.0)
        check_number("mutation_sigma_fraction", self.mutation_sigma_fraction, 0.0, low_open=True)

    @property
    def max_evaluations(self) -> int:
        """Upper bound on objective evaluations of one search."""
        return self.population * (self.generations + 1)


@dataclass(frozen=True)
class GenerationStats:
    """Fitness of one generation's population."""

    generation: int
    max_fitness: float
    mean_fitness: float


@dataclass(frozen=True)
class SearchResult:
    """The best pose a search found."""

    genes: tuple[float, float, float, float, float]
    """(x_m, y_m, z_m, pitch_deg, yaw_deg) of the best individual ever evaluated."""
    fitness: float
    history: tuple[GenerationStats, ...]
    """One entry per generation, the initial random one first."""
    n_evaluations: int
    finalists: tuple[tuple[tuple[float, ...], float], ...] = ()
    """The best distinct (genes, fitness) ever evaluated, best first (``keep`` of them)."""


_DEAP_TYPES: tuple | None = None
_DEAP_TYPES_LOCK = threading.Lock()


def _deap_types():
    """DEAP's creator classes, created once (creator.create mutates a module-global namespace)."""
    global _DEAP_TYPES
    if _DEAP_TYPES is not None:  # every clone asks: no lock once made
        return _DEAP_TYPES
    # Two threads planning at once would otherwise both create the classes (DEAP warns, and
    # the first thread's individuals would be of a class replaced under them).
    with _DEAP_TYPES_LOCK:
        if _DEAP_TYPES is None:
            from deap import base, creator

            if not hasattr(creator, "NbvFitnessMax"):
                creator.create("NbvFitnessMax", base.Fitness, weights=(1.0,))
            if not hasattr(creator, "NbvIndividual"):
                creator.create("NbvIndividual", list, fitness=creator.NbvFitnessMax)
            _DEAP_TYPES = (creator.NbvIndividual,)
    return _DEAP_TYPES


def _clone(individual):
    """A copy of an individual (genes and fitness), as DEAP's default ``deepcopy`` makes, in a
    tenth of its time."""
    (individual_type,) = _deap_types()
    copy = individual_type(individual)
    if individual.fitness.valid:
        copy.fitness.values = individual.fitness.values
    return copy


def _vary(population: list, config: EvolutionConfig, sigma: list[float],
          draw: random.Random) -> list:
    """The next generation's offspring: DEAP's ``selTournament``, then ``varAnd`` with
    ``cxTwoPoint`` and ``mutGaussian`` (mean 0, ``sigma`` per gene), the same draws in the same
    order, from ``draw`` instead of the global ``random`` (see the module docstring).
    Offspring that crossover or mutation changed have no valid fitness."""
    chosen = [max([draw.choice(population) for _ in range(config.tournament_size)],
                  key=lambda ind: ind.fitness)
              for _ in range(len(population))]
    offspring = [_clone(ind) for ind in chosen]
    for i in range(1, len(offspring), 2):
        if draw.random() < config.crossover_prob:
            first, second = offspring[i - 1], offspring[i]
            size = min(len(first), len(second))
            start, stop = draw.randint(1, size), draw.randint(1, size - 1)
            if stop >= start:
                stop += 1
            else:
                start, stop = stop, start
            first[start:stop], second[start:stop] = second[start:stop], first[start:stop]
            del first.fitness.values, second.fitness.values
    for ind in offspring:
        if draw.random() < config.mutation_prob:
            for gene, spread in enumerate(sigma):
                if draw.random() < config.mutation_gene_prob:
                    ind[gene] += draw.gauss(0.0, spread)
            del ind.fitness.values
    return offspring


def evolve(objective: BatchObjective, bounds: SearchBounds, config: EvolutionConfig,
           rng: np.random.Generator,
           on_generation: Callable[[GenerationStats], None] | None = None,
           keep: int = 1) -> SearchResult:
    """Maximise ``objective`` over the pose box with the paper's evolutionary algorithm.

    Each generation's new individuals are scored in one ``objective`` call (which may spread
    them over threads). Tournament selection, two-point crossover and Gaussian mutation are
    DEAP's (:func:`_vary`), drawing from a generator of this search's own, seeded from ``rng``,
    so that one seed gives one result whatever else the process does. ``keep`` > 1 also
    returns that many of the best distinct individuals, for a caller that re-scores them with
    a more exact objective.
    """
    (individual_type,) = _deap_types()
    # Seeded as DEAP's global generator was (the draws of a search nothing disturbed are
    # unchanged), but private: see the module docstring.
    draw = random.Random(int(rng.integers(2**63)))
    sigma = ((bounds.upper - bounds.lower) * config.mutation_sigma_fraction).tolist()

    best_genes: np.ndarray | None = None
    best_fitness = -math.inf
    evaluations = 0
    history: list[GenerationStats] = []
    evaluated: dict[tuple[float, ...], float] = {}

    def score(individuals: list) -> None:
        nonlocal best_genes, best_fitness, evaluations
        if not individuals:
            return
        genes = bounds.repair(np.array([list(ind) for ind in individuals]))
        values = np.asarray(objective(genes), dtype=np.float64)
        if values.shape != (len(individuals),) or not np.all(np.isfinite(values)):
            raise ValueError("the objective must return one finite fitness per individual")
        evaluations += len(individuals)
        for ind, repaired, value in zip(individuals, genes, values, strict=True):
            ind[:] = repaired.tolist()
            ind.fitness.values = (float(value),)
            if keep > 1:
                evaluated[tuple(ind)] = float(value)
        top = int(np.argmax(values))
        if values[top] > best_fitness:
            best_fitness, best_genes = float(values[top]), genes[top].copy()

    def record(generation: int, population: list) -> None:
        values = np.array([ind.fitness.values[0] for ind in population])
        stats = GenerationStats(generation, float(values.max()), float(values.mean()))
        history.append(stats)
        if on_generation is not None:
            on_generation(stats)

    population = [individual_type(genes.tolist())
                  for genes in bounds.sample(config.population, rng)]
    score(population)
    record(0, population)
    for generation in range(1, config.generations + 1):
        offspring = _vary(population, config, sigma, draw)
        score([ind for ind in offspring if not ind.fitness.valid])
        population = offspring
        record(generation, population)

    assert best_genes is not None  # the initial population is never empty
    finalists = sorted(evaluated.items(), key=lambda item: -item[1])[:keep] if keep > 1 else [
        (tuple(float(g) for g in best_genes), best_fitness)]
    return SearchResult(genes=tuple(float(g) for g in best_genes), fitness=best_fitness,
                        history=tuple(history), n_evaluations=evaluations,
                        finalists=tuple(finalists))
