"""Detection on the leaderboard: TPR at a fixed FPR, the FPR at a setting's own threshold, key dependence.

Used by ``bench.report.league_ranking`` when a league's rows hold null-hypothesis rows
(``hypothesis`` ``h0_unwatermarked`` / ``h0_wrong_key``, config ``null_runs``; see
``docs/detection-statistics.md``). Everything is per setting (model x method x parameters).

- **Operating thresholds** (:func:`operating_threshold`): the threshold on rho for a target FPR
  (:data:`FPRS`: 1 % and 0.1 %) is :func:`bench.report.stats.empirical_threshold` of the setting's
  null rho, **both kinds pooled** (an unwatermarked original and a wrong key are both false
  alarms) and **pooled over every attack of the run** (clean, i.e. ``none``, and attacked): a
  detector has one threshold whatever happened to the mesh. The per-attack variant takes the
  threshold from the null rows of the cell's own attack (all its levels) instead; the page shows
  its TPR beside the pooled one where the two differ. The ranking uses the pooled threshold.
  Deviation: when the null sample cannot resolve the FPR (n x FPR < 1, e.g. 66 null rows for
  1 %) the threshold is the **largest null rho** (no false alarm in the sample, FPR <= 1/n
  observed only) and a note says so; the field's benchmarks (WAVES, W-Bench) have thousands of
  negatives, a mesh sweep has tens to hundreds.
- **TPR** at a threshold t: the share of H1 rows with ``rho > t`` (detection is ``rho > t``, as
  in the methods). A cell's miss is ``1 - [rho > t]``; ``1 - TPR@1%FPR`` is the stratified mean
  of the misses (every geometry level weighted alike, as the BER), so the bootstrap interval and
  the paired test of ``bench.report.ranking_stats`` apply unchanged. The interval holds the
  threshold fixed: the uncertainty of the threshold itself (from the null sample) is not in it.
- **FPR at the setting's own threshold** (:func:`null_summary`): the share of its
  ``h0_unwatermarked`` and of its ``h0_wrong_key`` rows (all attacks) whose ``detected`` is true.
- **Key dependence** (:data:`KEY_DEPENDENCE_MIN`): with agreement ``a = rho`` (zero-bit) or
  ``a = 1 - 2 BER`` (multi-bit; 0 = chance, 1 = every bit), over every attack,
  ``D = 1 - mean(a | wrong key) / mean(a | right key)``: 1 when a wrong key reads chance, 0 when
  it reads as much as the right key. A setting is **flagged** ("detection does not depend on the
  key") when ``D < 0.5``: a wrong key reads more than half of what the right key reads. Not
  decided (no flag, ``D`` empty) when the right key itself reads little (``mean a < 0.1``).
- A multi-bit setting's **wrong-key BER**: the mean BER of its wrong-key rows over the geometry
  levels, weighted as its BER, shown beside it (about 0.5 for a method whose key matters).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from . import ranking_stats as rs
from . import stats
from .run_report import GEOMETRY_FAMILIES

FPRS = (0.01, 0.001)
RANK_FPR = 0.01  # the zero-bit ranking error is 1 - TPR at this FPR
KEY_DEPENDENCE_MIN = 0.5
MIN_AGREEMENT = 0.1
SCORE_TPR = f"1 - TPR@{100 * RANK_FPR:g}%FPR"
NOTE_NO_NULL = ("{settings}: no null rows (config `null_runs`), ranked by 1 - rho: the ranking ignores false "
                "positives.")


def fpr_label(fpr: float) -> str:
    return f"{100 * fpr:g}%"


def detected(col: pd.Series) -> pd.Series:
    """The ``detected`` cells as 1.0 / 0.0 (NaN when empty): a CSV read by pandas 2 or 3 gives bools,
    'true' / 'false' strings, or an object column with NaN."""
    table = {True: 1.0, False: 0.0, "true": 1.0, "false": 0.0, "True": 1.0, "False": 0.0}
    return col.map(lambda v: table.get(v, np.nan) if isinstance(v, (bool, np.bool_, str)) else np.nan).astype(float)


def operating_threshold(null_rho, fpr: float) -> tuple[float, bool]:
    """(threshold, resolved): ``stats.empirical_threshold`` of the null rho, or its largest value when
    the sample cannot resolve ``fpr`` (NaN without null rows)."""
    null = np.asarray(null_rho, dtype=float)
    null = null[np.isfinite(null)]
    if not len(null):
        return float("nan"), False
    t, ok = stats.empirical_threshold(null, fpr)
    return (t, True) if ok else (float(null.max()), False)


def _ok(d: pd.DataFrame, kinds) -> pd.DataFrame:
    rho = pd.to_numeric(d["rho"], errors="coerce")
    return d[(d["status"] == "ok") & d["hypothesis"].isin(kinds) & np.isfinite(rho)]


def _agreement(g: pd.DataFrame, zero_bit: bool) -> pd.Series:
    if zero_bit:
        return pd.to_numeric(g["rho"], errors="coerce")
    return 1.0 - 2.0 * pd.to_numeric(g["ber"], errors="coerce")


def _level_mean(g: pd.DataFrame, col: pd.Series) -> float:
    """Mean over the geometry levels of the level means of ``col`` (NaN without a geometry row)."""
    geo = g["attack_family"].isin(GEOMETRY_FAMILIES) & col.notna()
    if not geo.any():
        return float("nan")
    strata = (g.loc[geo, "attack"].astype(str) + "|" + g.loc[geo, "level_label"].astype(str)).to_numpy()
    return rs.stratified_mean(col[geo].to_numpy(dtype=float), strata)


def null_summary(d: pd.DataFrame) -> pd.DataFrame:
    """Per setting of the prepared rows ``d`` that has null rows: its thresholds at :data:`FPRS`
    (pooled and per attack), FPR at its own threshold per null kind, wrong-key BER, key dependence."""
    null = _ok(d, stats.H0_KINDS)
    h1 = _ok(d, (stats.H1,))
    rows = []
    for s, g in null.groupby("setting", sort=False):
        r1 = h1[h1["setting"] == s]
        zero_bit = not pd.to_numeric(d.loc[d["setting"] == s, "ber"], errors="coerce").notna().any()
        rho = pd.to_numeric(g["rho"], errors="coerce")
        row = {"setting": s, "n null": len(g), "thresholds": {}, "per attack": {}}
        for fpr in FPRS:
            row["thresholds"][fpr] = operating_threshold(rho, fpr)
            row["per attack"][fpr] = {a: operating_threshold(rho[ga.index], fpr) for a, ga in g.groupby("attack")}
        for kind, name in ((stats.H0_UNWATERMARKED, "FPR unwatermarked"), (stats.H0_WRONG_KEY, "FPR wrong key")):
            k = g[g["hypothesis"] == kind]
            row[name] = float(detected(k["detected"]).mean()) if len(k) and "detected" in k else np.nan
            row["n " + name[4:]] = len(k)
        wk = g[g["hypothesis"] == stats.H0_WRONG_KEY]
        row["wrong-key BER"] = np.nan if zero_bit or not len(wk) else _level_mean(wk, pd.to_numeric(wk["ber"], errors="coerce"))
        a1 = _agreement(r1, zero_bit).mean() if len(r1) else np.nan
        a0 = _agreement(wk, zero_bit).mean() if len(wk) else np.nan
        row["key dependence"] = float(1.0 - a0 / a1) if pd.notna(a0) and pd.notna(a1) and a1 >= MIN_AGREEMENT else np.nan
        row["key-independent"] = bool(row["key dependence"] < KEY_DEPENDENCE_MIN)
        rows.append(row)
    return pd.DataFrame(rows).set_index("setting") if rows else pd.DataFrame()


def misses(c: pd.DataFrame, info: pd.Series, fpr: float, per_attack: bool = False) -> np.ndarray:
    """``1 - [rho > t]`` of the cells ``c`` (one setting) at the threshold for ``fpr``: the pooled one,
    or that of each cell's attack (an attack without null rows: the pooled one)."""
    t_pooled = info["thresholds"][fpr][0]
    if per_attack:
        per = info["per attack"][fpr]
        t = np.array([per.get(a, (t_pooled,))[0] for a in c["attack"]], dtype=float)
    else:
        t = np.full(len(c), t_pooled)
    return 1.0 - (c["rho"].to_numpy(dtype=float) > t).astype(float)


