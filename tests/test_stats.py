"""The paired statistics against hand-computed cases."""

import math

import numpy as np
import pytest

from baselines.stats import bootstrap_ci, mean_of, median_of, paired_comparison, ratio_of_means, wilcoxon_signed_rank


def test_wilcoxon_exact_all_positive():
    # W+ = 15 = the largest value; P(W+ >= 15) = 1/32 under the null, two-sided p = 2/32
    assert wilcoxon_signed_rank([1.0, 2.0, 3.0, 4.0, 5.0]) == pytest.approx(2 / 32)


def test_wilcoxon_exact_one_negative():
    # ranks 1..5, W- = 4; subsets of {1..5} with sum <= 4: {}, 1, 2, 3, 4, 12, 13 -> 7 of 32; p = 14/32
    assert wilcoxon_signed_rank([1.0, 2.0, 3.0, -4.0, 5.0]) == pytest.approx(14 / 32)
    assert wilcoxon_signed_rank([-1.0, -2.0, -3.0, 4.0, -5.0]) == pytest.approx(14 / 32)


def test_wilcoxon_zeros_dropped_and_degenerate_cases():
    assert wilcoxon_signed_rank([0.0, 0.0]) == 1.0
    assert wilcoxon_signed_rank([0.0, 1.0, 2.0, 3.0, 4.0, 5.0]) == pytest.approx(2 / 32)


def test_wilcoxon_normal_approximation_with_ties():
    # 60 equal positive differences: all ranks 30.5, W+ = 1830, mean 915,
    # var = 60*61*121/24 - (60^3 - 60)/48 = 18452.5 - 4498.75 = 13953.75
    z = (1830 - 915 - 0.5) / np.sqrt(13953.75)
    p = wilcoxon_signed_rank(np.ones(60))
    assert p == pytest.approx(math.erfc(z / math.sqrt(2)), rel=1e-9)


def test_bootstrap_interval_is_reproducible_and_brackets_the_mean():
    x = np.arange(20.0)
    lo, hi = bootstrap_ci(x, mean_of)
    assert (lo, hi) == bootstrap_ci(x, mean_of)
    assert lo < x.mean() < hi
    assert bootstrap_ci(np.array([1.0]), mean_of) is None


def test_the_batched_statistics_equal_one_resample_at_a_time_bit_for_bit():
    """bootstrap_ci computes every resample's statistic in one array operation; each must be the
    number NumPy gives for that resample alone (the intervals reported before did so)."""
    rng = np.random.default_rng(3)
    for n in (2, 7, 8, 100, 131):
        pairs = rng.lognormal(size=(n, 2)) * 10.0 ** rng.integers(-3, 4, size=(n, 2))
        pairs[0, 1] = -pairs[0, 1]  # a negative baseline: some resamples' mean may not be positive
        resamples = pairs[rng.integers(0, n, size=(50, n))]
        one = resamples[:, :, 0]
        assert mean_of(one).tobytes() == np.array([np.mean(r) for r in one]).tobytes()
        assert median_of(one).tobytes() == np.array([np.median(r) for r in one]).tobytes()
        expected = [r[:, 0].mean() / r[:, 1].mean() if r[:, 1].mean() > 0 else np.nan for r in resamples]
        np.testing.assert_array_equal(ratio_of_means(resamples), expected)  # NaN where NaN, else equal


def test_paired_comparison_counts_and_ratios():
    base = [10.0, 20.0, 40.0, None, 0.0]
    pol = [5.0, 20.0, 60.0, 3.0, 1.0]
    c = paired_comparison(pol, base)
    assert c["n"] == 4  # the None pair is left out
    assert (c["better"], c["worse"], c["equal"]) == (1, 2, 1)
    assert c["ratio_of_means"] == pytest.approx(86 / 70)
    assert c["ratio_n"] == 3  # the zero baseline gives no ratio
    assert c["median_ratio"] == pytest.approx(1.0) and c["mean_ratio"] == pytest.approx((0.5 + 1 + 1.5) / 3)
    assert c["mean_difference"] == pytest.approx((-5 + 0 + 20 + 1) / 4)


# ---- the suite's aggregates (rliable) ----------------------------------------------------------------
def test_column_interval_resamples_each_column_within_itself():
    from baselines.stats import column_ci

    # column 0: {0, 1}, its IQM (two values: none trimmed) 0.5; resamples {0, 0}, {0, 1}, {1, 1} give 0,
    # 0.5, 1, so the interval is [0, 1]. Column 1: always 5.
    iqm, lo, hi = column_ci(np.array([[0.0, 5.0], [1.0, 5.0]]), reps=400)
    assert iqm.tolist() == [0.5, 5.0] and lo.tolist() == [0.0, 5.0] and hi.tolist() == [1.0, 5.0]


def test_probability_of_improvement_paired_and_unpaired():
    from baselines.stats import mean_of_levels, paired_improvement, unpaired_improvement

    x, y = [np.array([2.0, 4.0])], [np.array([1.0, 3.0])]
    assert mean_of_levels(*paired_improvement(x, y)).tolist() == [1.0]  # higher on both seeds
    assert unpaired_improvement(x, y) == 0.75  # 2 > 1, 2 < 3, 4 > 1, 4 > 3: three of the four pairs
    tie = paired_improvement([np.array([1.0, 1.0])], [np.array([1.0, 0.0])])
    assert tie[0].tolist() == [0.5, 1.0]  # a tie counts a half


def test_the_profile_is_rliables_score_distribution():
    from rliable import library

    from baselines.stats import profile

    strata = [np.array([-10.0, 0.2, 1.0, 1.5]), np.array([0.0, 1.0]), np.array([3.0])]
    taus = np.linspace(-1.0, 3.0, 17)
    expected = library.score_distributions(np.concatenate(strata), taus)
    assert profile(taus)(*strata).tolist() == list(expected)


def test_each_levels_iqm_is_rliables():
    from rliable import metrics

    from baselines.stats import aggregates

    strata = [np.arange(8.0), np.array([5.0, 1.0, 9.0, 2.0, 7.0, 3.0, 4.0, 0.5]), np.array([2.0]), np.arange(5.0)]
    got = aggregates(*strata)
    assert got[3:].tolist() == [metrics.aggregate_iqm(s) for s in strata]
    assert got[0] == metrics.aggregate_iqm(np.concatenate(strata))
    assert got[1] == metrics.aggregate_median(np.array([[s.mean() for s in strata]]))


def test_the_iqm_is_rliables_aggregate_iqm():
    from rliable import metrics

    from baselines.stats import iqm

    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 4, 7, 10, 100, 101):
        x = rng.standard_cauchy(n)
        assert iqm(x) == metrics.aggregate_iqm(x)  # the same function, bit for bit
    table = rng.normal(size=(10, 4))
    assert iqm(table, axis=0).tolist() == [metrics.aggregate_iqm(table[:, j]) for j in range(4)]
