"""Detection statistics of a results table: false positives, thresholds, ROC curves and AUC.

The scores are the correlations ``rho`` of the CSV. H1 rows (``hypothesis = h1``) are extractions
from a watermarked and attacked mesh with the right key; H0 rows are the null-hypothesis runs of
the runner (``h0_unwatermarked``: the same attack on the unwatermarked original; ``h0_wrong_key``:
the attacked watermarked mesh read with a wrong key). A CSV without a ``hypothesis`` column is all
H1. Every function groups by *method setting*, the ``setting`` column if the frame has one, else
:func:`bench.report.tables.setting_labels` (model / method label [varying parameters]).

Thresholds for a target false-positive rate (FPR) come from two places:

- the *empirical* null: the H0 rows' rho. The threshold is the smallest observed value ``t`` with
  at most ``floor(fpr * n)`` of the ``n`` null values above it; it is only given when
  ``n * fpr >= 1`` (a null sample of ``n`` values cannot resolve an FPR below ``1/n``; the note
  says so, with the largest null value);
- the *analytic* null of the method's detector (:data:`ANALYTIC_NULL`): for the paper's
  correlation detector rho ~ N(0, 1/m) over its m = ``n_watermarked`` ±1 symbols, so
  ``t = norm.isf(fpr) / sqrt(m)``; for Cho et al.'s methods the number of matching bits out of
  N is Binomial(N, 1/2) and rho = 2 matches / N - 1, so ``t = 2 c / N - 1`` with ``c`` the
  smallest count with ``P(matches > c) <= fpr`` (the FPR actually reached is reported too).

Detection is ``rho > t`` everywhere, as in the methods themselves. The detector's own threshold is
the ``threshold`` of ``method_params`` (default 0.5).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
from scipy import stats as st

H1, H0_UNWATERMARKED, H0_WRONG_KEY = "h1", "h0_unwatermarked", "h0_wrong_key"
H0_KINDS = (H0_UNWATERMARKED, H0_WRONG_KEY)
FPRS = (1e-3, 1e-6)

#: method name -> analytic model of its null distribution of rho
ANALYTIC_NULL = {
    "average_normal": "normal",       # rho ~ N(0, 1/m), m watermarked vertices (Sec. 2.5, Eq. 9)
    "cho2007_mean": "binomial",       # matching bits ~ Binomial(N, 1/2), N = n_bits
    "cho2007_variance": "binomial",
}


# -- rows ------------------------------------------------------------------------------------------
def hypothesis(df: pd.DataFrame) -> pd.Series:
    """The hypothesis of every row ('h1' where the CSV has no such column or an empty cell)."""
    if "hypothesis" not in df:
        return pd.Series(H1, index=df.index)
    return df["hypothesis"].fillna(H1).astype(str)


def h1_rows(df: pd.DataFrame) -> pd.DataFrame:
    return df[hypothesis(df) == H1]


def h0_rows(df: pd.DataFrame) -> pd.DataFrame:
    return df[hypothesis(df).isin(H0_KINDS)]


def has_null(df: pd.DataFrame) -> bool:
    return bool(len(h0_rows(df)))


def _prepared(df: pd.DataFrame) -> pd.DataFrame:
    """OK rows with finite rho, and the columns every table needs."""
    from .tables import level_label, setting_labels

    d = df[(df["status"] == "ok") & np.isfinite(pd.to_numeric(df["rho"], errors="coerce"))].copy()
    d["rho"] = d["rho"].astype(float)
    d["hypothesis"] = hypothesis(d)
    if "setting" not in d:
        d["setting"] = setting_labels(d) if len(d) else pd.Series(dtype=str)
    if "level_label" not in d:
        d["level_label"] = d["level"].map(level_label)
    d["threshold"] = d["method_params"].map(_param("threshold", 0.5)).astype(float)
    return d


def _param(name: str, default):
    def get(s):
        try:
            return json.loads(s).get(name, default) if isinstance(s, str) else default
        except ValueError:
            return default
    return get


# -- ROC and AUC -----------------------------------------------------------------------------------
def roc_curve(h1_scores, h0_scores) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ROC of the rule "score >= t" over every distinct score t, highest first.

    Returns ``(fpr, tpr, thresholds)``, starting at (0, 0) (threshold +inf) and ending at (1, 1).
    Tied scores give one point (a diagonal segment between the neighbouring points).
    """
    s1 = np.asarray(h1_scores, dtype=float).ravel()
    s0 = np.asarray(h0_scores, dtype=float).ravel()
    if not len(s1) or not len(s0):
        raise ValueError("ROC needs at least one H1 and one H0 score")
    t = np.unique(np.concatenate([s1, s0]))[::-1]
    # counts of scores >= t: searchsorted on the ascending sorted arrays
    a1, a0 = np.sort(s1), np.sort(s0)
    tp = len(a1) - np.searchsorted(a1, t, side="left")
    fp = len(a0) - np.searchsorted(a0, t, side="left")
    return (np.concatenate([[0.0], fp / len(a0)]), np.concatenate([[0.0], tp / len(a1)]),
            np.concatenate([[np.inf], t]))