def notes(r: pd.DataFrame) -> list[str]:
    """The league's notes on detection: zero-bit settings without null rows, thresholds the null sample
    cannot resolve, settings whose detection does not depend on their key."""
    out = []
    if not len(r):
        return out
    zero = r[r["score"] == "1 - rho"]
    if len(zero):
        out.append(NOTE_NO_NULL.format(settings=", ".join(zero["setting"])))
    if "n null" not in r:
        return out
    nulls = r[r["n null"].notna()]
    short: dict[tuple, list[float]] = {}  # the settings that cannot resolve an FPR -> those FPRs
    for fpr in FPRS:
        names = tuple(f"{s} ({int(n)} null rows)" for s, n, ok in
                      zip(nulls["setting"], nulls["n null"], nulls[f"resolved {fpr:g}"]) if not ok)
        if names:
            short.setdefault(names, []).append(fpr)
    for names, fprs in short.items():
        need = " and ".join(f"{fpr_label(f)} (needs {math.ceil(1 / f - 1e-9)})" for f in fprs)
        out.append(f"Too few null rows to resolve FPR {need}: {', '.join(names)}; their threshold there is the "
                   "largest null rho (no false alarm in the sample), and their TPR at it is a lower bound of the "
                   "TPR at that FPR.")
    for _, x in nulls[nulls["key-independent"] == True].iterrows():  # noqa: E712 (NaN where no null rows)
        out.append(f"**{x['setting']}: detection does not depend on the key**: a wrong key reads "
                   f"{100 * (1 - x['key dependence']):.0f} % of what the right key reads (key dependence "
                   f"{x['key dependence']:.2f} < {KEY_DEPENDENCE_MIN}; wrong-key FPR {x['FPR wrong key']:.2f} "
                   "at its own threshold).")
    return out
