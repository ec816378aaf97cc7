"""The numbers of one league (``bench.report.leaderboard``): errors with intervals, tracks, ranks
with ties, and the ranking by the area under the robustness-distortion curve.

A **cell** is one H1 row of a geometry attack (``GEOMETRY_FAMILIES``): model, setting, attack,
level, key and trial. Its error is the BER for a multi-bit setting. For a zero-bit setting with
null-hypothesis rows it is the miss ``1 - [rho > t]`` at the threshold ``t`` of FPR 1 % taken from
its null rows, so that its error is ``1 - TPR@1%FPR`` (``bench.report.league_detection``: the
threshold pooled over the attacks and both null kinds; TPR@0.1%FPR and the per-attack variant are
shown beside); without null rows it is ``1 - rho``, and a note says that this ranking ignores false
positives (a detector that fires on everything would score 0). A setting's
error is the mean over its levels of the level means (every level weighted alike, as
``bench.report.run_report.robustness``): a stratified mean (``bench.report.ranking_stats``), with
its 95 % bootstrap interval. Within one model, target and **track** (blind / non-blind x zero-bit
/ multi-bit) settings are ranked: a setting's rank is one plus the number of settings of its track
that beat it in the paired sign-flip test over their common cells (same attack, level, key index
and trial) at 5 %.

With two or more calibration targets of one metric, the settings of one method (same run, method
and parameters but the calibrated one) form a **curve**: error against the target. Its area is the
trapezoid rule over log10(target), divided by the log range: the mean error per factor of
distortion, so that each doubling of the distortion weighs the same. It is a stratified mean too
(stratum = target x level, weight = the target's trapezoid weight over its levels), with an
interval and a paired test over the cells common to two curves (target, attack, level, key index,
trial).
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from watermark.errors import MeshmarkError

from . import league_detection as ld
from . import ranking_stats as rs
from . import stats
from .run_report import GEOMETRY_FAMILIES, baseline

#: Family columns of the page: the geometry families (their mean is the ranking error) and the
#: attacks that know the method (issue 25: shown beside, not averaged into the error).
FAMILY_COLUMNS = (*GEOMETRY_FAMILIES, "adversary")

PAIR_ON = ["target", "attack", "level_label", "key_index", "trial"]
NOTE_ONE_TRACK = "only one setting in this track: it is shown, but there is nothing to rank it against."


def blindness(method: str, params: dict) -> str:
    """'yes' / 'no' from the method's registry entry (``Method.is_blind``): for a run whose manifest
    does not record what its settings declared (``bench.sweep.declared``, written before issue 35)."""
    from watermark.base import get_method

    try:
        m = get_method(method)
    except MeshmarkError:
        return "unknown (not installed)"
    return "yes" if m.is_blind(params) else "no"


def track_name(blind: str, zero_bit: bool, score: str | None = None) -> str:
    """The track's name; its score (``1 - rho`` or ``1 - TPR@1%FPR`` for zero-bit) is part of it, so that
    settings scored differently are never ranked against each other."""
    who = {"yes": "blind", "no": "non-blind"}.get(blind, "blindness unknown")
    return f"{who}, " + (f"zero-bit (score {score or '1 - rho'})" if zero_bit else "multi-bit (score BER)")


def cells(d: pd.DataFrame) -> pd.DataFrame:
    """The cells of the prepared rows ``d`` with their error, ``key_index`` and ``target`` (0 when uncalibrated)."""
    h1 = d[(d["hypothesis"] == stats.H1) & (d["status"] == "ok") & d["attack_family"].isin(FAMILY_COLUMNS)]
    if h1.empty:
        return pd.DataFrame(columns=["setting", *PAIR_ON, "attack_family", "rho", "err"])
    ber = pd.to_numeric(h1["ber"], errors="coerce")
    zero_bit = ber.groupby(h1["setting"]).transform(lambda s: s.isna().all())
    rho = pd.to_numeric(h1["rho"], errors="coerce")
    err = np.where(zero_bit, 1.0 - rho, ber)
    key_index = h1.groupby("setting", sort=False)["key"].transform(lambda k: pd.factorize(k)[0])
    return pd.DataFrame({"setting": h1["setting"], "target": h1["calib_target"].fillna(0.0).astype(float),
                         "attack": h1["attack"], "level_label": h1["level_label"], "key_index": key_index,
                         "trial": pd.to_numeric(h1["trial"], errors="coerce").fillna(0).astype(int),
                         "attack_family": h1["attack_family"], "rho": rho.astype(float),
                         "err": err.astype(float)}).dropna(subset=["err"])


def _strata(c: pd.DataFrame) -> np.ndarray:
    return (c["target"].astype(str) + "|" + c["attack"].astype(str) + "|" + c["level_label"].astype(str)).to_numpy()


def area_weights(targets) -> dict[float, float]:
    """Trapezoid weights over log10(target), summing to 1 (one target: weight 1)."""
    t = np.sort(np.unique(np.asarray(targets, dtype=float)))
    if len(t) < 2:
        return {float(v): 1.0 for v in t}
    x = np.log10(t)
    w = np.zeros(len(t))
    w[:-1] += np.diff(x) / 2
    w[1:] += np.diff(x) / 2
    return dict(zip(t.tolist(), (w / (x[-1] - x[0])).tolist()))


def _weights(c: pd.DataFrame, omega: dict | None) -> dict:
    """Stratum weights: every level alike, or ``omega[target]`` shared by that target's levels."""
    s = pd.Series(_strata(c)).drop_duplicates()
    if omega is None:
        return {k: 1.0 / len(s) for k in s}
    t = c.drop_duplicates(["target", "attack", "level_label"])["target"].to_numpy()
    per = pd.Series(t).value_counts()
    return {k: omega[float(tt)] / per[tt] for k, tt in zip(s, t)}


