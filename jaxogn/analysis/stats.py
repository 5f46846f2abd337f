"""Aggregate statistics of normalised scores with bootstrap CIs (rliable, Agarwal et al. 2021).

Inputs are score dicts ``scores[method] = array (num_runs, num_tasks)`` (runs = seeds,
tasks = targets), or ``(num_runs, num_tasks, num_checkpoints)`` for curves. Each
function returns, per method (or pair), an ``Estimate`` with the point estimate and
the bounds of its stratified-bootstrap confidence interval (percentile method,
resampling runs within each task, as rliable does). ``mean_interval`` is the plain
bootstrap interval of one sample's mean (a table's number over seeds).

Seeding: rliable's bootstrap draws its indices from NumPy's *global* RNG
(``np.random.choice``), whatever ``random_state`` it is given. Every function here
therefore takes an explicit ``seed``; for each method it seeds the global RNG from
``(seed, method name)`` and, when it returns, puts the global RNG state back to what
it was. So a result depends only on ``seed``, the method's own scores and ``reps``
(not on which other methods are in the dict), and callers' NumPy random streams are
left untouched.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from rliable import library as rly
from rliable import metrics

#: Order of the entries of ``aggregates``.
AGGREGATE_NAMES = ("IQM", "Mean", "Median", "Optimality gap")


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its confidence interval, arrays of one shape."""

    point: np.ndarray
    low: np.ndarray
    high: np.ndarray


@dataclass(frozen=True)
class Normalisation:
    """Normalised scores and how they were obtained.

    Attributes:
        scores: method -> ``(mean return - offset) / (normaliser - offset)``, same
            shapes as the input.
        normaliser: the reference maximum (a return).
        reference: the method whose maximum gave the normaliser, or None when the
            reference method was absent and the maximum over all methods was used.
        offset: 0 (the paper's division by the maximum) or, when the maximum is not
            positive, the minimum mean return over all methods (min-max scaling).
    """

    scores: dict[str, np.ndarray]
    normaliser: float
    reference: str | None
    offset: float = 0.0


def normalise(mean_returns: Mapping[str, np.ndarray], reference: str = "TD3") -> Normalisation:
    """Divide mean returns by the maximum mean return reached by ``reference``.

    That is the paper's normalisation; it needs a positive maximum. When the maximum
    is not positive (an untrained or short run: every return is a sum of penalties),
    the scores are min-max scaled instead, ``(R - R_min) / (R_max - R_min)`` with
    ``R_min`` the minimum over all methods, so that higher still means better.

    Args:
        mean_returns: method -> per (seed, target[, checkpoint]) mean return over
            trials, any shape.
        reference: method whose maximum (over seeds, targets, checkpoints) is the
            normaliser (the paper: 'TD3'); when absent, the maximum over all methods.
    """
    returns = {m: _finite(m, r) for m, r in _nonempty(mean_returns).items()}
    found = reference in returns
    pool = [returns[reference]] if found else list(returns.values())
    normaliser = float(max(np.max(r) for r in pool))
    offset = 0.0 if normaliser > 0 else float(min(np.min(r) for r in returns.values()))
    if normaliser <= offset:
        source = f"method {reference!r}" if found else "all methods"
        raise ValueError(
            f"cannot normalise: the maximum mean return of {source} "
            f"({normaliser}) is not above the minimum of all runs ({offset})"
        )
    return Normalisation(
        {m: (r - offset) / (normaliser - offset) for m, r in returns.items()},
        normaliser,
        reference if found else None,
        offset,
    )


def aggregates(
    scores: Mapping[str, np.ndarray], *, seed: int = 0, reps: int = 2000, confidence: float = 0.95
) -> dict[str, Estimate]:
    """IQM, mean, median and optimality gap (``AGGREGATE_NAMES`` order), shape (4,).

    Mean and median are over the per-task means across runs; IQM is the 25 % trimmed
    mean of all runs x tasks; optimality gap is ``1 - mean(min(score, 1))``.
    """

    def func(s):
        return np.array(
            [
                metrics.aggregate_iqm(s),
                metrics.aggregate_mean(s),
                metrics.aggregate_median(s),
                metrics.aggregate_optimality_gap(s),
            ]
        )

    return _interval_estimates(_checked(scores, 2), func, seed, reps, confidence)


def iqm_curves(
    scores: Mapping[str, np.ndarray], *, seed: int = 0, reps: int = 2000, confidence: float = 0.95
) -> dict[str, Estimate]:
    """IQM at each checkpoint, ``scores[m]`` (runs, tasks, checkpoints) -> (checkpoints,).

    The bootstrap resamples runs independently per task and checkpoint, so the CIs
    are pointwise.
    """

    def func(s):
        return np.array([metrics.aggregate_iqm(s[..., c]) for c in range(s.shape[-1])])

    return _interval_estimates(_checked(scores, 3), func, seed, reps, confidence)


def performance_profiles(
    scores: Mapping[str, np.ndarray],
    taus: Sequence[float] | np.ndarray,
    *,
    seed: int = 0,
    reps: int = 2000,
    confidence: float = 0.95,
) -> dict[str, Estimate]:
    """Score distributions: fraction of (run, task) scores strictly above each tau, (len(taus),).

    The same statistic as rliable's default profile (``run_score_deviation``),
    vectorised over taus.
    """
    taus = np.asarray(taus, float)
    if taus.ndim != 1 or taus.size == 0 or not np.all(np.isfinite(taus)):
        raise ValueError(f"taus must be a non-empty 1-D array of finite values, got {taus!r}")
    scores = _checked(scores, 2)
    _check_bootstrap(reps, confidence)
    out = {}
    for method, s in scores.items():
        with seeded_global_numpy(method_seed(seed, method)):
            point, ci = rly.create_performance_profile(
                {method: s},
                taus,
                custom_profile_func=lambda x, t: np.mean(x[..., None] > t, axis=(0, 1)),
                reps=reps,
                confidence_interval_size=confidence,
            )
        out[method] = Estimate(np.asarray(point[method]), *np.asarray(ci[method]))
    return out