def auc(h1_scores, h0_scores) -> float:
    """Area under the ROC curve = P(S1 > S0) + P(S1 = S0) / 2 (Mann-Whitney); NaN if a side is empty."""
    s1 = np.asarray(h1_scores, dtype=float).ravel()
    s0 = np.asarray(h0_scores, dtype=float).ravel()
    if not len(s1) or not len(s0):
        return float("nan")
    ranks = st.rankdata(np.concatenate([s1, s0]))  # average ranks: ties count one half
    u = ranks[: len(s1)].sum() - len(s1) * (len(s1) + 1) / 2.0
    return float(u / (len(s1) * len(s0)))


def roc_auc_trapezoid(fpr: np.ndarray, tpr: np.ndarray) -> float:
    """Trapezoidal area under a ROC polyline (equals :func:`auc` for the curve of :func:`roc_curve`)."""
    return float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2.0))


# -- thresholds ------------------------------------------------------------------------------------
def analytic_threshold(model: str, m: int, fpr: float) -> tuple[float, float]:
    """Threshold t on rho with P(rho > t | H0) <= fpr under the analytic null; (t, FPR reached).

    ``normal``: rho ~ N(0, 1/m), t = norm.isf(fpr) / sqrt(m) (FPR reached = fpr).
    ``binomial``: matches ~ Binomial(m, 1/2), rho = 2 matches / m - 1; t = 2 c / m - 1 with c the
    smallest count with P(matches > c) <= fpr. Returns (NaN, NaN) for an unknown model.
    """
    if m is None or not m > 0:
        return float("nan"), float("nan")
    m = int(m)
    if model == "normal":
        return float(st.norm.isf(fpr) / math.sqrt(m)), float(fpr)
    if model == "binomial":
        c = int(st.binom.isf(fpr, m, 0.5))
        while c > 0 and st.binom.sf(c - 1, m, 0.5) <= fpr:
            c -= 1
        while st.binom.sf(c, m, 0.5) > fpr:
            c += 1
        return 2.0 * c / m - 1.0, float(st.binom.sf(c, m, 0.5))
    return float("nan"), float("nan")


def analytic_fpr(model: str, m: int, threshold: float) -> float:
    """P(rho > threshold | H0) under the analytic null (NaN for an unknown model)."""
    if m is None or not m > 0:
        return float("nan")
    if model == "normal":
        return float(st.norm.sf(threshold * math.sqrt(m)))
    if model == "binomial":
        # rho > t  <=>  matches > m (1 + t) / 2
        bound = m * (1.0 + threshold) / 2.0
        return float(st.binom.sf(math.floor(bound + 1e-9), m, 0.5))
    return float("nan")


def empirical_threshold(h0_scores, fpr: float) -> tuple[float, bool]:
    """Smallest null value t with #(h0 > t) <= floor(fpr n); (t, resolved).

    Not resolved (NaN) when ``n * fpr < 1``: no observed value can certify so small an FPR.
    """
    s = np.sort(np.asarray(h0_scores, dtype=float).ravel())[::-1]
    n = len(s)
    if n == 0 or n * fpr < 1:
        return float("nan"), False
    k = int(math.floor(fpr * n + 1e-9))  # exceedances allowed
    return float(s[min(k, n - 1)]), True