def estimate(c: pd.DataFrame, omega: dict | None = None) -> tuple[float, float, float]:
    """(stratified mean, 95 % low, high) of the cells ``c``."""
    if c.empty:
        return np.nan, np.nan, np.nan
    w, strata = _weights(c, omega), _strata(c)
    lo, hi = rs.bootstrap(c["err"].to_numpy(), strata, w)
    return rs.stratified_mean(c["err"].to_numpy(), strata, w), lo, hi


def paired(ca: pd.DataFrame, cb: pd.DataFrame, omega: dict | None = None) -> tuple[float, int]:
    """(p, n): the sign-flip test of a - b over their common cells (``PAIR_ON``), and their count."""
    m = ca[PAIR_ON + ["err"]].merge(cb[PAIR_ON + ["err"]], on=PAIR_ON, suffixes=("_a", "_b"))
    if m.empty:
        return np.nan, 0
    return rs.sign_flip_test((m["err_a"] - m["err_b"]).to_numpy(), _strata(m), _weights(m, omega)), len(m)


def rank_block(block: pd.DataFrame, unit: dict[str, pd.DataFrame], value: str, omega: dict | None = None) -> pd.DataFrame:
    """Rank the rows of one model x target x track (``unit[row id]``: its cells) by ``value``."""
    b = block.sort_values([value, "name"], kind="stable", na_position="last").reset_index(drop=True)
    ids = list(b["id"])
    n = len(ids)
    p = np.full((n, n), np.nan)
    counts = np.zeros((n, n), dtype=int)
    for i in range(n):
        for j in range(i + 1, n):
            p[i, j], counts[i, j] = paired(unit[ids[i]], unit[ids[j]], omega)
            p[j, i], counts[j, i] = p[i, j], counts[i, j]
    b["rank"] = rs.ranks(b[value].to_numpy(), p)
    b["p vs next"] = [p[i, i + 1] if i + 1 < n else np.nan for i in range(n)]
    b["n vs next"] = [float(counts[i, i + 1]) if i + 1 < n else np.nan for i in range(n)]
    return b


def curve_key(row: pd.Series) -> str:
    params = json.loads(row["method_params"]) if isinstance(row["method_params"], str) else {}
    params.pop(row.get("calib_param") or "alpha", None)
    return json.dumps([row["model"], row["run"], row["method"], params], sort_keys=True)


SEPARATORS = "-_@=/ "


def curve_name(labels) -> str:
    """The labels' common start up to a separator ('beat@0.01', 'beat-geometric' -> 'beat';
    'low@0.01', 'low@0.04' -> 'low'); all the labels when they share none."""
    labels = sorted(set(labels))
    if len(labels) == 1:
        return labels[0]
    common = labels[0]
    for lb in labels[1:]:
        while not lb.startswith(common):
            common = common[:-1]
    if not all(len(lb) > len(common) and lb[len(common)] in SEPARATORS for lb in labels):
        cut = max(common.rfind(c) for c in SEPARATORS)
        common = common[:cut] if cut >= 0 else ""
    return common.rstrip(SEPARATORS) or " / ".join(labels)


def _tpr_columns(row: dict, cs: pd.DataFrame, info: pd.Series) -> pd.DataFrame:
    """A zero-bit setting with null rows: ``row`` gains its TPR at each FPR, pooled and per attack, with
    intervals (the page shows the per-attack one where it differs); returns its cells with the miss at
    1 % FPR (pooled threshold) as their error."""
    geo = cs["attack_family"].isin(GEOMETRY_FAMILIES)
    for fpr in ld.FPRS:
        for per_attack, tag in ((False, ""), (True, " per attack")):
            hits = cs.assign(err=1.0 - ld.misses(cs, info, fpr, per_attack))  # the same estimator on 1 - miss
            name = f"TPR@{ld.fpr_label(fpr)}FPR{tag}"
            row[name], row[name + " lo"], row[name + " hi"] = estimate(hits[geo])
    return cs.assign(err=ld.misses(cs, info, ld.RANK_FPR))


