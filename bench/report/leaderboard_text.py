"""The leaderboard's text: the sections of a league (headings, notes, tables), as Markdown and LaTeX.

``league_blocks`` lays out one league once: per target (a heading when the league has several),
per model and track, the ranking table; then, with several targets, the ranking by the area
under the trade-off curve. ``to_markdown`` and ``bench.report.htmlpage`` draw the same blocks;
an interval cell is a ``(value, low, high)`` tuple, shown ``0.036 [0.021, 0.052]``.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from . import league_detection as ld
from . import ranking_stats as rs
from . import stats
from .league_ranking import FAMILY_COLUMNS, NOTE_ONE_TRACK
from .run_report import GEOMETRY_FAMILIES

ERROR_LINE = ("error = mean BER (for a zero-bit setting 1 - TPR@1%FPR when the run has null rows, else 1 - rho) "
              "over the geometry attacks ({families}), every level weighted alike; family columns: the same per "
              "family. d_MRMS in % of the bounding-box diagonal; times in seconds. Lower error ranks higher.")
DETECTION_LINE = ("With null rows (config `null_runs`): TPR@FPR = share of the H1 rows with rho above the threshold "
                  "that the setting's null rows (unwatermarked originals under the same attacks and wrong keys, "
                  "pooled over every attack) put at that false-positive rate; 'per attack': the threshold from the "
                  "null rows of the cell's own attack, shown where it differs. FPR unwatermarked / wrong key: the "
                  "share of those null rows the setting's own detector calls detected. wrong-key BER: its BER "
                  f"read with a wrong key (0.5 when the key matters). key: the key dependence 1 - (agreement read "
                  f"with a wrong key) / (with the right key), agreement = rho or 1 - 2 BER; below "
                  f"{ld.KEY_DEPENDENCE_MIN} the setting is flagged KEY-INDEPENDENT.")
STATS_LINE = (f"Each error shows its 95 % interval [low, high]: a stratified bootstrap ({rs.RESAMPLES} resamples of "
              f"the keys x trials within every attack level, seed {rs.SEED}). Rank = 1 + the number of settings of "
              f"the same track that beat the setting in a {rs.TEST_NAME} over their common cells (same model, attack, "
              f"level, key index and trial; {rs.FLIPS} random sign patterns, seed {rs.SEED}) at 5 %: settings the "
              "test does not separate share a rank. 'vs next': that test's p against the next row, and n, the "
              "common cells. Blind and non-blind, zero-bit and multi-bit settings are ranked apart (tracks).")
AREA_LINE = ("Area: the error against the calibration target, integrated by the trapezoid rule over log10(target) "
             "and divided by the log range (the mean error per factor of distortion), with its interval and the same "
             "paired test over the cells common to two curves; only curves with every target of the league.")


def interval(v, lo, hi) -> tuple | float:
    return (float(v), float(lo), float(hi)) if pd.notna(v) else np.nan


def show_interval(c: tuple) -> str:
    return f"{c[0]:.3f} [{c[1]:.3f}, {c[2]:.3f}]"


def _vs_next(p, n) -> str:
    return "" if pd.isna(p) else f"p {p:.2g} (n {int(n)})"


def _shown(r: pd.DataFrame, c: str) -> bool:
    return c in r and bool(r[c].notna().any())


def _key_check(dep, flagged) -> str:
    if pd.isna(dep):
        return ""
    return f"KEY-INDEPENDENT ({dep:.2f})" if flagged is True else f"ok ({dep:.2f})"


def ranking_display(r: pd.DataFrame) -> pd.DataFrame:
    """The shown columns of one ranking block (intervals as tuples); with null rows, the detection
    columns of ``bench.report.league_detection`` (a per-attack TPR only where it differs from the pooled)."""
    out = pd.DataFrame({"rank": r["rank"].astype(int), "method setting": r["method setting"]})
    out["error"] = [interval(*v) for v in zip(r["error"], r["error lo"], r["error hi"])]
    if _shown(r, "wrong-key BER"):
        out["wrong-key BER"] = r["wrong-key BER"].to_numpy()
    for fpr in ld.FPRS:
        name = f"TPR@{ld.fpr_label(fpr)}FPR"
        for c in (name, name + " per attack"):
            if _shown(r, c) and (c == name or not np.allclose(r[c], r[name], equal_nan=True)):
                out[c] = [interval(*v) for v in zip(r[c], r[c + " lo"], r[c + " hi"])]
    for f in FAMILY_COLUMNS:
        if f in r and r[f].notna().any():
            out[f] = [interval(*v) for v in zip(r[f], r[f + " lo"], r[f + " hi"])]
    out["vs next"] = [_vs_next(p, n) for p, n in zip(r["p vs next"], r["n vs next"])]
    for c in ("FPR unwatermarked", "FPR wrong key"):
        if _shown(r, c):
            out[c] = r[c].to_numpy()
    if _shown(r, "key dependence"):
        out["key"] = [_key_check(v, f) for v, f in zip(r["key dependence"], r["key-independent"])]
    for c in ("d_MRMS %", "MSDM2", "capacity", "t_embed s", "t_extract s"):
        if c in r and (r[c].notna().any() if c != "capacity" else True):
            out[c] = r[c].to_numpy()
    return out


def area_display(a: pd.DataFrame, metric: str | None) -> pd.DataFrame:
    out = pd.DataFrame({"rank": a["rank"].astype(int), "method": a["name"]})
    out["area"] = [interval(*v) for v in zip(a["area"], a["area lo"], a["area hi"])]
    for c in sorted((c for c in a.columns if c.startswith("error at ")), key=lambda c: float(c.split()[-1])):
        t = float(c.split()[-1])
        out[f"error at {100 * t:g} %" if metric in ("mrms", "hausdorff") else c] = a[c].to_numpy()
    out["vs next"] = [_vs_next(p, n) for p, n in zip(a["p vs next"], a["n vs next"])]
    return out


def league_blocks(lg, i: int, target_title) -> list[tuple]:
    """('h', level, text) | ('note', text) | ('table', id, DataFrame, caption) | ('img', name), in page order."""
    out: list[tuple] = []
    r = lg.ranking
    several = len(lg.targets) > 1
    for ti, (target, rt) in enumerate(r.groupby("target", sort=True) if len(r) else []):
        if several:
            out.append(("h", 3, target_title(lg.metric, target)))
        for j, ((model, track), b) in enumerate(rt.groupby(["model", "track"], sort=False)):
            out.append(("h", 4 if several else 3, f"{model}: {track}"))
            if len(b) == 1:
                out.append(("note", f"{model}, {track}: {NOTE_ONE_TRACK}"))
            caption = f"{lg.title}, {target_title(lg.metric, target) + ', ' if several else ''}{model}, {track}"
            out.append(("table", f"rank-{i}-{ti}-{j}", ranking_display(b), caption))
    if len(lg.targets) > 1 and len(r):
        out += [("h", 3, "Trade-off: error against embedding distortion"), ("note", AREA_LINE), ("img", "tradeoff")]
        if not len(lg.area):
            out.append(("note", "No method has a setting at every target of this league: no area to rank by."))
        for j, ((model, track), b) in enumerate(lg.area.groupby(["model", "track"], sort=False)):
            out.append(("h", 4, f"{model}: {track}, ranked by area"))
            if len(b) == 1:
                out.append(("note", f"{model}, {track}: {NOTE_ONE_TRACK}"))
            out.append(("table", f"area-{i}-{j}", area_display(b, lg.metric), f"{lg.title}, {model}, {track}: area"))
    return out


def has_null(lgs) -> bool:
    """Whether any league holds null-hypothesis rows (the page then explains the detection columns)."""
    return any(bool(lg.data["hypothesis"].isin(stats.H0_KINDS).any()) for lg in lgs)


def _md_cell(v, fmt: str = "{:.4g}") -> str:
    if isinstance(v, tuple):
        return show_interval(v)
    if isinstance(v, (float, np.floating)):
        return "" if math.isnan(v) else fmt.format(v)
    return "" if v is None or v is pd.NA else str(v)


def markdown_table(df: pd.DataFrame) -> str:
    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(_md_cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def to_markdown(lgs, sources, target_title) -> str:
    lines = ["# meshmark leaderboard\n", "Runs: " + ", ".join(f"`{s.path}`" for s in sources) + "\n",
             ERROR_LINE.format(families=", ".join(GEOMETRY_FAMILIES)) + "\n", STATS_LINE + "\n"]
    if has_null(lgs):
        lines.append(DETECTION_LINE + "\n")
    for i, lg in enumerate(lgs):
        lines.append(f"## {lg.title}\n")
        lines += [n + "\n" for n in lg.notes]
        for b in league_blocks(lg, i, target_title):
            if b[0] == "h":
                lines.append("#" * b[1] + f" {b[2]}\n")
            elif b[0] == "note":
                lines.append(b[1] + "\n")
            elif b[0] == "table":
                lines.append(markdown_table(b[2]))
    return "\n".join(lines)


def tex_escape(text) -> str:
    rep = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
           "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "ρ": r"$\rho$"}
    return "".join(rep.get(ch, ch) for ch in str(text))


def _tex_cell(v) -> str:
    if isinstance(v, tuple):
        return tex_escape(show_interval(v))
    if isinstance(v, (float, np.floating)):
        return "--" if math.isnan(v) else f"{v:.3g}"
    return tex_escape(v)


def to_tex(lgs, target_title) -> str:
    """One booktabs ``table`` per league, target, model and track (needs ``\\usepackage{booktabs}``)."""
    parts = ["% meshmark leaderboard; needs \\usepackage{booktabs}"]
    for i, lg in enumerate(lgs):
        note = " ".join(tex_escape(n.replace("**", "")) for n in lg.notes)
        for b in league_blocks(lg, i, target_title):
            if b[0] != "table":
                continue
            df = b[2].drop(columns=[c for c in ("t_embed s", "t_extract s") if c in b[2]])
            spec = "".join("l" if c in ("method setting", "method", "capacity", "vs next") else "r" for c in df.columns)
            body = [" & ".join(_tex_cell(v) for v in row) + r" \\" for row in df.itertuples(index=False)]
            parts += [r"\begin{table}[t]", r"\centering", r"\small",
                      rf"\caption{{{tex_escape(b[3])}: error = mean BER (zero-bit: 1 $-$ TPR at 1 \% FPR with null rows, "
                      rf"else 1 $-$ $\rho$) over the geometry attacks with its 95 \% bootstrap interval, lower is better; equal ranks: the paired sign-flip "
                      rf"test does not separate them at 5 \%. {note}}}",
                      rf"\begin{{tabular}}{{{spec}}}", r"\toprule",
                      " & ".join(tex_escape(c) for c in df.columns) + r" \\", r"\midrule", *body, r"\bottomrule",
                      r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(parts) + "\n"