def clopper_pearson_upper(k: int, n: int, level: float = 0.95) -> float:
    """One-sided upper confidence bound of a binomial proportion k/n."""
    if n == 0:
        return float("nan")
    return 1.0 if k >= n else float(st.beta.ppf(level, k + 1, n - k))


def _fmt_fpr(fpr: float) -> str:
    return f"{fpr:.0e}"


def _setting_meta(d: pd.DataFrame) -> pd.DataFrame:
    """Per setting: method, analytic model, m (median n_watermarked) and whether m varies."""
    rows = []
    for setting, g in d.groupby("setting", sort=False):
        m = pd.to_numeric(g["n_watermarked"], errors="coerce").dropna()
        method = g["method"].iloc[0]
        rows.append({"setting": setting, "method": method, "null_model": ANALYTIC_NULL.get(method, ""),
                     "m": int(m.median()) if len(m) else np.nan, "m_varies": bool(m.nunique() > 1),
                     "threshold": float(g["threshold"].iloc[0])})
    return pd.DataFrame(rows).set_index("setting") if rows else pd.DataFrame(
        columns=["method", "null_model", "m", "m_varies", "threshold"])


# -- tables ----------------------------------------------------------------------------------------
def false_positive_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per setting and H0 kind (and both together): how often the detector fires on H0 rows.

    Columns: n (rows), n_keys (distinct extraction keys), false_positives (rho > threshold),
    fpr, fpr_upper95 (one-sided Clopper-Pearson bound), fpr_analytic (the analytic null's FPR at
    the same threshold), rho_mean and rho_std of the null rows beside the analytic std
    (1/sqrt(m) for the normal model, sqrt(1/m) as well for the binomial one).
    """
    d = _prepared(df)
    meta = _setting_meta(d)
    h0 = d[d["hypothesis"].isin(H0_KINDS)]
    rows = []
    for setting, g in h0.groupby("setting", sort=False):
        info = meta.loc[setting]
        for kind, sub in [(k, g[g["hypothesis"] == k]) for k in H0_KINDS] + [("all h0", g)]:
            if not len(sub):
                continue
            fp = int((sub["rho"] > sub["threshold"]).sum())
            key_col = "extract_key" if "extract_key" in sub else "key"
            rows.append({
                "setting": setting, "null": kind, "n": len(sub), "n_keys": int(sub[key_col].nunique()),
                "threshold": info["threshold"], "false_positives": fp, "fpr": fp / len(sub),
                "fpr_upper95": clopper_pearson_upper(fp, len(sub)),
                "fpr_analytic": analytic_fpr(info["null_model"], info["m"], info["threshold"]),
                "rho_mean": float(sub["rho"].mean()), "rho_std": float(sub["rho"].std(ddof=1)) if len(sub) > 1 else np.nan,
                "rho_std_analytic": 1.0 / math.sqrt(info["m"]) if info["null_model"] and info["m"] > 0 else np.nan,
            })
    return pd.DataFrame(rows)


def threshold_table(df: pd.DataFrame, fprs=FPRS) -> pd.DataFrame:
    """Per setting and target FPR: the analytic and the empirical threshold on rho, with a note."""
    d = _prepared(df)
    meta = _setting_meta(d)
    h0 = d[d["hypothesis"].isin(H0_KINDS)]
    rows = []
    for setting, info in meta.iterrows():
        null = h0.loc[h0["setting"] == setting, "rho"].to_numpy()
        for fpr in fprs:
            t_an, fpr_an = analytic_threshold(info["null_model"], info["m"], fpr)
            t_emp, ok = empirical_threshold(null, fpr)
            if not len(null):
                note = "no H0 rows"
            elif ok:
                note = f"{len(null)} null rows, at most {int(math.floor(fpr * len(null) + 1e-9))} above"
            else:
                note = (f"{len(null)} null rows cannot resolve FPR {fpr:g} (needs >= {math.ceil(1 / fpr - 1e-9)}); "
                        f"largest null rho {null.max():.3g}")
            if info["m_varies"]:
                note += "; n_watermarked varies, analytic threshold at its median"
            rows.append({"setting": setting, "target_fpr": fpr, "null_model": info["null_model"] or "-",
                         "m": info["m"], "threshold_analytic": t_an, "fpr_analytic_reached": fpr_an,
                         "threshold_empirical": t_emp, "n_h0": len(null), "note": note})
    return pd.DataFrame(rows)


def _level_groups(d: pd.DataFrame):
    return d.groupby(["setting", "attack", "level_label"], sort=False)


def tpr_table(df: pd.DataFrame, fprs=FPRS) -> pd.DataFrame:
    """Per setting, attack and level: true-positive rate of the H1 rows at each threshold.

    tpr_default: at the detector's own threshold; tpr_analytic_<fpr> / tpr_empirical_<fpr>: at the
    thresholds of :func:`threshold_table` (NaN where that threshold is not available);
    fpr_default: the false-positive rate of the same level's H0 rows at the detector's threshold.
    """
    d = _prepared(df)
    thr = threshold_table(df, fprs).set_index(["setting", "target_fpr"]) if len(d) else None
    h0 = d[d["hypothesis"].isin(H0_KINDS)]
    h0_by = {k: g["rho"].to_numpy() for k, g in _level_groups(h0)}
    rows = []
    for (setting, attack, level), g in _level_groups(d[d["hypothesis"] == H1]):
        rho = g["rho"].to_numpy()
        row = {"setting": setting, "attack": attack, "level": level, "n_h1": len(rho),
               "tpr_default": float(np.mean(rho > g["threshold"].to_numpy()))}
        for fpr in fprs:
            t = thr.loc[(setting, fpr)]
            for kind in ("analytic", "empirical"):
                tk = t[f"threshold_{kind}"]
                row[f"tpr_{kind}_{_fmt_fpr(fpr)}"] = float(np.mean(rho > tk)) if np.isfinite(tk) else np.nan
        null = h0_by.get((setting, attack, level))
        row["n_h0"] = 0 if null is None else len(null)
        row["fpr_default"] = float(np.mean(null > g["threshold"].iloc[0])) if null is not None else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def auc_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per setting, attack and level: AUC of H1 rho against the same level's H0 rho (all, and per kind)."""
    d = _prepared(df)
    h0 = d[d["hypothesis"].isin(H0_KINDS)]
    h0_by = {k: g for k, g in _level_groups(h0)}
    rows = []
    for key, g in _level_groups(d[d["hypothesis"] == H1]):
        null = h0_by.get(key)
        s1 = g["rho"].to_numpy()
        row = {"setting": key[0], "attack": key[1], "level": key[2], "n_h1": len(s1),
               "n_h0": 0 if null is None else len(null),
               "auc": auc(s1, [] if null is None else null["rho"].to_numpy())}
        for kind in H0_KINDS:
            sub = [] if null is None else null.loc[null["hypothesis"] == kind, "rho"].to_numpy()
            row[f"auc_{kind[3:]}"] = auc(s1, sub)
        rows.append(row)
    return pd.DataFrame(rows)


def roc_curves(df: pd.DataFrame) -> dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray]]:
    """{(setting, attack, level): (fpr, tpr)} for every level that has H1 and H0 rows."""
    d = _prepared(df)
    h0_by = {k: g["rho"].to_numpy() for k, g in _level_groups(d[d["hypothesis"].isin(H0_KINDS)])}
    out = {}
    for key, g in _level_groups(d[d["hypothesis"] == H1]):
        if key in h0_by:
            fpr, tpr, _ = roc_curve(g["rho"].to_numpy(), h0_by[key])
            out[key] = (fpr, tpr)
    return out


def p_value_coverage(df: pd.DataFrame) -> pd.DataFrame:
    """Per method: OK rows and how many have a p-value (every method should fill it)."""
    d = df[df["status"] == "ok"]
    p = pd.to_numeric(d["p_value"], errors="coerce")
    return (pd.DataFrame({"method": d["method"], "has_p": p.notna()})
            .groupby("method", sort=False)["has_p"].agg(rows="size", with_p_value="sum").reset_index())