def settings_table(d: pd.DataFrame, c: pd.DataFrame) -> tuple[pd.DataFrame, dict]:
    """One row per setting (error and families with intervals, baseline columns, track, curve, and
    with null rows the detection columns of ``bench.report.league_detection``)."""
    rows, unit = [], {}
    det = ld.null_summary(d)
    by_setting = dict(tuple(c.groupby("setting", sort=False)))
    h1 = d[d["hypothesis"] == stats.H1]
    for s, sub in h1.groupby("setting", sort=False):
        cs = by_setting.get(s, c.iloc[:0])
        first = sub.iloc[0]
        params = json.loads(first["method_params"]) if isinstance(first["method_params"], str) else {}
        base = baseline(sub)
        b = base.iloc[0] if len(base) else pd.Series(dtype=object)
        zero_bit = not pd.to_numeric(sub["ber"], errors="coerce").notna().any()
        declared = first.get("declared_blind")  # the run's manifest (bench.sweep.declared); else the registry
        blind = declared if isinstance(declared, str) else blindness(first["method"], params)
        row = {"id": s, "model": first["model"], "target": float(first["calib_target"]) if pd.notna(first["calib_target"]) else 0.0,
               "name": s.split(" / ", 1)[1], "method setting": s.split(" / ", 1)[1], "method": first["method"],
               "track": track_name(blind, zero_bit), "score": "1 - rho" if zero_bit else "BER", "blind": blind,
               "curve": curve_key(first), "run": first["run"], "setting": s}
        if s in det.index:
            info = det.loc[s]
            row.update({k: info[k] for k in ("n null", "FPR unwatermarked", "FPR wrong key", "wrong-key BER",
                                             "key dependence", "key-independent")})
            row.update({f"resolved {fpr:g}": info["thresholds"][fpr][1] for fpr in ld.FPRS})
            if zero_bit:
                cs = _tpr_columns(row, cs, info)
                row["score"], row["track"] = ld.SCORE_TPR, track_name(blind, zero_bit, ld.SCORE_TPR)
        geo = cs[cs["attack_family"].isin(GEOMETRY_FAMILIES)]  # the ranking error: geometry attacks only
        row["error"], row["error lo"], row["error hi"] = estimate(geo)
        for f in FAMILY_COLUMNS:
            cf = cs[cs["attack_family"] == f]
            if len(cf):
                row[f], row[f + " lo"], row[f + " hi"] = estimate(cf)
        row.update({"d_MRMS %": b.get("d_MRMS_pct", np.nan), "MSDM2": b.get("MSDM2", np.nan),
                    "capacity": b.get("capacity", ""), "t_embed s": b.get("t_embed_s", np.nan),
                    "t_extract s": b.get("t_extract_s", np.nan), "keys": b.get("keys", np.nan)})
        rows.append(row)
        unit[s] = geo
    return pd.DataFrame(rows), unit


def ranking(d: pd.DataFrame) -> tuple[pd.DataFrame, dict]:
    """Every setting of the league's prepared rows ``d``, ranked per target, model and track."""
    c = cells(d)
    t, unit = settings_table(d, c)
    if t.empty:
        return t, unit
    blocks = [rank_block(g, unit, "error") for _, g in t.groupby(["target", "model", "track"], sort=True)]
    r = pd.concat(blocks, ignore_index=True)
    return r.sort_values(["target", "model", "track", "rank", "error"], kind="stable").reset_index(drop=True), unit


def area_ranking(r: pd.DataFrame, unit: dict) -> pd.DataFrame:
    """Per model and track: every curve that has all the league's targets, ranked by its area."""
    targets = sorted(set(r["target"]))
    if len(targets) < 2:
        return pd.DataFrame()
    omega = area_weights(targets)
    rows, cunit = [], {}
    for key, g in r.groupby("curve", sort=False):
        if set(g["target"]) != set(targets):
            continue
        cs = pd.concat([unit[s] for s in g["setting"]], ignore_index=True)
        row = {"id": key, "model": g["model"].iloc[0], "track": g["track"].iloc[0], "name": curve_name(g["method setting"]),
               "method": g["method"].iloc[0]}
        row["method setting"] = row["name"]
        row["area"], row["area lo"], row["area hi"] = estimate(cs, omega)
        for tv, e in zip(g["target"], g["error"]):
            row[f"error at {tv:g}"] = e
        rows.append(row)
        cunit[key] = cs
    if not rows:
        return pd.DataFrame()
    a = pd.DataFrame(rows)
    blocks = [rank_block(g, cunit, "area", omega) for _, g in a.groupby(["model", "track"], sort=True)]
    return pd.concat(blocks, ignore_index=True)


def pareto_front(x, y) -> np.ndarray:
    """True where no other point has x <= and y <= with one of them strictly less (lower is better in both)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    le = (x[None, :] <= x[:, None]) & (y[None, :] <= y[:, None])
    lt = (x[None, :] < x[:, None]) | (y[None, :] < y[:, None])
    return ~np.any(le & lt, axis=1)
