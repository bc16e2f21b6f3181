"""Population metaheuristics for bound-constrained minimisation, one interface. Pure.

Every algorithm is a function with the same signature::

    result = abc(objective_batch, bounds, budget, seed, callback=None, **params)

``objective_batch`` maps an ``(n, d)`` array of candidates to ``(n,)``
objective values (the whole population is evaluated in one call, so a
vectorised objective pays its overhead once per batch). ``bounds`` is a
``(d, 2)`` array of ``[lower, upper]``; ``budget`` is the number of
objective evaluations (single candidates), which is counted exactly and
never exceeded: the batch that would overrun it is cut short, and the
candidates left out count as the worst. ``seed`` seeds one
``numpy.random.Generator`` (PCG64), so a run is reproducible bit for bit.

Rules shared by all algorithms (enforced by :class:`BudgetedObjective`):

* a NaN objective value is the worst value (``+inf``);
* every evaluated candidate lies within the bounds (each algorithm clips its
  moves to the bounds, as the cited codes do; the evaluator checks it);
* ``callback(progress)`` is called after every batch with a
  :class:`Progress`; raising :class:`StopSearch` from it (or a
  ``KeyboardInterrupt`` anywhere) ends the run with the best so far
  (``Result.interrupted``).

The algorithms are the published ones, in the form of their authors'
reference codes where those exist; where a paper's algorithm is sequential
(a candidate is accepted before the next is generated), the batch version
generates a phase's candidates from the same population and accepts them
in order, which the docstrings state. Where this code departs from the
reference code, or the code from its paper, the docstring says so, and why.

Where the minimum sits matters to two of them. ABC, CS, MFPA and DE move by
differences of population members (and Levy steps scaled by them), so a run
on a translated problem is the same run translated. GWO and MSA, as their
authors' codes do, take steps scaled by the distance of the leaders from the
coordinate *origin* (not from the centre of the bounds): they converge on a
minimum at the origin much faster than on one elsewhere, and a test with the
minimum at 0 flatters them (their docstrings give the measured numbers;
``bench/bench_optimizers.py`` separates origin from centre). In the tuner
the origin is the point of all gains zero, at or below every lower bound
(gains are >= 0): these two are drawn towards low gains.

Algorithms (``ALGORITHMS``): ``abc``, ``gwo``, ``cs``, ``msa``, ``mfpa``
(in-house), ``de`` (``scipy.optimize.differential_evolution``, the baseline).
"""

from __future__ import annotations

import inspect
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import numpy as np

ObjectiveBatch = Callable[[np.ndarray], np.ndarray]


class OptimizerError(ValueError):
    """Bad bounds, budget, seed or algorithm parameter."""


class BoundsViolation(RuntimeError):
    """An algorithm asked to evaluate a point outside the bounds (a bug)."""


class StopSearch(Exception):
    """Raised by a callback to end the search early with the best so far."""


@dataclass(frozen=True)
class Progress:
    """State after one evaluated batch.

    Attributes
    ----------
    algorithm : str
    evaluations : int
        Objective evaluations so far.
    budget : int
    best_f : float
        Best objective value so far (``inf`` before the first finite one).
    best_x : (d,) ndarray or None
    elapsed_s : float, s
        Wall time since the start of the run.
    """

    algorithm: str
    evaluations: int
    budget: int
    best_f: float
    best_x: Optional[np.ndarray]
    elapsed_s: float


@dataclass(frozen=True)
class Result:
    """Outcome of one run.

    Attributes
    ----------
    algorithm : str
    best_x : (d,) ndarray
        Best evaluated candidate.
    best_f : float
        Its objective value.
    evaluations : int
        Objective evaluations used (<= budget).
    history : (k, 2) ndarray
        ``(evaluations, best_f)`` after each batch (the convergence curve).
    seed : int
    wall_time_s : float, s
    interrupted : bool
        True if the run was stopped early (Ctrl-C or :class:`StopSearch`).
    """

    algorithm: str
    best_x: np.ndarray
    best_f: float
    evaluations: int
    history: np.ndarray
    seed: int
    wall_time_s: float
    interrupted: bool = False


