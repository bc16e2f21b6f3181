"""The optimisers of quad_sim.tuning.optimizers on closed-form problems.

Each algorithm must find the minimum of the 5-D sphere and of a shifted 5-D
Rosenbrock function at a fixed seed and budget, within the tolerances of
:data:`SPHERE_TOL` / :data:`ROSENBROCK_TOL` (stated per algorithm: the
algorithms differ a lot on Rosenbrock's curved valley, and a test that hid
that would not say much). The 5-D sphere has its minimum at the centre of
the bounds, which is also the coordinate origin, and GWO and MSA move in
steps that shrink with the distance to the origin: so each algorithm must
also reach :data:`SHIFTED_TOL` on 10-D sphere, Rastrigin, Ackley and
Griewank with the minimum at a random point of U(-4, 4)^10 (bounds
[-5, 5]). Also: bounds with lower = upper in some dimensions,
identical seeds give identical runs, every evaluated point is inside the
bounds, the budget is counted exactly and never exceeded, a NaN objective
value counts as the worst, an interrupted run keeps its best so far, GWO's
leader update and the FPA switch rule are those of the authors' codes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_sim.tuning.optimizers import (ALGORITHMS, OptimizerError, StopSearch, de,
                                        hyperparameters, levy_steps, minimize)

DIM = 5
BOUNDS = np.array([[-5.0, 5.0]] * DIM)
SEED = 0
SPHERE_BUDGET = 10_000
ROSENBROCK_BUDGET = 40_000
#: Minimum of the shifted Rosenbrock function (inside the bounds, off-centre,
#: so that a bias toward the centre of the box does not help).
SHIFT = np.array([1.5, -0.7, 2.1, 0.3, -1.2])

#: (max f, max |x - x*|_inf) at SEED and SPHERE_BUDGET.
SPHERE_TOL = {name: (1e-3, 0.05) for name in ALGORITHMS}
#: (max f, max |x - x*|_inf) at SEED and ROSENBROCK_BUDGET; measured f (|dx|) at
#: seed 0: abc 0.0043 (0.054), gwo 0.0049 (0.12), cs 4.6e-5 (0.0066), msa 0.0088
#: (0.16), mfpa 1.8e-20 (1.5e-10), de 4.1e-29 (7.3e-15).
ROSENBROCK_TOL = {
    'abc': (0.05, 0.3),
    'gwo': (2.0, 1.5),
    'cs': (1e-3, 0.05),
    'msa': (0.05, 0.5),
    'mfpa': (0.1, 0.5),
    'de': (1e-8, 1e-4),
}


#: The shifted problems: 10-D, bounds [-5, 5], the minimum (0) at SHIFT10, the
#: point bench/bench_optimizers.py draws for its seed 0 (its ``shift_of(0, 10)``),
#: so that the cross-check's seed-0 runs are these tests' runs.
SHIFT_DIM = 10
SHIFT_BOUNDS = np.array([[-5.0, 5.0]] * SHIFT_DIM)
SHIFT10 = np.random.default_rng([7919, 0]).uniform(-4.0, 4.0, SHIFT_DIM)
SHIFT_BUDGET = 20_000
#: Max best f at SEED and SHIFT_BUDGET: twice the larger of the median over
#: seeds 0-9 (bench/bench_optimizers.py, every seed with its own shift) and
#: the value at SEED, rounded up to one digit. Loose where an algorithm is
#: weak on a function (GWO, MSA and CS on Rastrigin; MSA on Ackley): the
#: figure says how weak. Measured medians (seed-0 values) in the comments.
SHIFTED_TOL = {
    #       sphere  rastrigin ackley griewank
    'abc': (2e-21, 2e-12, 2e-10, 2e-2),
    'gwo': (0.5, 30.0, 3.0, 6e-2),
    'cs': (2e-6, 40.0, 6e-2, 5e-2),
    'msa': (4e-5, 50.0, 6.0, 0.6),
    'mfpa': (2e-9, 40.0, 2e-4, 3e-2),
    'de': (9e-31, 9.0, 2e-14, 3e-2),
}
# Medians (seed-0 values), sphere / rastrigin / ackley / griewank:
# abc   1.9e-22 (5.2e-22)  7.3e-13 (5.7e-14)  5.1e-11 (8.4e-11)  0.007 (6.3e-13)
# gwo   0.097 (0.25)       11 (9.1)           0.17 (1.2)         0.028 (0.012)
# cs    9.4e-7 (9.6e-7)    16 (15)            0.017 (0.029)      0.018 (0.025)
# msa   6.1e-6 (1.6e-5)    19 (21)            2.7 (2.0)          0.032 (0.27)
# mfpa  7.6e-11 (6.2e-10)  15 (17)            6.8e-5 (7.5e-5)    0.013 (2.3e-7)
# de    4.3e-31 (3.5e-31)  4.5 (4.0)          4.0e-15 (7.5e-15)  0.012 (0.0074)

#: Max best f - minimum, partly fixed 10-D shifted sphere, budget 10,000, SEED:
#: twice the larger of the median over seeds 0-9 and the seed-0 value, as above.
PARTLY_FIXED_TOL = {
    'abc': 2e-10,    # 1.6e-11 (5.9e-11)
    'gwo': 0.2,      # 0.075 (0.010)
    'cs': 2e-3,      # 5.3e-4 (1.8e-4)
    'msa': 2e-5,     # 5.8e-6 (2.9e-6)
    'mfpa': 2e-6,    # 7.3e-7 (6.7e-7)
    'de': 9e-15,     # 1.1e-15 (4.2e-15)
}


def shifted(name: str):
    """Sphere, Rastrigin, Ackley or Griewank with its minimum 0 at SHIFT10; x (n, d)."""
    def fn(x: np.ndarray) -> np.ndarray:
        z = x - SHIFT10
        d = z.shape[1]
        if name == 'sphere':
            return np.sum(z * z, axis=1)
        if name == 'rastrigin':
            return 10.0 * d + np.sum(z * z - 10.0 * np.cos(2.0 * math.pi * z), axis=1)
        if name == 'ackley':
            return (-20.0 * np.exp(-0.2 * np.sqrt(np.sum(z * z, axis=1) / d))
                    - np.exp(np.sum(np.cos(2.0 * math.pi * z), axis=1) / d) + 20.0 + math.e)
        i = np.sqrt(np.arange(1, d + 1))
        return 1.0 + np.sum(z * z, axis=1) / 4000.0 - np.prod(np.cos(z / i), axis=1)
    return fn


def sphere(x: np.ndarray) -> np.ndarray:
    """sum x_i^2, minimum 0 at 0; x (n, d)."""
    return np.sum(x * x, axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    """Rosenbrock shifted so that its minimum 0 is at SHIFT; x (n, d)."""
    z = x - SHIFT + 1.0
    return np.sum(100.0 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (z[:, :-1] - 1.0) ** 2, axis=1)


@pytest.mark.parametrize('name', ALGORITHMS)
def test_finds_sphere_minimum(name):
    r = minimize(name, sphere, BOUNDS, SPHERE_BUDGET, SEED)
    f_tol, x_tol = SPHERE_TOL[name]
    assert r.best_f <= f_tol, f'{name}: sphere best {r.best_f:.3g} > {f_tol:g}'
    assert np.max(np.abs(r.best_x)) <= x_tol, f'{name}: |x*| {np.max(np.abs(r.best_x)):.3g}'
    assert r.best_f == pytest.approx(float(sphere(r.best_x[None])[0]), rel=0, abs=0)


@pytest.mark.parametrize('name', ALGORITHMS)
def test_finds_shifted_rosenbrock_minimum(name):
    r = minimize(name, rosenbrock, BOUNDS, ROSENBROCK_BUDGET, SEED)
    f_tol, x_tol = ROSENBROCK_TOL[name]
    dx = float(np.max(np.abs(r.best_x - SHIFT)))
    print(f'{name}: Rosenbrock best {r.best_f:.3g}, |x - x*| {dx:.3g}, {r.evaluations} evals')
    assert r.best_f <= f_tol, f'{name}: Rosenbrock best {r.best_f:.3g} > {f_tol:g}'
    assert dx <= x_tol, f'{name}: |x - x*| = {dx:.3g} > {x_tol:g}'


@pytest.mark.parametrize('function', ('sphere', 'rastrigin', 'ackley', 'griewank'))
@pytest.mark.parametrize('name', ALGORITHMS)
def test_finds_shifted_minimum_10d(name, function):
    r = minimize(name, shifted(function), SHIFT_BOUNDS, SHIFT_BUDGET, SEED)
    tol = SHIFTED_TOL[name][('sphere', 'rastrigin', 'ackley', 'griewank').index(function)]
    print(f'{name}: shifted {function} best {r.best_f:.3g} (max {tol:g})')
    assert r.evaluations == SHIFT_BUDGET or name == 'de'
    assert r.best_f <= tol, f'{name}: shifted {function} best {r.best_f:.3g} > {tol:g}'


def test_de_with_a_fixed_dimension():
    # scipy's Latin hypercube scaling rejects lower == upper; the run must not.
    r = de(lambda x: np.sum((x - [0.3, 5.0]) ** 2, axis=1), [[0.0, 1.0], [5.0, 5.0]], 500, 0)
    assert r.best_x[1] == 5.0
    assert abs(r.best_x[0] - 0.3) < 1e-3 and r.best_f < 1e-6


@pytest.mark.parametrize('name', ALGORITHMS)
def test_partly_fixed_bounds(name):
    # Two of ten gains pinned (lower = upper, one of them at 0): those coordinates
    # are never moved, and the free ones still find the shifted sphere's minimum.
    bounds = SHIFT_BOUNDS.copy()
    bounds[3] = [1.5, 1.5]
    bounds[7] = [0.0, 0.0]
    fixed = (SHIFT10[3] - 1.5) ** 2 + SHIFT10[7] ** 2      # the constrained minimum
    rec = Recorder(shifted('sphere'), bounds)
    r = minimize(name, rec, bounds, 10_000, SEED)
    pts = rec.points
    assert np.all(pts[:, 3] == 1.5) and np.all(pts[:, 7] == 0.0)
    assert len(pts) == r.evaluations <= 10_000
    free = np.r_[0:3, 4:7, 8:10]
    excess = float(np.sum((r.best_x[free] - SHIFT10[free]) ** 2))   # best f - the minimum
    print(f'{name}: partly fixed sphere, best f - minimum {excess:.3g}')
    assert r.best_f == pytest.approx(fixed + excess, rel=1e-12)
    assert excess <= PARTLY_FIXED_TOL[name], f'{name}: {excess:.3g} above the minimum'


def test_gwo_leaders_follow_the_authors_rule():
    # Mirjalili's code: a better wolf replaces alpha alone (no demotion of the
    # old alpha to beta); beta and delta take wolves between the leaders.
    from quad_sim.tuning.optimizers import _update_leaders
    x = np.arange(5.0)[:, None]
    leaders = _update_leaders([(math.inf, None)] * 3, np.array([5.0, 3.0, 4.0, 1.0, 3.0]), x)
    assert [s for s, _ in leaders] == [1.0, 3.0, math.inf]     # the 3 best: 1, 3, 3
    assert leaders[0][1][0] == 3.0 and leaders[1][1][0] == 4.0 and leaders[2][1] is None
    leaders = _update_leaders(leaders, np.array([2.0, 6.0, 0.5, 4.5]), x[:4])
    assert [s for s, _ in leaders] == [0.5, 2.0, 4.5]
    assert [p[0] for _, p in leaders] == [2.0, 0.0, 3.0]


def test_mfpa_global_pollination_when_rand_above_p():
    # Yang's FPA code takes the global (Levy) step when rand > p: with p = 0.8,
    # 20 % of the flowers. levy_scale = 0 makes a global step leave the flower
    # where it is, so the unchanged rows of the first pollination are the global ones.
    n = 2000
    rec = Recorder(sphere, BOUNDS)
    minimize('mfpa', rec, BOUNDS, 2 * n, SEED, flowers=n, elites=0, levy_scale=0.0)
    first, pollinated = rec.batches
    global_share = float(np.mean(np.all(first == pollinated, axis=1)))
    assert abs(global_share - 0.2) < 0.03, f'global pollination share {global_share:.3f}'


@pytest.mark.parametrize('name', ALGORITHMS)
def test_identical_seeds_identical_runs(name):
    a = minimize(name, rosenbrock, BOUNDS, 1500, 7)
    b = minimize(name, rosenbrock, BOUNDS, 1500, 7)
    c = minimize(name, rosenbrock, BOUNDS, 1500, 8)
    assert np.array_equal(a.best_x, b.best_x) and a.best_f == b.best_f
    assert np.array_equal(a.history, b.history)
    assert not np.array_equal(a.best_x, c.best_x), f'{name}: seed has no effect'


class Recorder:
    """Objective wrapper that records every batch it is asked to evaluate."""

    def __init__(self, fn, bounds):
        self.fn, self.bounds, self.batches = fn, np.asarray(bounds), []

    def __call__(self, x):
        self.batches.append(np.array(x))
        return self.fn(x)

    @property
    def points(self) -> np.ndarray:
        return np.vstack(self.batches)


@pytest.mark.parametrize('name', ALGORITHMS)
def test_bounds_respected_and_budget_exact(name):
    # The unconstrained minimum (0) is outside the box: the search presses on a corner.
    bounds = np.array([[1.0, 3.0], [-4.0, -2.0], [0.5, 0.5001], [-1.0, 2.0], [2.0, 9.0]])
    budget = 997                       # not a multiple of any population size
    rec = Recorder(sphere, bounds)
    r = minimize(name, rec, bounds, budget, 3)
    pts = rec.points
    assert np.all(pts >= bounds[:, 0]) and np.all(pts <= bounds[:, 1]), \
        f'{name}: evaluated a point outside the bounds'
    assert len(pts) == r.evaluations <= budget
    if name != 'de':                   # scipy may stop early once its population has collapsed
        assert r.evaluations == budget, f'{name}: used {r.evaluations} of {budget}'
    assert r.history[-1, 0] == r.evaluations
    assert np.all(np.diff(r.history[:, 1]) <= 0.0), 'best-so-far must not increase'
    corner = np.clip(np.zeros(DIM), bounds[:, 0], bounds[:, 1])
    assert np.max(np.abs(r.best_x - corner)) < 0.3, f'{name}: best {r.best_x} vs {corner}'


@pytest.mark.parametrize('name', ALGORITHMS)
def test_nan_is_the_worst_value(name):
    # NaN on the half-space x0 < 0, which holds the unconstrained minimum's
    # neighbourhood: treated as the worst, the best must be a finite point with x0 >= 0.
    def partly_nan(x):
        f = rosenbrock(x)
        return np.where(x[:, 0] < 1.0, np.nan, f)

    r = minimize(name, partly_nan, BOUNDS, 3000, 5)
    assert math.isfinite(r.best_f)
    assert r.best_x[0] >= 1.0
    assert np.all(np.isfinite(r.history[:, 1]))
    assert r.best_f == float(rosenbrock(r.best_x[None])[0])


@pytest.mark.parametrize('name', ALGORITHMS)
def test_all_nan_objective_ends_cleanly(name):
    r = minimize(name, lambda x: np.full(len(x), np.nan), BOUNDS, 300, 1)
    assert r.best_f == math.inf and r.evaluations <= 300
    assert np.all((r.best_x >= BOUNDS[:, 0]) & (r.best_x <= BOUNDS[:, 1]))


@pytest.mark.parametrize('name', ALGORITHMS)
def test_stop_keeps_best_so_far(name):
    seen = []

    def callback(progress):
        seen.append(progress.best_f)
        if progress.evaluations >= 200:
            raise StopSearch

    r = minimize(name, sphere, BOUNDS, 5000, 2, callback)
    assert r.interrupted
    assert 200 <= r.evaluations < 5000
    assert r.best_f == min(seen) == float(sphere(r.best_x[None])[0])


def test_keyboard_interrupt_keeps_best_so_far():
    calls = []

    def objective(x):
        calls.append(len(x))
        if len(calls) == 4:
            raise KeyboardInterrupt
        return sphere(x)

    r = minimize('gwo', objective, BOUNDS, 5000, 0)
    assert r.interrupted and r.evaluations == sum(calls[:3])
    assert math.isfinite(r.best_f)


def test_rejects_bad_arguments():
    with pytest.raises(OptimizerError, match='unknown algorithm'):
        minimize('pso', sphere, BOUNDS, 100, 0)
    with pytest.raises(OptimizerError, match='lower'):
        minimize('abc', sphere, [[1.0, 0.0]], 100, 0)
    with pytest.raises(OptimizerError, match='budget'):
        minimize('abc', sphere, BOUNDS, 0, 0)
    with pytest.raises(OptimizerError, match='seed'):
        minimize('abc', sphere, BOUNDS, 100, -1)
    with pytest.raises(OptimizerError, match='pa'):
        minimize('cs', sphere, BOUNDS, 100, 0, pa=1.5)


def test_hyperparameters_listed_with_defaults():
    assert hyperparameters('cs') == {'nests': 25, 'pa': 0.25, 'step_scale': 0.01, 'beta': 1.5}
    assert 'pathfinders' in hyperparameters('msa')
    assert set(hyperparameters('abc')) == {'food_sources', 'limit'}


def test_levy_steps_are_heavy_tailed():
    # Mantegna's algorithm with beta = 1.5: symmetric, with far more large steps
    # than a Gaussian of the same median absolute step.
    s = levy_steps(np.random.default_rng(0), 1.5, 200_000)
    med = np.median(np.abs(s))
    assert abs(np.median(s)) < 0.02 * med
    gaussian_tail = 2.0 * (1.0 - 0.5 * (1.0 + math.erf(10.0 * 0.6745 / math.sqrt(2.0))))
    assert np.mean(np.abs(s) > 10.0 * med) > 1000.0 * gaussian_tail