def probability_of_improvement(
    scores: Mapping[str, np.ndarray],
    pairs: Sequence[tuple[str, str]],
    *,
    seed: int = 0,
    reps: int = 2000,
    confidence: float = 0.95,
) -> dict[tuple[str, str], Estimate]:
    """P(X > Y) for each named pair (X, Y), averaged over tasks, shape ().

    Per task it is the Mann-Whitney U statistic of X's runs against Y's runs divided by
    ``runs_x * runs_y`` (ties count 1/2), as rliable's ``probability_of_improvement``,
    computed in one vectorised pass (scipy's per-task test costs ~1 ms, which makes
    2 000 bootstrap replications take a minute). X and Y are resampled independently.
    """
    scores = _checked(scores, 2)
    _check_bootstrap(reps, confidence)
    out = {}
    for x, y in pairs:
        for name in (x, y):
            if name not in scores:
                raise ValueError(f"probability of improvement: no scores for method {name!r}")
        if scores[x].shape[1] != scores[y].shape[1]:
            raise ValueError(f"methods {x!r} and {y!r} have different numbers of tasks")
        with seeded_global_numpy(method_seed(seed, f"{x} > {y}")):
            point, ci = rly.get_interval_estimates(
                {x: [scores[x], scores[y]]},
                improvement_probability,
                reps=reps,
                confidence_interval_size=confidence,
            )
        out[(x, y)] = Estimate(np.asarray(point[x]), *np.asarray(ci[x])[:, 0])
    return out


def improvement_probability(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """P(X > Y) + P(X = Y) / 2 over all run pairs of each task, averaged over tasks.

    Args: scores_x (runs_x, tasks), scores_y (runs_y, tasks).
    """
    diff = scores_x[:, None, :] - scores_y[None, :, :]
    per_task = np.mean((diff > 0) + 0.5 * (diff == 0), axis=(0, 1))
    return float(np.mean(per_task))


def mean_interval(
    x: np.ndarray, reps: int = 5000, seed: int = 0, confidence: float = 0.95
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of a 1-D sample (e.g. one SR per seed):
    ``reps`` resamples with replacement drawn by ``np.random.default_rng(seed)``."""
    _check_bootstrap(reps, confidence)
    x = np.asarray(x, float)
    if x.ndim != 1 or x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"x must be a non-empty 1-D array of finite numbers, got {x!r}")
    means = np.random.default_rng(seed).choice(x, (reps, x.size)).mean(1)
    tail = (100.0 - 100.0 * confidence) / 2.0
    low, high = np.percentile(means, [tail, 100.0 - tail])
    return float(low), float(high)


@contextmanager
def seeded_global_numpy(seed: int) -> Iterator[None]:
    """Seed NumPy's global RNG for the block, then restore the state it had before."""
    state = np.random.get_state()  # noqa: NPY002 - rliable draws from the global RNG
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _interval_estimates(
    scores: dict[str, np.ndarray], func: Callable, seed: int, reps: int, confidence: float
) -> dict[str, Estimate]:
    """rliable's ``get_interval_estimates`` per method, each under its own global seed."""
    _check_bootstrap(reps, confidence)
    out = {}
    for method, s in scores.items():
        with seeded_global_numpy(method_seed(seed, method)):
            point, ci = rly.get_interval_estimates(
                {method: s}, func, reps=reps, confidence_interval_size=confidence
            )
        out[method] = Estimate(np.asarray(point[method]), *np.asarray(ci[method]))
    return out


def method_seed(seed: int, name: str) -> int:
    """The global NumPy seed used for a method (or pair ``"X > Y"``): 32 bits mixed
    from the caller's ``seed`` and the name."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    mixed = np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])
    return int(mixed.generate_state(1)[0])


def _check_bootstrap(reps: int, confidence: float) -> None:
    if isinstance(reps, bool) or not isinstance(reps, int | np.integer) or reps <= 0:
        raise ValueError(f"reps must be a positive int, got {reps!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")


def _checked(scores: Mapping[str, np.ndarray], ndim: int) -> dict[str, np.ndarray]:
    """Score arrays as float arrays of ``ndim`` dims with at least one run and task."""
    out = {}
    for method, s in _nonempty(scores).items():
        s = _finite(method, s)
        if s.ndim != ndim or min(s.shape) == 0:
            raise ValueError(
                f"scores of {method!r} must be a non-empty {ndim}-D array, got shape {s.shape}"
            )
        out[method] = s
    return out


def _nonempty(scores: Mapping[str, np.ndarray]) -> Mapping[str, np.ndarray]:
    if not isinstance(scores, Mapping) or not scores:
        raise ValueError("scores must be a non-empty dict of method -> array")
    return scores


def _finite(method: str, s) -> np.ndarray:
    s = np.asarray(s, float)
    if s.size == 0 or not np.all(np.isfinite(s)):
        raise ValueError(f"scores of {method!r} must be a non-empty array of finite values")
    return s