def _check_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    b = np.asarray(bounds, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise OptimizerError(f'bounds must have shape (d, 2), got {b.shape}')
    if not np.all(np.isfinite(b)):
        raise OptimizerError('bounds must be finite')
    if np.any(b[:, 0] > b[:, 1]):
        bad = int(np.flatnonzero(b[:, 0] > b[:, 1])[0])
        raise OptimizerError(f'bounds[{bad}]: lower {b[bad, 0]} > upper {b[bad, 1]}')
    return b[:, 0].copy(), b[:, 1].copy()


@dataclass
class BudgetedObjective:
    """The objective as every algorithm sees it: counted, bounded, NaN-safe.

    Calling it with an ``(n, d)`` array evaluates at most the remaining
    budget (the first rows); the rows left out get ``+inf``. NaN values
    become ``+inf``. The best evaluated point and the convergence history
    are kept here, so an interrupted run still has them.
    """

    fn: ObjectiveBatch
    lower: np.ndarray
    upper: np.ndarray
    budget: int
    algorithm: str
    callback: Optional[Callable[[Progress], None]] = None
    evaluations: int = 0
    best_f: float = math.inf
    best_x: Optional[np.ndarray] = None
    history: list = field(default_factory=list)
    start_s: float = field(default_factory=time.perf_counter)

    @property
    def remaining(self) -> int:
        """Evaluations left."""
        return self.budget - self.evaluations

    @property
    def exhausted(self) -> bool:
        """No evaluation left."""
        return self.evaluations >= self.budget

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        n = x.shape[0]
        out = np.full(n, math.inf)
        take = min(n, self.remaining)
        if take <= 0:
            return out
        xs = x[:take]
        # Round-off from rescaling (scipy's DE) is clipped; anything larger is a bug.
        slack = 1e-9 * (self.upper - self.lower + 1.0)
        if np.any(xs < self.lower - slack) or np.any(xs > self.upper + slack):
            raise BoundsViolation(f'{self.algorithm}: candidate outside the bounds')
        xs = np.clip(xs, self.lower, self.upper)
        values = np.asarray(self.fn(xs), dtype=float).reshape(-1)
        if values.shape != (take,):
            raise OptimizerError(f'objective returned shape {values.shape} for {take} candidates')
        values = np.where(np.isnan(values), math.inf, values)
        out[:take] = values
        self.evaluations += take
        i = int(np.argmin(values))
        if values[i] < self.best_f or self.best_x is None:
            self.best_f = float(values[i])
            self.best_x = xs[i].copy()
        self.history.append((self.evaluations, self.best_f))
        if self.callback is not None:
            self.callback(Progress(self.algorithm, self.evaluations, self.budget, self.best_f,
                                   self.best_x, time.perf_counter() - self.start_s))
        return out

    def result(self, seed: int, interrupted: bool) -> Result:
        """Package the best so far."""
        if self.best_x is None:
            best_x = 0.5 * (self.lower + self.upper)
        else:
            best_x = self.best_x
        history = np.array(self.history, dtype=float).reshape(-1, 2)
        return Result(self.algorithm, best_x.copy(), self.best_f, self.evaluations, history,
                      seed, time.perf_counter() - self.start_s, interrupted)


def _run(name: str, body, objective_batch: ObjectiveBatch, bounds, budget: int, seed: int,
         callback, params: dict) -> Result:
    lower, upper = _check_bounds(bounds)
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise OptimizerError(f'budget must be a positive integer, got {budget!r}')
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptimizerError(f'seed must be a non-negative integer, got {seed!r}')
    ev = BudgetedObjective(objective_batch, lower, upper, int(budget), name, callback)
    rng = np.random.default_rng(int(seed))
    interrupted = False
    try:
        body(ev, rng, lower, upper, **params)
    except (KeyboardInterrupt, StopSearch):
        interrupted = True
    return ev.result(int(seed), interrupted)


def _uniform(rng, lower, upper, n: int) -> np.ndarray:
    return lower + rng.random((n, lower.size)) * (upper - lower)


def _need_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise OptimizerError(f'{name} must be an integer >= {minimum}, got {value!r}')
    return int(value)


def _need_float(name: str, value, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not low <= float(value) <= high:
        raise OptimizerError(f'{name} must be a number in [{low}, {high}], got {value!r}')
    return float(value)


def levy_steps(rng, beta: float, shape) -> np.ndarray:
    """Levy-stable steps by Mantegna's algorithm (Mantegna 1994, Phys. Rev. E 49).

    ``u / |v|^(1/beta)`` with ``u ~ N(0, sigma_u^2)``, ``v ~ N(0, 1)`` and
    ``sigma_u = [Gamma(1 + beta) sin(pi beta / 2) /
    (Gamma((1 + beta) / 2) beta 2^((beta - 1) / 2))]^(1 / beta)``.
    """
    sigma = (math.gamma(1.0 + beta) * math.sin(math.pi * beta / 2.0)
             / (math.gamma((1.0 + beta) / 2.0) * beta * 2.0 ** ((beta - 1.0) / 2.0))
             ) ** (1.0 / beta)
    u = rng.standard_normal(shape) * sigma
    v = rng.standard_normal(shape)
    return u / np.abs(v) ** (1.0 / beta)


def _fitness(f: np.ndarray) -> np.ndarray:
    # Karaboga's fitness of a cost: 1 / (1 + f) for f >= 0, 1 + |f| otherwise; inf -> 0.
    with np.errstate(divide='ignore', over='ignore'):
        return np.where(f >= 0.0, 1.0 / (1.0 + np.abs(f)), 1.0 + np.abs(f))


def _roulette(rng, weights: np.ndarray, size: int) -> np.ndarray:
    total = float(np.sum(weights))
    if not (total > 0.0 and math.isfinite(total)):
        return rng.integers(0, weights.size, size)
    return rng.choice(weights.size, size=size, p=weights / total)


# --------------------------------------------------------------------------
# Artificial Bee Colony
# --------------------------------------------------------------------------

def _abc_body(ev, rng, lower, upper, food_sources: int = 20, limit: Optional[int] = None):
    sn = _need_int('food_sources', food_sources, 2)
    d = lower.size
    limit = sn * d if limit is None else _need_int('limit', limit, 1)
    x = _uniform(rng, lower, upper, sn)
    f = ev(x)
    trials = np.zeros(sn, dtype=int)

    def neighbours(src: np.ndarray) -> np.ndarray:
        # v_ij = x_ij + phi_ij (x_ij - x_kj): one random j, partner k != i, phi in [-1, 1].
        m = src.size
        j = rng.integers(0, d, m)
        k = rng.integers(0, sn - 1, m)
        k = np.where(k >= src, k + 1, k)
        phi = rng.uniform(-1.0, 1.0, m)
        v = x[src].copy()
        rows = np.arange(m)
        v[rows, j] = x[src, j] + phi * (x[src, j] - x[k, j])
        return np.clip(v, lower, upper)

    def accept(src: np.ndarray, v: np.ndarray, fv: np.ndarray) -> None:
        for row, i in enumerate(src):        # in order: a source may be hit twice
            if fv[row] < f[i]:
                x[i], f[i], trials[i] = v[row], fv[row], 0
            else:
                trials[i] += 1

    everyone = np.arange(sn)
    scout = None                 # a scout's new source, evaluated with the next batch
    while not ev.exhausted:
        v = neighbours(everyone)                      # employed bees
        if scout is None:
            fv = ev(v)
        else:
            both = ev(np.vstack((v, x[scout:scout + 1])))
            fv, f[scout] = both[:sn], both[sn]
            scout = None
        accept(everyone, v, fv)
        if ev.exhausted:
            break
        chosen = _roulette(rng, _fitness(f), sn)      # onlookers
        v = neighbours(chosen)
        accept(chosen, v, ev(v))
        worst = int(np.argmax(trials))                # one scout per cycle
        if trials[worst] > limit:
            scout = worst
            x[worst] = _uniform(rng, lower, upper, 1)[0]
            trials[worst] = 0


def abc(objective_batch: ObjectiveBatch, bounds, budget: int, seed: int,
        callback=None, **params) -> Result:
    """Artificial Bee Colony (Karaboga 2005; Karaboga and Basturk 2007).

    D. Karaboga, "An idea based on honey bee swarm for numerical
    optimization", Tech. Rep. TR06, Erciyes University, 2005; D. Karaboga and
    B. Basturk, "A powerful and efficient algorithm for numerical function
    optimization: artificial bee colony (ABC) algorithm", J. Global Optim.
    39:459-471, 2007.

    Parameters
    ----------
    objective_batch, bounds, budget, seed, callback
        See the module docstring.
    food_sources : int
        SN, the number of food sources = employed bees = onlooker bees
        (colony size 2 SN). Default 20.
    limit : int, optional
        Trials without improvement after which a source is abandoned to a
        scout; default ``SN * d`` (Karaboga and Basturk 2008).

    Notes
    -----
    One cycle: every employed bee tries ``v_ij = x_ij + phi (x_ij - x_kj)``
    on one random dimension j with a random partner k != i, phi ~ U[-1, 1],
    clipped to the bounds, greedy selection; SN onlookers pick sources with
    probability ``fit_i / sum(fit)`` (``fit = 1/(1 + f)``) and do the same;
    the source with the most trials, if over the limit, is replaced by a
    random one. Batch form: the onlookers' candidates are generated from the
    sources as they stand after the employed phase and accepted in order;
    a scout's new source is evaluated in the next employed batch (only its
    position is needed to generate that batch, so nothing changes).
    """
    return _run('abc', _abc_body, objective_batch, bounds, budget, seed, callback, params)


# --------------------------------------------------------------------------
# Grey Wolf Optimizer
# --------------------------------------------------------------------------

def _update_leaders(leaders: list, f: np.ndarray, x: np.ndarray) -> list:
    """Alpha, beta, delta after the wolves ``x`` (n, d) scored ``f``, in order.

    Mirjalili's rule (the authors' code): a wolf better than alpha replaces
    alpha only (the old alpha is not demoted to beta); one between alpha and
    beta replaces beta; one between beta and delta replaces delta.
    ``leaders`` is ``[(score, position or None)] * 3``.
    """
    (sa, pa), (sb, pb), (sd, pd) = leaders
    for fi, xi in zip(f.tolist(), x):
        if fi < sa:
            sa, pa = fi, xi.copy()
        if sa < fi < sb:
            sb, pb = fi, xi.copy()
        if sa < fi and sb < fi < sd:
            sd, pd = fi, xi.copy()
    return [(sa, pa), (sb, pb), (sd, pd)]


def _gwo_body(ev, rng, lower, upper, wolves: int = 30):
    n = _need_int('wolves', wolves, 3)
    d = lower.size
    iterations = max(1, -(-ev.budget // n))     # the last one may be cut by the budget
    x = _uniform(rng, lower, upper, n)
    leaders = [(math.inf, None)] * 3                 # (score, position): alpha, beta, delta
    for it in range(iterations):
        f = ev(x)
        leaders = _update_leaders(leaders, f, x)
        if ev.exhausted:
            break
        a = 2.0 - it * (2.0 / iterations)
        new = np.zeros_like(x)
        for score, pos in leaders:
            if pos is None:                          # not found yet (or no finite wolf)
                pos = leaders[0][1] if leaders[0][1] is not None else x[rng.integers(0, n)]
            r1 = rng.random((n, d))
            r2 = rng.random((n, d))
            big_a = 2.0 * a * r1 - a
            big_c = 2.0 * r2
            new += pos - big_a * np.abs(big_c * pos - x)
        x = np.clip(new / 3.0, lower, upper)


def gwo(objective_batch: ObjectiveBatch, bounds, budget: int, seed: int,
        callback=None, **params) -> Result:
    """Grey Wolf Optimizer (Mirjalili, Mirjalili and Lewis 2014).

    S. Mirjalili, S. M. Mirjalili, A. Lewis, "Grey Wolf Optimizer", Advances
    in Engineering Software 69:46-61, 2014 (Eq. 3.1-3.7).

    Parameters
    ----------
    objective_batch, bounds, budget, seed, callback
        See the module docstring.
    wolves : int
        Pack size (search agents). Default 30 (as in the paper). The run has
        ``ceil(budget / wolves)`` iterations (the last one may be cut short).

    Notes
    -----
    Each iteration: evaluate the pack; update alpha, beta and delta; ``a``
    falls linearly from 2 to 0 over the iterations; each wolf moves to the
    mean of ``X_l - A_l |C_l X_l - X|`` over the three leaders l, with
    ``A = 2 a r1 - a``, ``C = 2 r2`` (r1, r2 ~ U[0, 1] per dimension),
    clipped to the bounds (as the authors' code does).

    The leaders are updated as in the authors' code, wolf by wolf: a wolf
    better than alpha becomes alpha (the old alpha is *not* demoted to
    beta), one strictly between alpha and beta becomes beta, one strictly
    between beta and delta becomes delta; so beta and delta are not always
    the second and third best found. Measured against keeping the three best
    (10-D, 20,000 evaluations, 10 seeds, ``bench/bench_optimizers.py``):
    with the minimum at the origin Rastrigin is solved in 8 runs instead of
    5 and Griewank in 6 instead of 3; with the minimum at a random point the
    medians move both ways (Rastrigin 11 vs 13, Ackley 0.17 vs 0.48, sphere
    0.097 vs 0.017). One departure: the code starts the leaders at the
    origin, and a leader not found yet would pull the pack there; here it is
    replaced by alpha (by a random wolf before any finite value).

    Bias towards the origin (in the method, kept): once the pack is near a
    leader, ``|C X_l - X|`` is about ``|C - 1| |X_l|`` per dimension, so the
    steps shrink with the leader's distance from the coordinate origin, not
    from the minimum. At 5,000 evaluations the 10-D sphere reaches 5e-20
    (median) with its minimum at the origin, 2e-20 with the origin off the
    centre of the bounds, and 0.029 with the minimum at a random point of
    U(-4, 4)^10.
    """
    return _run('gwo', _gwo_body, objective_batch, bounds, budget, seed, callback, params)


# --------------------------------------------------------------------------
# Cuckoo Search
# --------------------------------------------------------------------------

def _cs_body(ev, rng, lower, upper, nests: int = 25, pa: float = 0.25,
             step_scale: float = 0.01, beta: float = 1.5):
    n = _need_int('nests', nests, 2)
    pa = _need_float('pa', pa, 0.0, 1.0)
    step_scale = _need_float('step_scale', step_scale, 0.0, math.inf)
    beta = _need_float('beta', beta, 0.3, 1.99)
    d = lower.size
    nest = _uniform(rng, lower, upper, n)
    f = ev(nest)

    def replace(new: np.ndarray) -> None:
        fn = ev(new)
        better = fn <= f                  # Yang's code accepts ties
        nest[better], f[better] = new[better], fn[better]

    while not ev.exhausted:
        best = nest[int(np.argmin(f))].copy()
        # Levy flights around each nest, scaled by its distance to the best.
        step = step_scale * levy_steps(rng, beta, (n, d)) * (nest - best)
        replace(np.clip(nest + step * rng.standard_normal((n, d)), lower, upper))
        if ev.exhausted:
            break
        # A fraction pa of the eggs is discovered: biased random walk.
        keep = rng.random((n, d)) > pa
        walk = rng.random() * (nest[rng.permutation(n)] - nest[rng.permutation(n)])
        replace(np.clip(nest + walk * keep, lower, upper))


def cs(objective_batch: ObjectiveBatch, bounds, budget: int, seed: int,
       callback=None, **params) -> Result:
    """Cuckoo Search via Levy flights (Yang and Deb 2009).

    X.-S. Yang, S. Deb, "Cuckoo search via Levy flights", Proc. World
    Congress on Nature & Biologically Inspired Computing (NaBIC 2009),
    IEEE, pp. 210-214; in the form of the authors' reference code
    (X.-S. Yang, S. Deb, "Engineering optimisation by cuckoo search", Int. J.
    Math. Modelling Num. Optimisation 1(4):330-343, 2010).

    Parameters
    ----------
    objective_batch, bounds, budget, seed, callback
        See the module docstring.
    nests : int
        Host nests n. Default 25.
    pa : float
        Discovery probability of an alien egg. Default 0.25.
    step_scale : float
        alpha of the Levy step ``alpha L (x - best)``. Default 0.01.
    beta : float
        Levy exponent (Mantegna). Default 1.5.

    Notes
    -----
    Each generation evaluates 2 n candidates: Levy flights
    ``x + alpha L (x - best) N(0, 1)``, then the discovery walk
    ``x + r (x_perm1 - x_perm2) H(u - pa)`` (r ~ U[0, 1] one scalar,
    u ~ U[0, 1] per component); each new egg replaces its nest if not worse.
    """
    return _run('cs', _cs_body, objective_batch, bounds, budget, seed, callback, params)


# --------------------------------------------------------------------------
# Moth Swarm Algorithm
# --------------------------------------------------------------------------

def _round_half_up(v: float) -> int:
    # MATLAB's round (the authors' code), not Python's round half to even.
    return int(math.floor(v + 0.5))


def _msa_body(ev, rng, lower, upper, moths: int = 50, pathfinders: Optional[int] = None,
              levy_scale: float = 0.01, beta: float = 1.5):
    n = _need_int('moths', moths, 8)
    nc = max(4, round(n / 5)) if pathfinders is None else _need_int('pathfinders', pathfinders, 4)
    if nc >= n - 1:
        raise OptimizerError(f'pathfinders ({nc}) must leave at least 2 of the {n} moths')
    d = lower.size
    iterations = max(1, -(-(ev.budget - n) // n))
    x = _uniform(rng, lower, upper, n)
    f = ev(x)
    order = np.argsort(f, kind='stable')
    x, f = x[order], f[order]
    for t in range(1, iterations + 1):
        if ev.exhausted:
            break
        prev_x, prev_f = x.copy(), f.copy()
        # 1. Reconnaissance: pathfinders (the nc best) by adaptive crossover with
        # Levy-mutated difference vectors on the dimensions of low dispersal.
        lights = x[:nc]
        with np.errstate(divide='ignore', invalid='ignore'):
            cv = np.std(lights, axis=0, ddof=1) / np.abs(np.mean(lights, axis=0))
        finite = np.isfinite(cv)
        # A zero mean makes cv undefined: such a dimension is not a crossover point.
        cross = (finite & (cv <= np.mean(cv[finite]))) if finite.any() else ~finite
        trial = lights.copy()
        steps = np.abs(levy_scale * levy_steps(rng, beta, (nc, 2, d)))
        for i in range(nc):
            others = rng.permutation(np.delete(np.arange(nc), i))
            if nc >= 6:
                r1, r2, r3, r4, r5 = others[:5]
                v = (lights[r1] + steps[i, 0] * (lights[r2] - lights[r3])
                     + steps[i, 1] * (lights[r4] - lights[r5]))
            else:
                r1, r2, r3 = others[:3]
                v = lights[r1] + steps[i, 0] * (lights[r2] - lights[r3])
            trial[i, cross] = v[cross]
        trial = np.clip(trial, lower, upper)
        ft = ev(trial)
        better = ft < f[:nc]
        x[:nc][better], f[:nc][better] = trial[better], ft[better]
        if ev.exhausted:
            break
        # Luminescence of the light sources -> probabilities for every moth.
        light_of = _roulette(rng, _fitness(f[:nc]), n)
        guide = x[:nc][light_of]
        # 2. Transverse orientation: prospectors spiral around their light source.
        nf = _round_half_up((n - nc) * (1.0 - t / iterations))
        a = -1.0 - t / iterations
        if nf > 0:
            idx = np.arange(nc, nc + nf)
            theta = (a - 1.0) * rng.random(nf) + 1.0           # in [a, 1]
            spiral = (np.exp(theta) * np.cos(2.0 * math.pi * theta))[:, None]
            x[idx] = np.clip(np.abs(guide[idx] - x[idx]) * spiral + guide[idx], lower, upper)
            f[idx] = ev(x[idx])
            if ev.exhausted:
                break
        best = x[int(np.argmin(f))].copy()
        # 3. Celestial navigation: onlookers, half Gaussian walks, half ALIM.
        start = nc + nf
        n_onlookers = n - start
        if n_onlookers > 0:
            n_gauss = _round_half_up(n_onlookers / 2)
            gauss = np.arange(start, start + n_gauss)
            alim = np.arange(start + n_gauss, n)
            if n_gauss:
                sigma = (math.log(t) / t) * np.abs(x[gauss] - best)
                eps = rng.standard_normal((n_gauss, 2))
                walk = (best + sigma * rng.standard_normal((n_gauss, d))
                        + (eps[:, :1] * best - eps[:, 1:] * x[gauss]))
                out = (walk < lower) | (walk > upper)
                if out.any():          # step around the previous position instead
                    r = rng.random((n_gauss, 2))
                    around = prev_x[gauss] + np.abs(r[:, :1] * prev_x[gauss]
                                                    - r[:, 1:] * best) \
                        * rng.standard_normal((n_gauss, d))
                    walk = np.where(out, around, walk)
                x[gauss] = walk
            if alim.size:
                g = t / iterations
                xa = x[alim]
                memory = 0.001 * rng.uniform(lower - xa, upper - xa)
                x[alim] = (xa + memory + 2.0 * g * rng.random((alim.size, d)) * (best - xa)
                           + (1.0 - g) * rng.random((alim.size, d)) * (guide[alim] - xa))
            x[start:] = np.clip(x[start:], lower, upper)
            f[start:] = ev(x[start:])
        # Survivors: the n best distinct objective values of old and new swarms.
        all_x = np.concatenate((x, prev_x))
        all_f = np.concatenate((f, prev_f))
        order = np.argsort(all_f, kind='stable')
        first = np.ones(order.size, dtype=bool)
        first[1:] = all_f[order][1:] != all_f[order][:-1]
        order = np.concatenate((order[first], order[~first]))[:n]
        x, f = all_x[order], all_f[order]


def msa(objective_batch: ObjectiveBatch, bounds, budget: int, seed: int,
        callback=None, **params) -> Result:
    """Moth Swarm Algorithm (Mohamed, Mohamed, El-Gaafary and Hemeida 2017).

    A.-A. A. Mohamed, Y. S. Mohamed, A. A. M. El-Gaafary, A. M. Hemeida,
    "Optimal power flow using moth swarm algorithm", Electric Power Systems
    Research 142:190-206, 2017. (Not Moth Search, Wang 2018, nor Moth-Flame
    Optimization, Mirjalili 2015.)

    Parameters
    ----------
    objective_batch, bounds, budget, seed, callback
        See the module docstring.
    moths : int
        Swarm size n. Default 50.
    pathfinders : int, optional
        n_c, the light sources; default ``max(4, round(n / 5))`` (10 for 50).
    levy_scale : float
        Scale of the Levy-flight mutation factors ``L = |0.01 step|``.
        Default 0.01.
    beta : float
        Levy exponent (Mantegna). Default 1.5.

    Notes
    -----
    The swarm is kept sorted; per iteration t of T (every moth evaluated
    once, ``T = ceil((budget - n) / n)``):

    1. *Reconnaissance* (pathfinders, the n_c best): crossover points are the
       dimensions whose coefficient of variation over the pathfinders is at
       most the mean one (population diversity); there the trial is
       ``x_r1 + L1 (x_r2 - x_r3) + L2 (x_r4 - x_r5)`` with distinct donors
       (one difference for n_c < 6) and Levy factors L; greedy selection.
       Fitness ``1/(1 + f)`` gives each light source a probability.
    2. *Transverse orientation* (``n_f = round((n - n_c)(1 - t/T))``
       prospectors): logarithmic spiral around a light source drawn by those
       probabilities, ``|x_p - x| e^theta cos(2 pi theta) + x_p``,
       ``theta ~ U[r, 1]``, ``r = -1 - t/T``.
    3. *Celestial navigation* (the remaining onlookers): half Gaussian walks
       ``N(g, (log t / t)|x - g|) + (e1 g - e2 x)`` around the best g
       (components leaving the bounds are redrawn around the previous
       position), half associative learning with immediate memory
       ``x + 0.001 U[lb - x, ub - x] + 2 t/T r1 (g - x) + (1 - t/T) r2 (x_p - x)``.

    The next swarm is the n best distinct objective values of the new and
    the previous swarm. Moves are clipped to the bounds. Group sizes are
    rounded half up, as MATLAB's ``round`` in the authors' code.

    Bias towards the origin (in the method and the authors' code, kept):
    the Gaussian walks' ``e1 g - e2 x`` and the redraw scale
    ``|r1 x - r2 g|`` grow with the distance of g and x from the coordinate
    origin, and the crossover rule's coefficient of variation is measured
    from it. At 5,000 evaluations (10-D, bounds [-5, 5], median of 10 seeds,
    ``bench/bench_optimizers.py``) sphere reaches 9e-34, Rastrigin 0 and
    Ackley 4e-15 with the minimum at the origin (the same with the origin
    off the centre of the bounds), but 2e-4, 13 and 1.8 with it at a random
    point of U(-4, 4)^10, behind ABC (4e-5, 2.2, 0.01) on all three and DE
    (2e-10, 14, 2e-5) on two, and 1e-5, 23 and 2.2 with it at the centre of
    bounds moved off the origin: the pull is to the origin, not the centre.
    """
    return _run('msa', _msa_body, objective_batch, bounds, budget, seed, callback, params)


# --------------------------------------------------------------------------
# Modified Flower Pollination Algorithm
# --------------------------------------------------------------------------

def _mfpa_body(ev, rng, lower, upper, flowers: int = 25, switch_probability: float = 0.8,
               levy_scale: float = 0.01, beta: float = 1.5, elites: int = 2, clones: int = 3,
               hypermutation_decay: float = 2.0):
    n = _need_int('flowers', flowers, 3)
    p = _need_float('switch_probability', switch_probability, 0.0, 1.0)
    levy_scale = _need_float('levy_scale', levy_scale, 0.0, math.inf)
    beta = _need_float('beta', beta, 0.3, 1.99)
    n_elite = _need_int('elites', elites, 0)
    n_clone = _need_int('clones', clones, 1)
    rho = _need_float('hypermutation_decay', hypermutation_decay, 0.0, math.inf)
    if n_elite > n:
        raise OptimizerError(f'elites ({n_elite}) must not exceed flowers ({n})')
    d = lower.size
    x = _uniform(rng, lower, upper, n)
    f = ev(x)
    while not ev.exhausted:
        best = x[int(np.argmin(f))].copy()
        # Pollination, the switch as in Yang's code: global (Levy flight toward
        # the best) when rand > p, else local (flower constancy: difference of
        # two flowers). The paper's pseudo-code has rand < p; measured worse.
        glob = rng.random(n) > p
        step = levy_scale * levy_steps(rng, beta, (n, d)) * (x - best)
        eps = rng.random((n, 1))
        pair = np.array([rng.permutation(n)[:2] for _ in range(n)])
        local = eps * (x[pair[:, 0]] - x[pair[:, 1]])
        new = np.clip(x + np.where(glob[:, None], step, local), lower, upper)
        # Clonal selection on the elites (de Castro and Von Zuben 2002, as in
        # Nabil 2016): clones hypermutated less the better their parent.
        elite = np.argsort(f, kind='stable')[:n_elite]
        fe = f[elite]
        span = fe[-1] - fe[0] if n_elite and np.all(np.isfinite(fe)) else 0.0
        affinity = (np.ones(n_elite) if not (math.isfinite(span) and span > 0.0)
                    else (fe[-1] - fe) / span)                 # 1 = best elite
        scale = np.exp(-rho * affinity)[:, None] * np.std(x, axis=0)
        parents = np.repeat(elite, n_clone)
        mutated = np.clip(x[parents] + np.repeat(scale, n_clone, axis=0)
                          * rng.standard_normal((parents.size, d)), lower, upper)
        values = ev(np.vstack((new, mutated)))
        fn, fm = values[:n], values[n:].reshape(n_elite, n_clone)
        better = fn <= f                                         # Yang's code accepts ties
        x[better], f[better] = new[better], fn[better]
        for k, i in enumerate(elite):
            j = int(np.argmin(fm[k]))
            if fm[k, j] < f[i]:
                x[i], f[i] = mutated[k * n_clone + j], fm[k, j]


def mfpa(objective_batch: ObjectiveBatch, bounds, budget: int, seed: int,
         callback=None, **params) -> Result:
    """Modified Flower Pollination Algorithm: FPA hybridised with clonal selection.

    The variant of E. Nabil, "A modified flower pollination algorithm for
    global optimization", Expert Systems with Applications 57:192-203, 2016:
    the Flower Pollination Algorithm of X.-S. Yang, "Flower pollination
    algorithm for global optimization", Unconventional Computation and
    Natural Computation, LNCS 7445:240-249, 2012 (in the form of Yang's
    reference code), followed in every generation by a clonal-selection step
    of the Clonal Selection Algorithm (L. N. de Castro, F. J. Von Zuben,
    "Learning and optimization using the clonal selection principle", IEEE
    Trans. Evol. Comput. 6(3):239-251, 2002) on the best flowers. The exact
    form of the clonal step here (how many elites and clones, the
    hypermutation scale) is this implementation's and is stated below.

    Parameters
    ----------
    objective_batch, bounds, budget, seed, callback
        See the module docstring.
    flowers : int
        Population n. Default 25.
    switch_probability : float
        p: a flower is pollinated globally when ``rand > p``, with
        probability ``1 - p``, as in Yang's reference code. Default 0.8
        (Yang 2012), i.e. 20 % global and 80 % local.
    levy_scale : float
        Scale of the Levy step ``0.01 L (x - g*)`` of Yang's code. Default 0.01.
    beta : float
        Levy exponent (Mantegna). Default 1.5.
    elites : int
        Best flowers cloned per generation (0 = plain FPA). Default 2.
    clones : int
        Clones per elite. Default 3.
    hypermutation_decay : float
        rho of the CLONALG mutation rate ``exp(-rho affinity)``. Default 2.

    Notes
    -----
    Generation: each flower is pollinated globally,
    ``x + 0.01 L (x - g*)``, with probability ``1 - p``, else locally,
    ``x + eps (x_j - x_k)`` (eps ~ U[0, 1], j != k random), clipped,
    accepted if not worse (batch: all from the same population and g*).

    The switch follows Yang's reference code (global when ``rand > p``);
    the paper's pseudo-code takes the global step when ``rand < p`` (80 %
    of the flowers at p = 0.8). Measured at 20,000 evaluations (10-D,
    minimum at a random point of U(-4, 4)^10, bounds [-5, 5], median of 10
    seeds, ``bench/bench_optimizers.py``), the code's rule against the
    paper's (``switch_probability=0.2`` here): sphere 8e-11 vs 1e-4, Ackley
    7e-5 vs 0.23, Griewank 0.013 vs 0.027, Rastrigin 15 vs 27, Rosenbrock
    2.6 vs 7.6. One departure from the code: its local step starts from the
    flower's last trial, rejected or not; here, as in the paper's formula,
    from the flower.

    Clonal step: the ``elites`` best flowers get ``clones`` clones each,
    ``x + exp(-rho a) sigma N(0, 1)`` with ``a`` the affinity normalised to
    [0, 1] over the elites (1 = best) and ``sigma`` the population's
    per-dimension standard deviation (so the mutation refines as the
    population converges); after the pollination has been accepted, each
    elite is replaced by its best clone if that is better. The clones are
    generated from the generation's starting population and evaluated in
    the pollination's batch. Evaluations per generation:
    ``n + elites * clones``.
    """
    return _run('mfpa', _mfpa_body, objective_batch, bounds, budget, seed, callback, params)


# --------------------------------------------------------------------------
# Differential evolution (scipy), the baseline
# --------------------------------------------------------------------------

def _de_body(ev, rng, lower, upper, population: int = 30, strategy: str = 'best1bin',
             mutation=(0.5, 1.0), recombination: float = 0.7):
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    n = _need_int('population', population, 5)
    # Latin hypercube on the free dimensions only: qmc.scale rejects lower == upper.
    free = upper > lower
    init = np.tile(lower, (n, 1))
    if free.any():
        init[:, free] = qmc.scale(qmc.LatinHypercube(int(free.sum()), rng=rng).random(n),
                                  lower[free], upper[free])
    init = np.clip(init, lower, upper)

    def batch(xt: np.ndarray) -> np.ndarray:
        return ev(np.asarray(xt).T)

    def stop(intermediate_result) -> None:
        del intermediate_result
        if ev.exhausted:
            raise StopIteration

    # scipy keeps a parameter with lower == upper at that value (no widening needed).
    differential_evolution(batch, list(zip(lower, upper)), strategy=strategy,
                           maxiter=ev.budget // n + 1, popsize=1, init=init,
                           mutation=mutation, recombination=recombination, rng=rng,
                           tol=0.0, atol=0.0, polish=False, updating='deferred',
                           vectorized=True, callback=stop)


def de(objective_batch: ObjectiveBatch, bounds, budget: int, seed: int,
       callback=None, **params) -> Result:
    """Differential evolution, ``scipy.optimize.differential_evolution`` (the baseline).

    R. Storn, K. Price, "Differential evolution - a simple and efficient
    heuristic for global optimization over continuous spaces", J. Global
    Optim. 11:341-359, 1997.

    Parameters
    ----------
    objective_batch, bounds, budget, seed, callback
        See the module docstring.
    population : int
        Population size S (Latin-hypercube initial population). Default 30.
    strategy : str
        scipy strategy. Default ``'best1bin'``.
    mutation : float or (float, float)
        Differential weight F (a pair = dithering). Default (0.5, 1.0).
    recombination : float
        Crossover probability CR. Default 0.7.

    Notes
    -----
    Vectorised, ``updating='deferred'`` (one batch per generation), no
    polishing (it would spend evaluations outside the budget accounting),
    ``tol = atol = 0``: it runs until the budget is spent or every member of
    the population has the same objective value. A dimension with
    ``lower == upper`` stays at that value (the Latin hypercube spans the
    others).
    """
    return _run('de', _de_body, objective_batch, bounds, budget, seed, callback, params)


ALGORITHMS: dict[str, Callable[..., Result]] = {
    'abc': abc, 'gwo': gwo, 'cs': cs, 'msa': msa, 'mfpa': mfpa, 'de': de,
}


_BODIES = {'abc': _abc_body, 'gwo': _gwo_body, 'cs': _cs_body, 'msa': _msa_body,
           'mfpa': _mfpa_body, 'de': _de_body}


def hyperparameters(algorithm: str) -> dict[str, Any]:
    """``{name: default}`` of the keyword parameters of ``algorithm``."""
    if algorithm not in _BODIES:
        raise OptimizerError(f'unknown algorithm {algorithm!r} (known: {", ".join(ALGORITHMS)})')
    sig = inspect.signature(_BODIES[algorithm])
    return {name: p.default for name, p in list(sig.parameters.items())[4:]}


def minimize(algorithm: str, objective_batch: ObjectiveBatch, bounds, budget: int,
             seed: int, callback=None, **params) -> Result:
    """Run ``ALGORITHMS[algorithm]``; see the module docstring for the arguments."""
    if algorithm not in ALGORITHMS:
        raise OptimizerError(f'unknown algorithm {algorithm!r} (known: {", ".join(ALGORITHMS)})')
    return ALGORITHMS[algorithm](objective_batch, bounds, budget, seed, callback, **params)
