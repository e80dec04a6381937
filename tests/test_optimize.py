import itertools

import numpy as np
import pytest
from conftest import toy_forest

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.greedy_state import GreedyState
from nbvplan.optimize import EvolutionConfig, SearchBounds, evolve
from nbvplan.planner import PlannerConfig, default_bounds

BOUNDS = SearchBounds(x_m=(0, 10), y_m=(-5, 5), z_m=(20, 30), pitch_deg=(-90, -10))


def test_repair_clips_and_wraps_yaw():
    genes = np.array([[-1, 6, 40, 10, 370.0], [5, 0, 25, -50, -30.0]])
    repaired = BOUNDS.repair(genes)
    np.testing.assert_allclose(repaired, [[0, 5, 30, -10, 10], [5, 0, 25, -50, 330]])


def test_sample_is_inside_bounds():
    sample = BOUNDS.sample(1000, np.random.default_rng(0))
    assert np.all(sample >= BOUNDS.lower) and np.all(sample <= BOUNDS.upper)


def smooth_peak(genes):
    """A unimodal test function with its maximum 1.0 at (7, -2, 24, -45, 300)."""
    target = np.array([7, -2, 24, -45, 300.0])
    scale = np.array([10, 10, 10, 80, 360.0])
    yaw_gap = np.abs((genes[:, 4] - target[4] + 180) % 360 - 180)
    d = (genes[:, :4] - target[:4]) / scale[:4]
    return np.exp(-4 * ((d * d).sum(axis=1) + (yaw_gap / scale[4]) ** 2))


def test_evolve_finds_a_smooth_peak_and_records_history():
    result = evolve(smooth_peak, BOUNDS, EvolutionConfig(), np.random.default_rng(3))
    assert result.fitness > 0.97
    assert len(result.history) == 21
    maxima = [g.max_fitness for g in result.history]
    assert maxima[-1] > maxima[0]
    assert all(g.mean_fitness <= g.max_fitness for g in result.history)
    assert 50 < result.n_evaluations <= EvolutionConfig().max_evaluations


def test_evolve_is_deterministic_per_seed():
    a = evolve(smooth_peak, BOUNDS, EvolutionConfig(generations=5), np.random.default_rng(7))
    b = evolve(smooth_peak, BOUNDS, EvolutionConfig(generations=5), np.random.default_rng(7))
    c = evolve(smooth_peak, BOUNDS, EvolutionConfig(generations=5), np.random.default_rng(8))
    assert a == b
    assert a.genes != c.genes


@pytest.mark.parametrize("fitness", ["visibility", "geometry"])
def test_ea_reaches_the_dense_grid_optimum_on_a_toy_scene(fitness):
    scene = toy_forest()
    k = Intrinsics.from_hfov(160, 120, 70.0)
    initial = [Camera((x, y, 15.0), -90, 0, k) for x, y in [(5, 5), (15, 5), (5, 15), (15, 15)]]
    bounds = default_bounds(scene, z_range_m=(6.0, 16.0))
    state = GreedyState(scene, initial, PlannerConfig(fitness=fitness), "all")

    def objective(genes):
        return state.score_poses([Camera(g[:3], g[3], g[4], k) for g in genes])

    grid = np.array(list(itertools.product(np.linspace(0, 20, 7), np.linspace(0, 20, 7),
                                           np.linspace(6, 16, 3), np.linspace(-90, -20, 5),
                                           np.arange(0, 360, 45.0))))
    grid_best = objective(grid).max()
    # The EA is stochastic: the typical run must be within 2 %, and no run far off.
    ratios = [evolve(objective, bounds, EvolutionConfig(), np.random.default_rng(seed)).fitness
              / grid_best for seed in range(5)]
    assert np.median(ratios) >= 0.98
    assert min(ratios) >= 0.93


@pytest.mark.parametrize("kwargs", [dict(population=1), dict(generations=-1),
                                    dict(crossover_prob=1.5), dict(mutation_sigma_fraction=0),
                                    dict(population=True)])
def test_bad_evolution_config(kwargs):
    with pytest.raises(InputError):
        EvolutionConfig(**kwargs)


def test_bad_bounds():
    with pytest.raises(InputError, match="z_m"):
        SearchBounds(x_m=(0, 1), y_m=(0, 1), z_m=(5, 1))
    with pytest.raises(InputError, match="pitch_deg"):
        SearchBounds(x_m=(0, 1), y_m=(0, 1), z_m=(1, 5), pitch_deg=(-100, 0))


def test_evolve_ignores_draws_from_the_global_random_by_others():
    # Another thread of the process may draw from the stdlib's global generator while a search
    # runs: a Dask worker's event loop does (dask.sizeof samples each heartbeat's dicts with
    # random.sample), and a study run on that worker then planned other views than the same
    # run elsewhere. Here the objective stands in for that thread, drawing between the search's
    # own draws; the search must not notice.
    import random

    def disturbed(genes):
        random.random()
        return smooth_peak(genes)

    config = EvolutionConfig(population=8, generations=5)
    quiet = evolve(smooth_peak, BOUNDS, config, np.random.default_rng(7))
    assert evolve(disturbed, BOUNDS, config, np.random.default_rng(7)) == quiet
