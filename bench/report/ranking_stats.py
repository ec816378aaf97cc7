"""The statistics of the leaderboard: bootstrap intervals, paired tests, ranks that admit ties.

Every number the leaderboard ranks by is a **stratified mean**: the cells of a setting (one
model, attack, level, key and trial each) fall into strata (an attack level; with several
calibration targets, a target and a level), and the number is ``sum_s W_s * mean(cells of s)``
with fixed stratum weights ``W_s`` (every level weighted alike: ``W_s = 1 / L``). Within a
stratum, a cell is one of the run's independent units, a key x trial.

- :func:`bootstrap` resamples the units **within each stratum** (with replacement, as many as
  the stratum holds; Efron & Tibshirani 1993, Sec. 6 and 13, the stratified bootstrap) and returns the
  percentile interval of the stratified mean. The generator is seeded (:data:`SEED`): the same
  cells give the same interval, byte for byte.
- :func:`sign_flip_test` is the paired permutation (randomisation) test of Fisher (1935) on the
  differences of two settings over their common cells: under the null hypothesis that the two
  settings are exchangeable on each cell, the sign of each cell's difference is a fair coin, so
  the observed stratified mean difference is compared with the ones of :data:`FLIPS` random sign
  patterns (two-sided; ``p = (1 + #{|T*| >= |T|}) / (1 + FLIPS)``, which never reports 0, Phipson &
  Smyth 2010). Its statistic is exactly the difference of the two settings' errors.
- :func:`ranks` gives every setting ``1 + the number of settings that beat it``: a setting beats
  another when its error is lower and the test separates them at ``alpha``. Two settings that the
  test does not separate share a rank; ties need not be transitive (A ties B, B ties C, A beats C
  gives A 1, B 1, C 2).

Caveat (``docs/leaderboard.md``): the units of different levels share their key's embedding, so
they are not independent across strata. Both procedures treat them as independent, as the
stratification asks; a test that flips whole keys instead could not reach 5 % with fewer than six
keys (the smallest two-sided p of k keys is 2 / 2^k).
"""
from __future__ import annotations

import numpy as np

SEED = 20240  # the bootstrap and the sign flips: fixed, so the page is the same every time
RESAMPLES = 2000
FLIPS = 10000
ALPHA = 0.05
TEST_NAME = "paired sign-flip permutation test"


def _layout(strata, weights: dict | None):
    """Codes of ``strata``, their counts and the weight of each cell (``W_s / n_s``)."""
    codes, inverse, counts = np.unique(np.asarray(strata), return_inverse=True, return_counts=True)
    if weights is None:
        w = np.full(len(codes), 1.0 / len(codes))
    else:
        w = np.array([float(weights[c]) for c in codes])
    return inverse, counts, w[inverse] / counts[inverse]


def stratified_mean(values, strata, weights: dict | None = None) -> float:
    """``sum_s W_s * mean(values in s)`` (``weights`` ``{stratum: W_s}``; default 1 / number of strata)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return float("nan")
    _, _, cw = _layout(strata, weights)
    return float(values @ cw)


def bootstrap(values, strata, weights: dict | None = None, level: float = 0.95, resamples: int = RESAMPLES,
              seed: int = SEED) -> tuple[float, float]:
    """The percentile interval (``level``) of :func:`stratified_mean` under the stratified bootstrap."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return float("nan"), float("nan")
    inverse, counts, cw = _layout(strata, weights)
    order = np.argsort(inverse, kind="stable")  # cells grouped by stratum
    v, inv, cw = values[order], inverse[order], cw[order]
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])[inv]  # first cell of each cell's stratum
    u = np.random.default_rng(seed).random((resamples, v.size))
    draws = v[start + np.minimum((u * counts[inv]).astype(np.int64), counts[inv] - 1)]
    stat = draws @ cw
    lo, hi = np.quantile(stat, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def sign_flip_test(diff, strata, weights: dict | None = None, flips: int = FLIPS, seed: int = SEED) -> float:
    """Two-sided p-value of the paired sign-flip test of the stratified mean of ``diff``."""
    diff = np.asarray(diff, dtype=float)
    if diff.size == 0:
        return float("nan")
    _, _, cw = _layout(strata, weights)
    contrib = diff * cw
    observed = abs(contrib.sum())
    signs = np.where(np.random.default_rng(seed).random((flips, diff.size)) < 0.5, -1.0, 1.0)
    null = np.abs(signs @ contrib)
    tol = 1e-12 * max(np.abs(contrib).sum(), 1e-300)  # equal sums up to rounding count as "as extreme"
    return float((1 + np.count_nonzero(null >= observed - tol)) / (1 + flips))


def ranks(errors, pvalues, alpha: float = ALPHA) -> np.ndarray:
    """``1 +`` the number of settings with a lower error whose test against this one has p < ``alpha``.

    ``errors``: (n,); ``pvalues``: (n, n), symmetric (the diagonal is ignored). A NaN error ranks
    after every finite one; a NaN p-value (no common cell) separates by the error alone."""
    e = np.asarray(errors, dtype=float)
    p = np.asarray(pvalues, dtype=float)
    e_key = np.where(np.isnan(e), np.inf, e)
    lower = e_key[None, :] < e_key[:, None]  # [i, j]: j has the lower error than i
    separated = np.where(np.isnan(p), True, p < alpha)
    np.fill_diagonal(separated, False)
    return 1 + np.count_nonzero(lower & separated, axis=1)
