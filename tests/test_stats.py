"""Detection statistics: the paper's null distribution, ROC/AUC, thresholds (bench.report.stats)."""
import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binom, norm

from bench.report import stats


# -- the null distribution of the paper's correlation detector --------------------------------------
@pytest.fixture(scope="module")
def marked_bunny(bunny):
    from watermark.base import get_method

    method = get_method("average_normal")
    wm, record = method.embed(bunny, 20240601, alpha=0.05, capacity=0.05)
    return method, wm, record


def _null_rhos(method, tested, record, original, keys):
    out = [method.extract(tested, dict(record, key=k), original) for k in keys]
    return np.array([r.rho for r in out]), out[0].n_watermarked


def test_wrong_key_rho_is_centred_with_spread_one_over_sqrt_m(marked_bunny, bunny):
    """H0 (wrong key): rho = mean of m products of independent +-1 chips: mean 0, std 1/sqrt(m)."""
    method, wm, record = marked_bunny
    n = 400
    rho, m = _null_rhos(method, wm, record, bunny, range(1, n + 1))
    assert m == len(record["selected"]) > 500
    sd = 1 / math.sqrt(m)
    assert abs(rho.mean()) < 4 * sd / math.sqrt(n)
    # the sample std of n normal values has relative standard error 1/sqrt(2n) = 3.5 %
    assert rho.std(ddof=1) == pytest.approx(sd, rel=0.15)
    # and the right key, for contrast
    assert method.extract(wm, record, bunny).rho == pytest.approx(1.0)


def test_unwatermarked_noisy_rho_is_centred_with_spread_one_over_sqrt_m(marked_bunny, bunny):
    """H0 (no watermark): noise displacements are independent of the chips of any key."""
    from attacks import apply_attack

    method, _, record = marked_bunny
    noisy = apply_attack("noise_uniform", bunny, 7, amplitude=0.003)
    n = 300
    rho, m = _null_rhos(method, noisy, record, bunny, range(10_000, 10_000 + n))
    sd = 1 / math.sqrt(m)
    assert abs(rho.mean()) < 4 * sd / math.sqrt(n)
    assert rho.std(ddof=1) == pytest.approx(sd, rel=0.2)
    # the analytic 1e-3 threshold is exceeded about 0.3 times in 300: never more than 4 times
    t, _ = stats.analytic_threshold("normal", m, 1e-3)
    assert (rho > t).sum() <= 4


# -- ROC and AUC ------------------------------------------------------------------------------------
def test_auc_perfectly_separated_is_one_and_reversed_zero():
    h1, h0 = [0.8, 0.9, 0.95], [0.1, -0.2, 0.3, 0.0]
    assert stats.auc(h1, h0) == 1.0
    assert stats.auc(h0, h1) == 0.0
    fpr, tpr, thr = stats.roc_curve(h1, h0)
    assert (fpr[0], tpr[0]) == (0.0, 0.0) and (fpr[-1], tpr[-1]) == (1.0, 1.0)
    assert any((f == 0.0 and t == 1.0) for f, t in zip(fpr, tpr))  # the corner (0, 1)
    assert np.isinf(thr[0])


def test_auc_identical_scores_is_one_half():
    s = [0.1, 0.4, 0.4, 0.7]
    assert stats.auc(s, s) == 0.5
    assert stats.auc([0.3] * 5, [0.3] * 7) == 0.5
    fpr, tpr, _ = stats.roc_curve(s, s)
    np.testing.assert_allclose(fpr, tpr)  # the diagonal
    assert stats.roc_auc_trapezoid(fpr, tpr) == pytest.approx(0.5)


def test_roc_and_auc_hand_computed():
    # pairs (h1 > h0): 0.9 beats both, 0.6 beats 0.3, 0.4 beats 0.3 -> 4 of 6
    h1, h0 = [0.9, 0.6, 0.4], [0.7, 0.3]
    assert stats.auc(h1, h0) == pytest.approx(4 / 6)
    fpr, tpr, thr = stats.roc_curve(h1, h0)
    np.testing.assert_allclose(thr[1:], [0.9, 0.7, 0.6, 0.4, 0.3])
    np.testing.assert_allclose(fpr, [0, 0, 0.5, 0.5, 0.5, 1])
    np.testing.assert_allclose(tpr, [0, 1 / 3, 1 / 3, 2 / 3, 1, 1])
    assert stats.roc_auc_trapezoid(fpr, tpr) == pytest.approx(4 / 6)
    # a tie counts one half: (0.5, 0.5) 1/2, the three other pairs 1 -> 3.5 / 4
    assert stats.auc([0.5, 0.8], [0.5, 0.2]) == pytest.approx(0.875)
    f, t, _ = stats.roc_curve([0.5, 0.8], [0.5, 0.2])
    assert stats.roc_auc_trapezoid(f, t) == pytest.approx(0.875)


def test_auc_of_empty_side_is_nan():
    assert math.isnan(stats.auc([0.5], []))
    with pytest.raises(ValueError):
        stats.roc_curve([], [0.1])


