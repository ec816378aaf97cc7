"""bench.report.ranking_stats against cases computed by hand."""
from __future__ import annotations

import numpy as np
import pytest

from bench.report import ranking_stats as rs


def test_stratified_mean_weights_levels_alike():
    # level a: 0, 1 (mean 0.5); level b: 0.2 x 3 (mean 0.2) -> (0.5 + 0.2) / 2, not the cell mean 0.32
    values, strata = [0, 1, 0.2, 0.2, 0.2], ["a", "a", "b", "b", "b"]
    assert rs.stratified_mean(values, strata) == pytest.approx(0.35)
    assert rs.stratified_mean(values, strata, {"a": 0.25, "b": 0.75}) == pytest.approx(0.25 * 0.5 + 0.75 * 0.2)


def test_interval_of_a_constant_is_a_point():
    lo, hi = rs.bootstrap(np.full(12, 0.125), np.repeat([0, 1, 2], 4))
    assert lo == hi == pytest.approx(0.125)


def test_interval_of_two_units_spans_their_range():
    # one stratum {0, 1}: a resample's mean is 0, 0.5 or 1 with probability 1/4, 1/2, 1/4, so the
    # 2.5 % and 97.5 % quantiles are 0 and 1
    assert rs.bootstrap([0.0, 1.0], [0, 0]) == (0.0, 1.0)


def test_interval_is_stratified():
    # stratum a {0, 1} varies, stratum b is constant 0.2: the mean 0.5 m_a + 0.1 lies in [0.1, 0.6],
    # and both ends are reached; a bootstrap that mixed strata would draw 0.2 into a
    lo, hi = rs.bootstrap([0.0, 1.0, 0.2, 0.2], ["a", "a", "b", "b"])
    assert (lo, hi) == (pytest.approx(0.1), pytest.approx(0.6))


def test_interval_shrinks_with_more_units_and_covers_the_mean():
    rng = np.random.default_rng(1)
    small = rng.random(10)
    big = rng.random(1000)
    lo_s, hi_s = rs.bootstrap(small, np.zeros(10))
    lo_b, hi_b = rs.bootstrap(big, np.zeros(1000))
    assert lo_s < small.mean() < hi_s and lo_b < big.mean() < hi_b
    # the standard error of a mean of U(0, 1) is 0.2887 / sqrt(n): the 95 % interval is about 2 x 1.96 x that
    assert hi_b - lo_b == pytest.approx(2 * 1.96 * 0.2887 / np.sqrt(1000), rel=0.15)
    assert hi_s - lo_s > 5 * (hi_b - lo_b)


def test_bootstrap_and_test_are_deterministic():
    rng = np.random.default_rng(2)
    v, s = rng.random(40), np.repeat(np.arange(8), 5)
    assert rs.bootstrap(v, s) == rs.bootstrap(v, s)
    d = rng.normal(0.01, 0.05, 40)
    assert rs.sign_flip_test(d, s) == rs.sign_flip_test(d, s)


def test_identical_settings_tie():
    assert rs.sign_flip_test(np.zeros(30), np.repeat([0, 1, 2], 10)) == 1.0
    assert list(rs.ranks([0.2, 0.2], [[np.nan, 1.0], [1.0, np.nan]])) == [1, 1]


def test_worse_on_every_cell_by_a_margin_is_separated():
    # 20 cells, all differences positive: the exact two-sided p is 2 / 2^20; the Monte Carlo
    # estimate is then its floor, 1 / (1 + FLIPS)
    d = 0.05 + 0.01 * np.arange(20) / 20
    p = rs.sign_flip_test(d, np.repeat([0, 1, 2, 3], 5))
    assert p == pytest.approx(1 / (1 + rs.FLIPS))
    assert list(rs.ranks([0.1, 0.15], [[np.nan, p], [p, np.nan]])) == [1, 2]


def test_three_equal_differences_give_the_exact_p():
    # three cells, each +1: of the 8 sign patterns, 2 reach |sum| = 3, so p = 1/4
    p = rs.sign_flip_test([1.0, 1.0, 1.0], [0, 0, 0], flips=40000)
    assert p == pytest.approx(0.25, abs=0.01)


def test_ranks_admit_intransitive_ties():
    # A ties B, B ties C, A beats C: A and B share 1, C is beaten by A only
    p = np.array([[np.nan, 0.3, 0.01], [0.3, np.nan, 0.2], [0.01, 0.2, np.nan]])
    assert list(rs.ranks([0.1, 0.2, 0.3], p)) == [1, 1, 2]
    # a setting without an error ranks last
    assert list(rs.ranks([0.1, np.nan], [[np.nan, np.nan], [np.nan, np.nan]])) == [1, 2]
