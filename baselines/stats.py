"""Paired statistics for comparing two policies run on the same seeds, and the suite's aggregates
over levels (one implementation each).

The closed loop is chaotic after about 10 s, so one seed's outcome swings under
small changes, and a verdict from a few seeds can be noise. Everything here is
*paired*: policy A and baseline B ran on the same seed (the same field and the
same start), so per-seed differences and ratios cancel what the seeds share.

One level (``baselines.evaluate --baseline``):

* :func:`bootstrap_ci`: percentile interval of a statistic, resampling seeds
  (pairs stay together) with a fixed generator, so a report is reproducible.
* :func:`wilcoxon_signed_rank`: two-sided p of the signed-rank test on the
  paired differences (zeros dropped; exact null distribution for up to 50
  pairs without ties, else the normal approximation with tie and continuity
  corrections).
* :func:`paired_comparison`: every figure of a comparison table for one metric.

Over levels (``baselines.suite``), with the ``rliable`` package (Agarwal et al. 2021; the
``suite`` extra), imported when first used so that the one-level statistics need no extra:

* :func:`stratified_ci`: rliable's stratified bootstrap, each level's seeds resampled within
  that level, with the percentile interval; levels may hold different numbers of seeds.
* :func:`column_ci`: the same for a ``(seeds, settings)`` table, one interval per column.
* :func:`aggregates`: rliable's IQM (:func:`iqm`), median and mean of a suite's scores;
  :func:`paired_improvement` and :func:`unpaired_improvement`: the probability of improvement;
  :func:`profile`: the performance profile (rliable's score distribution).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import numpy as np

#: resamples of every bootstrap interval
N_BOOTSTRAP = 2000
#: seed of the bootstrap's own generator (never the global state)
BOOTSTRAP_SEED = 20200829
#: largest number of non-zero differences for the exact Wilcoxon null distribution
EXACT_MAX = 50


def bootstrap_ci(
    samples: np.ndarray, statistic: Callable[[np.ndarray], np.ndarray], level: float = 0.95
) -> tuple[float, float] | None:
    """Percentile bootstrap interval of ``statistic`` over the rows of ``samples`` (resampled with
    replacement, :data:`N_BOOTSTRAP` times). ``None`` for fewer than two rows.

    :param statistic: of every resample at once: ``(N_BOOTSTRAP, n, ...)`` resampled rows to
        ``(N_BOOTSTRAP,)`` values, e.g. :func:`mean_of`, :func:`median_of`, :func:`ratio_of_means`
        (one array operation for all resamples, each computed as NumPy computes it for one).

    Kept beside rliable (:func:`stratified_ci`) on purpose. It serves one level's paired
    statistics: the ratio of means of the pairs (the rows are (policy, baseline) pairs, and the
    statistic is not a function of one score per seed), the mean difference and the per-seed
    ratios' mean and median, where a resample that leaves no positive baseline mean is dropped
    (rliable's bootstrap would fail on it). With one level, rliable's stratified bootstrap of a
    mean is this same percentile bootstrap; moving these intervals onto it would make
    ``baselines.evaluate`` need the ``suite`` extra (rliable, arch, scipy, pandas) and would
    move every interval it has reported (another generator stream), for no change in method.
    """
    samples = np.asarray(samples, dtype=float)
    n = samples.shape[0]
    if n < 2:
        return None
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    idx = rng.integers(0, n, size=(N_BOOTSTRAP, n))
    stats = np.asarray(statistic(samples[idx]), dtype=float)
    stats = stats[np.isfinite(stats)]
    if stats.size == 0:
        return None
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def mean_of(resamples: np.ndarray) -> np.ndarray:
    """The mean of each resample of :func:`bootstrap_ci` (``(R, n)`` to ``(R,)``)."""
    return resamples.mean(axis=1)


def median_of(resamples: np.ndarray) -> np.ndarray:
    """The median of each resample (``(R, n)`` to ``(R,)``)."""
    return np.median(resamples, axis=1)


def ratio_of_means(resamples: np.ndarray) -> np.ndarray:
    """Of ``(R, n, 2)`` resampled (policy, baseline) pairs: mean policy over mean baseline, NaN where the
    baseline's mean is not positive. Each column is made contiguous first, so that its mean adds in
    the order NumPy adds a single column's."""
    policy = np.ascontiguousarray(resamples[:, :, 0]).mean(axis=1)
    baseline = np.ascontiguousarray(resamples[:, :, 1]).mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(baseline > 0, policy / np.where(baseline > 0, baseline, 1.0), np.nan)


def _ranks(values: np.ndarray) -> np.ndarray:
    """1-based ranks, ties given their average rank."""
    order = np.argsort(values, kind="stable")
    ranks = np.empty(len(values))
    sorted_vals = values[order]
    start = 0
    while start < len(values):
        stop = start
        while stop + 1 < len(values) and sorted_vals[stop + 1] == sorted_vals[start]:
            stop += 1
        ranks[order[start : stop + 1]] = (start + stop) / 2 + 1
        start = stop + 1
    return ranks


def _exact_tail(n: int, w: float) -> float:
    """``P(W+ <= w)`` under the null for n untied pairs: subsets of {1..n} by their sum."""
    total = n * (n + 1) // 2
    counts = [0] * (total + 1)
    counts[0] = 1
    for k in range(1, n + 1):
        for s in range(total, k - 1, -1):
            counts[s] += counts[s - k]
    return sum(counts[: int(math.floor(w)) + 1]) / 2**n


def wilcoxon_signed_rank(differences) -> float:
    """Two-sided p-value of the Wilcoxon signed-rank test that the paired differences are centred on 0.

    Zero differences are dropped (Wilcoxon's convention); with none left the
    p-value is 1. For a symmetric null the statistic is ``W+``, the sum of the
    ranks of ``|d|`` over the positive ``d``.
    """
    d = np.asarray(differences, dtype=float)
    d = d[np.isfinite(d) & (d != 0.0)]
    n = d.size
    if n == 0:
        return 1.0
    ranks = _ranks(np.abs(d))
    w_plus = float(ranks[d > 0].sum())
    tied = len(np.unique(np.abs(d))) < n
    if n <= EXACT_MAX and not tied:
        lower = _exact_tail(n, w_plus)
        upper = 1.0 - _exact_tail(n, w_plus - 1)
        return min(1.0, 2.0 * min(lower, upper))
    mean = n * (n + 1) / 4
    _, counts = np.unique(np.abs(d), return_counts=True)
    var = n * (n + 1) * (2 * n + 1) / 24 - float((counts**3 - counts).sum()) / 48
    if var <= 0:
        return 1.0
    z = (abs(w_plus - mean) - 0.5) / math.sqrt(var)
    return min(1.0, math.erfc(max(z, 0.0) / math.sqrt(2.0)))


def paired_comparison(policy: list, baseline: list) -> dict:
    """Statistics of one metric over paired seeds, lower is better.

    :param policy: the metric per seed for the policy (``None``: not defined for that seed).
    :param baseline: the same for the baseline, in the same seed order.
    :returns: ``n`` (pairs where both are defined), means, the mean difference and the
        ratio of means with 95% bootstrap intervals, the mean and median of the per-seed
        ratios (pairs with a positive baseline) with intervals, the Wilcoxon p of the
        differences, and how many seeds are better / worse / equal.
    """
    pairs = np.array(
        [(p, b) for p, b in zip(policy, baseline, strict=True) if p is not None and b is not None], dtype=float
    ).reshape(-1, 2)
    out: dict = {"n": int(pairs.shape[0])}
    if pairs.shape[0] == 0:
        return out
    p, b = pairs[:, 0], pairs[:, 1]
    diff = p - b
    out.update(
        mean=float(p.mean()),
        baseline_mean=float(b.mean()),
        mean_difference=float(diff.mean()),
        mean_difference_ci95=bootstrap_ci(diff, mean_of),
        better=int((diff < 0).sum()),
        worse=int((diff > 0).sum()),
        equal=int((diff == 0).sum()),
        wilcoxon_p=wilcoxon_signed_rank(diff),
    )
    if b.mean() > 0:
        out["ratio_of_means"] = float(p.mean() / b.mean())
        out["ratio_of_means_ci95"] = bootstrap_ci(pairs, ratio_of_means)
    ratios = p[b > 0] / b[b > 0]
    if ratios.size:
        out.update(
            ratio_n=int(ratios.size),
            mean_ratio=float(ratios.mean()),
            mean_ratio_ci95=bootstrap_ci(ratios, mean_of),
            median_ratio=float(np.median(ratios)),
            median_ratio_ci95=bootstrap_ci(ratios, median_of),
        )
    return out


# ---- the suite's aggregates over levels (rliable) -------------------------------------------
@functools.cache
def _rliable():
    """rliable's ``library`` and ``metrics`` modules, or an ImportError naming the extra."""
    try:
        from rliable import library, metrics
    except ImportError:
        raise ImportError('the suite\'s statistics need rliable: pip install -e ".[suite]"') from None
    return library, metrics


@functools.cache
def _bootstraps() -> tuple[type, type]:
    """rliable's two stratified bootstraps, drawing from their own generator.

    rliable 1.2's ``StratifiedBootstrap.update_indices`` (and ``StratifiedIndependentBootstrap``'s
    ``_get_indices``) draw with ``np.random.choice``, numpy's global state, whatever
    ``random_state`` they are given: arch stores that generator, rliable never reads it. These
    subclasses draw the same kind of indices (a run index per cell, uniform with replacement, each
    level resampled within itself) from arch's ``generator``, so an interval depends on its seed only
    and no global state moves.
    """
    library, _ = _rliable()

    class Stratified(library.StratifiedBootstrap):
        def update_indices(self):
            indices = self.generator.integers(0, self._num_items, self._args_shape)
            return (indices, *self._strata_indices)

    class StratifiedIndependent(library.StratifiedIndependentBootstrap):
        def _get_indices(self, num_runs, array_shape, strata_indices):
            return (self.generator.integers(0, num_runs, array_shape), *strata_indices)

    return Stratified, StratifiedIndependent


def stratified_ci(
    strata: Sequence,
    statistic: Callable[..., np.ndarray],
    reps: int = N_BOOTSTRAP,
    level: float = 0.95,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(point, low, high)`` of ``statistic(*strata)``: rliable's stratified bootstrap with the
    percentile interval, each stratum (a level's per-seed values, any length) resampled with
    replacement within itself, ``reps`` times, from a generator seeded with ``seed``.

    :param statistic: takes one ``(n_k, 1)`` array per stratum and returns a 1-D array (several
        statistics share one bootstrap).
    :returns: three arrays of the statistic's length. A suite whose every stratum has one value
        has no spread to resample: its interval is the point itself.
    """
    arrays = [np.asarray(s, dtype=float).reshape(-1, 1) for s in strata]
    if not arrays or any(a.shape[0] == 0 for a in arrays):
        raise ValueError("every stratum needs at least one value")
    point = np.atleast_1d(np.asarray(statistic(*arrays), dtype=float))
    if all(a.shape[0] == 1 for a in arrays):
        return point, point.copy(), point.copy()
    _, independent = _bootstraps()
    bs = independent(*arrays, seed=np.random.default_rng(seed))
    ci = bs.conf_int(statistic, reps=reps, size=level, method="percentile")
    return point, np.asarray(ci[0], dtype=float), np.asarray(ci[1], dtype=float)


def column_ci(
    table: np.ndarray, reps: int = N_BOOTSTRAP, level: float = 0.95, seed: int = BOOTSTRAP_SEED
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(iqm, low, high)`` per column of a ``(seeds, settings)`` table: each column's IQM (rliable's
    25% trimmed mean, taken per column) with rliable's stratified bootstrap, the columns the strata."""
    table = np.asarray(table, dtype=float)
    if table.ndim != 2 or table.shape[0] == 0:
        raise ValueError(f"table must be (seeds, settings) with at least one seed, got shape {table.shape}")

    def per_column(x):
        return iqm(x, axis=0)

    point = per_column(table)
    if table.shape[0] == 1:
        return point, point.copy(), point.copy()
    stratified, _ = _bootstraps()
    bs = stratified(table, seed=np.random.default_rng(seed))
    ci = bs.conf_int(per_column, reps=reps, size=level, method="percentile")
    return point, np.asarray(ci[0], dtype=float), np.asarray(ci[1], dtype=float)


#: What :func:`aggregates` returns, in order (then one IQM per stratum).
AGGREGATES = ("iqm", "median", "mean")


def aggregates(*strata: np.ndarray) -> np.ndarray:
    """``[IQM, median, mean, IQM of stratum 1, ...]`` of per-level score arrays, as rliable
    defines them: the IQM (``metrics.aggregate_iqm``) over every run of every level pooled, the
    median and the mean (``aggregate_median``, ``aggregate_mean``) of the levels' mean scores,
    then each level's own IQM. A statistic for :func:`stratified_ci`."""
    _, metrics = _rliable()
    flat = np.concatenate([np.ravel(s) for s in strata])
    means = np.array([[float(np.mean(s)) for s in strata]])  # (1 run, K levels): one mean per level
    return np.array([iqm(flat), metrics.aggregate_median(means), metrics.aggregate_mean(means), *_iqms(strata)])


@functools.cache
def _trim_mean() -> Callable:
    """scipy's ``trim_mean`` (what rliable's ``aggregate_iqm`` calls) without the argument-checking
    wrapper scipy puts around it: the wrapper costs some 0.5 ms a call, ten times the trimmed mean of
    a hundred values, and a bootstrap calls it thousands of times (tests/test_stats.py checks that
    the two agree)."""
    from scipy.stats import trim_mean

    return getattr(trim_mean, "__wrapped__", trim_mean)


def iqm(scores, axis=None):
    """rliable's IQM, ``metrics.aggregate_iqm``: the 25% trimmed mean over every value (``axis``
    None) or along ``axis``."""
    return _trim_mean()(np.asarray(scores, dtype=float), 0.25, axis=axis)


def _iqms(strata) -> np.ndarray:
    """Each stratum's IQM, taken in one call per group of strata of one length, as columns."""
    out = np.empty(len(strata))
    by_length: dict[int, list[int]] = {}
    for k, s in enumerate(strata):
        by_length.setdefault(np.size(s), []).append(k)
    for ks in by_length.values():
        out[ks] = iqm(np.column_stack([np.ravel(strata[k]) for k in ks]), axis=0)
    return out


def paired_improvement(x_strata: Sequence, y_strata: Sequence) -> list[np.ndarray]:
    """Per level, the per-seed outcome of X against Y on the same seed: 1 where X scores higher,
    1/2 where they tie, 0 where lower. Their mean over seeds, averaged over levels
    (:func:`mean_of_levels`), is the paired probability of improvement P(X > Y) on a seed."""
    out = []
    for x, y in zip(x_strata, y_strata, strict=True):
        x, y = np.ravel(np.asarray(x, dtype=float)), np.ravel(np.asarray(y, dtype=float))
        if x.shape != y.shape:
            raise ValueError(f"paired strata must hold the same seeds, got {x.size} and {y.size} values")
        out.append((x > y) + 0.5 * (x == y))
    return out


def mean_of_levels(*strata: np.ndarray) -> np.ndarray:
    """rliable's ``aggregate_mean`` of per-level arrays: the mean over levels of each level's mean."""
    _, metrics = _rliable()
    return np.atleast_1d(metrics.aggregate_mean(np.array([[float(np.mean(s)) for s in strata]])))


def unpaired_improvement(x_strata: Sequence, y_strata: Sequence) -> float:
    """rliable's ``metrics.probability_of_improvement`` (Agarwal et al. 2021): per level P(X > Y)
    for a run of X and an independent run of Y (the Mann-Whitney U statistic over every pair of
    runs, ties a half), averaged over levels. It ignores the pairing of seeds."""
    _, metrics = _rliable()
    per_level = [
        metrics.probability_of_improvement(np.reshape(x, (-1, 1)), np.reshape(y, (-1, 1)))
        for x, y in zip(x_strata, y_strata, strict=True)
    ]
    return float(np.mean(per_level))


def profile(taus: np.ndarray) -> Callable[..., np.ndarray]:
    """The performance profile at the thresholds ``taus`` as a statistic of per-level arrays:
    rliable's score distribution, the fraction of all runs, levels pooled, whose score is above each
    threshold (``library.run_score_deviation``, ``mean(scores > tau)``, here for every tau in one
    comparison: rliable's ``score_distributions`` loops over them in Python, a call per threshold and
    resample; tests/test_stats.py checks the two agree)."""
    taus = np.asarray(taus, dtype=float)

    def fraction_above(*strata):
        pooled = np.concatenate([np.ravel(s) for s in strata])
        return np.mean(pooled[:, None] > taus[None, :], axis=0)

    return fraction_above