# -- thresholds -------------------------------------------------------------------------------------
@pytest.mark.parametrize("m", [64, 145, 1742])
@pytest.mark.parametrize("fpr", [1e-3, 1e-6])
def test_analytic_normal_threshold_is_norm_isf_over_sqrt_m(m, fpr):
    t, reached = stats.analytic_threshold("normal", m, fpr)
    assert t == pytest.approx(norm.isf(fpr) / math.sqrt(m), rel=1e-12)
    assert reached == fpr
    assert stats.analytic_fpr("normal", m, t) == pytest.approx(fpr, rel=1e-9)


def test_analytic_binomial_threshold_for_64_bits():
    # P(matches > 44) = 7.8e-4 <= 1e-3 < P(matches > 43) = 1.8e-3, so t = 2*44/64 - 1 = 0.375
    t, reached = stats.analytic_threshold("binomial", 64, 1e-3)
    assert t == 0.375
    assert reached == pytest.approx(binom.sf(44, 64, 0.5)) and reached <= 1e-3 < binom.sf(43, 64, 0.5)
    t6, reached6 = stats.analytic_threshold("binomial", 64, 1e-6)
    assert t6 == 2 * 50 / 64 - 1 and reached6 <= 1e-6 < binom.sf(49, 64, 0.5)
    # the detector's default threshold 0.5 fires at 49 or more matches
    assert stats.analytic_fpr("binomial", 64, 0.5) == pytest.approx(binom.sf(48, 64, 0.5))
    assert math.isnan(stats.analytic_threshold("unknown", 64, 1e-3)[0])


def test_empirical_threshold_needs_one_over_fpr_values():
    rng = np.random.default_rng(3)
    s = rng.normal(size=1000)
    t, ok = stats.empirical_threshold(s, 1e-3)
    assert ok and t == np.sort(s)[-2] and (s > t).sum() == 1
    t, ok = stats.empirical_threshold(s[:999], 1e-3)
    assert not ok and math.isnan(t)
    t, ok = stats.empirical_threshold(s, 1e-2)  # 10 exceedances allowed
    assert ok and (s > t).sum() == 10


def test_clopper_pearson_rule_of_three():
    assert stats.clopper_pearson_upper(0, 1000) == pytest.approx(3 / 1000, rel=0.01)


# -- the tables on a synthetic results frame ------------------------------------------------------
def _frame():
    """One setting of the paper's method (m = 100): h1 rho 0.8 / 0.2 at two noise levels, h0 rho."""
    rows = []
    base = {"model": "m", "method": "average_normal", "method_label": "an", "method_params": '{"threshold":0.5}',
            "status": "ok", "n_watermarked": 100, "attack_family": "noise", "attack": "noise_uniform", "key": 1}
    h0 = [-0.1, 0.0, 0.1, 0.3]
    for level, h1 in (('{"amplitude":0.001}', [0.8, 0.9]), ('{"amplitude":0.005}', [0.2, 0.35])):
        rows += [dict(base, level=level, hypothesis="h1", rho=r, extract_key=1) for r in h1]
        rows += [dict(base, level=level, hypothesis="h0_wrong_key", rho=r, extract_key=2 + i) for i, r in enumerate(h0)]
    return pd.DataFrame(rows).assign(p_value=0.5, ber=np.nan)


def test_tables_on_synthetic_frame():
    d = _frame()
    fp = stats.false_positive_table(d)
    allh0 = fp[fp["null"] == "all h0"].iloc[0]
    assert allh0["n"] == 8 and allh0["false_positives"] == 0 and allh0["fpr"] == 0
    assert allh0["rho_std_analytic"] == pytest.approx(0.1)
    thr = stats.threshold_table(d)
    assert thr["threshold_analytic"].tolist() == pytest.approx([norm.isf(1e-3) / 10, norm.isf(1e-6) / 10])
    assert thr["threshold_empirical"].isna().all() and thr["note"].str.contains("cannot resolve").all()
    tpr = stats.tpr_table(d)
    assert tpr["tpr_default"].tolist() == [1.0, 0.0]
    assert tpr["tpr_analytic_1e-03"].tolist() == [1.0, 0.5]  # threshold 0.309: 0.35 passes, 0.2 not
    au = stats.auc_table(d)
    # level 2: 0.2 beats 3 of 4 null values, 0.35 all 4 -> 7/8
    assert au["auc"].tolist() == pytest.approx([1.0, 7 / 8])
    assert au["auc_wrong_key"].tolist() == pytest.approx([1.0, 7 / 8])
    assert au["auc_unwatermarked"].isna().all()
    assert len(stats.roc_curves(d)) == 2


def test_without_hypothesis_column_everything_is_h1():
    d = _frame().drop(columns=["hypothesis"])
    assert len(stats.h1_rows(d)) == len(d) and not stats.has_null(d)
    assert stats.false_positive_table(d).empty
