"""``meshmark report``: the tables and plots of a finished run, in the layout of Wang et al. 2010.

Written to the output folder (CSV and Markdown for every table, ``report.md`` with all of them):

- ``baseline``: per model x method setting, capacity (payload bits, watermarked symbols),
  embedding and extraction time, d_MRMS and Hausdorff distance of the embedding in % of the
  bounding-box diagonal, MSDM2 when the run measured it;
- ``robustness``: rows = attack and level, one column per setting: mean BER where the method
  carries a payload, else mean rho (the header says which), and the row "average over geometry
  attacks" (:data:`GEOMETRY_FAMILIES`, every level weighted alike); ``robustness_rho``: the same
  with mean rho for every setting;
- with null-hypothesis rows (``bench.report.stats``): ``detection_fpr``, ``detection_thresholds``,
  ``detection_tpr``, ``detection_auc``;
- plots (``plots/``): robustness per attack family (``bench.report.plots.plot_results``), ROC curves per
  attack family (one panel per setting, one curve per level) and rho against the attack's
  distortion (``attack_mrms``) for the geometry attacks.

Only H1 rows enter the baseline and robustness tables. The report reads ``results.csv`` and, for
what each setting declared (capacity unit, blindness, self-check criterion, origin), the run's
``manifest.json`` (``bench.sweep.declared``): it never imports a method.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from . import damage, stats
from bench.sweep import declared
from bench.sweep.results import atomic_write_text, read_manifest, read_results, safe_name
from .tables import markdown, setting_labels

#: attack families averaged in the "average over geometry attacks" row and drawn in the scatter:
#: the attacks that change the geometry. Identity, similarity (rigid + scale) and reordering move no
#: point relative to the surface and every method survives them (the benchmark reports BER 0 for
#: them); cropping and remeshing are not in the Wang et al. 2010 set.
GEOMETRY_FAMILIES = ("noise", "smoothing", "quantization", "subdivision", "simplification")
AVERAGE_ROW = "average over geometry attacks"
ZERO_MRMS_PCT = 1e-8  # the scatter leaves out attacks whose d_MRMS (in %) is below this


# -- labels ---------------------------------------------------------------------------------------
def short_model_names(models) -> dict[str, str]:
    """Model as written in the config -> a short name: the file stem's first word, unless ambiguous."""
    models = list(dict.fromkeys(models))
    stems = {m: (m.split(":", 1)[1] if m.startswith("pymeshlab:") else Path(str(m)).stem) for m in models}
    first = {m: s.split("_")[0] for m, s in stems.items()}
    out = {}
    for m in models:
        clash = sum(f == first[m] for f in first.values()) > 1
        out[m] = stems[m] if clash else first[m]
    if len(set(out.values())) < len(out):  # stems clash too (same file name in two folders)
        out = {m: str(m) for m in models}
    return out


def level_labels(df: pd.DataFrame) -> pd.Series:
    """Per row: the level parameters that vary within the row's attack ('-' for a single level)."""
    parsed = df["level"].map(lambda s: json.loads(s) if isinstance(s, str) and s else {})
    labels = pd.Series("-", index=df.index, dtype=object)
    for attack, idx in df.groupby("attack", sort=False).groups.items():
        levels = parsed.loc[idx]
        keys = sorted(set().union(*[set(l) for l in levels]))
        varying = [k for k in keys if len({json.dumps(l.get(k)) for l in levels}) > 1]
        labels.loc[idx] = [", ".join(f"{k}={l.get(k)}" for k in varying) or "-" for l in levels]
    return labels


def prepare(df: pd.DataFrame) -> pd.DataFrame:
    """Short model names, ``setting`` and ``level_label`` columns, ``hypothesis`` filled."""
    d = df.copy()
    d["model"] = d["model"].map(short_model_names(d["model"]))
    d["setting"] = setting_labels(d) if len(d) else pd.Series(dtype=str)
    d["level_label"] = level_labels(d) if len(d) else pd.Series(dtype=str)
    d["hypothesis"] = stats.hypothesis(d)
    return d


def _has_payload(g: pd.DataFrame) -> bool:
    return bool(pd.to_numeric(g["ber"], errors="coerce").notna().any())


def _capacity_unit(g: pd.DataFrame) -> str:
    """What the setting's n_watermarked counts: the run's manifest says (``bench.sweep.declared``);
    for a run written before it, "bins" for Cho 2007 and "vertices" otherwise."""
    unit = g["capacity_unit"].iloc[0] if "capacity_unit" in g else None
    if isinstance(unit, str) and unit:
        return unit
    return "bins" if str(g["method"].iloc[0]).startswith("cho2007") else "vertices"


def declared_table(d: pd.DataFrame) -> pd.DataFrame:
    """Per setting: what the run's manifest says it declared (blindness, payload, capacity unit,
    self-check criterion, origin); empty when the manifest has none (``bench.sweep.declared``)."""
    if "selfcheck" not in d or not d["selfcheck"].notna().any():
        return pd.DataFrame()
    first = d[d["hypothesis"] == stats.H1].drop_duplicates("setting")
    return pd.DataFrame({"model": first["model"], "method setting": first["method_label"],
                         "blind": first["declared_blind"], "capacity unit": first["capacity_unit"],
                         "self-check": first["selfcheck"], "origin": first["origin"]}).fillna("")


# -- tables ---------------------------------------------------------------------------------------
def baseline(d: pd.DataFrame) -> pd.DataFrame:
    """Per setting: capacity, embedding and extraction cost, embedding distortion (H1 rows)."""
    h1 = d[d["hypothesis"] == stats.H1]
    rows = []
    for setting, g in h1.groupby("setting", sort=False):
        params = json.loads(g["method_params"].iloc[0]) if isinstance(g["method_params"].iloc[0], str) else {}
        ok = g[g["status"] == "ok"]
        per_key = g.drop_duplicates("key")
        n_wm = pd.to_numeric(ok["n_watermarked"], errors="coerce")
        bits = int(params.get("n_bits") or 0)
        m = int(n_wm.median()) if n_wm.notna().any() else None
        unit = _capacity_unit(g)
        if bits:
            capacity = f"{bits} bits" + (f" ({m} {unit})" if m is not None and m != bits else "")
        else:
            capacity = f"zero-bit ({m} {unit})" if m is not None else "zero-bit"
        row = {
            "model": g["model"].iloc[0], "method setting": g["method_label"].iloc[0], "setting": setting,
            "n_vertices": int(g["n_vertices"].iloc[0]) if pd.notna(g["n_vertices"].iloc[0]) else np.nan,
            "capacity": capacity, "payload_bits": bits, "n_watermarked": m if m is not None else np.nan,
            "keys": int(per_key["key"].nunique()),
            "t_embed_s": float(pd.to_numeric(per_key["t_embed_s"], errors="coerce").mean()),
            "t_extract_s": float(pd.to_numeric(ok["t_extract_s"], errors="coerce").mean()),
        }
        for col, name in (("embed_mrms", "d_MRMS_pct"), ("embed_hausdorff", "d_Hausdorff_pct")):
            if col in per_key:
                row[name] = 100 * float(pd.to_numeric(per_key[col], errors="coerce").mean())
        if "embed_msdm2" in per_key and pd.to_numeric(per_key["embed_msdm2"], errors="coerce").notna().any():
            row["MSDM2"] = float(pd.to_numeric(per_key["embed_msdm2"], errors="coerce").mean())
        rows.append(row)
    out = pd.DataFrame(rows)
    return out.drop(columns=["setting"]) if len(out) else out


def robustness(d: pd.DataFrame, score: str = "auto") -> tuple[pd.DataFrame, dict[str, str]]:
    """Wang et al. 2010 layout: attack x level rows, one column per setting; and {setting: score}.

    ``score='auto'``: mean BER for a setting with a payload, mean rho otherwise; ``'rho'``: mean
    rho for all. The last row averages the level means of the :data:`GEOMETRY_FAMILIES`.
    """
    h1 = d[(d["hypothesis"] == stats.H1) & (d["status"] == "ok")]
    settings = list(dict.fromkeys(h1["setting"]))
    which = {s: ("ber" if score == "auto" and _has_payload(h1[h1["setting"] == s]) else "rho") for s in settings}
    levels = h1[["attack", "attack_family", "level_label"]].drop_duplicates()
    table = levels.rename(columns={"level_label": "level"}).reset_index(drop=True)
    names = {}
    for s in settings:
        sub = h1[h1["setting"] == s]
        means = sub.groupby(["attack", "level_label"], sort=False)[which[s]].mean()
        col = f"{s}: {'BER' if which[s] == 'ber' else 'rho'}"
        names[s] = col
        table[col] = [means.get((a, l), np.nan) for a, l in zip(levels["attack"], levels["level_label"])]
    geo = table[table["attack_family"].isin(GEOMETRY_FAMILIES)]
    if len(geo):
        avg = {"attack": AVERAGE_ROW, "attack_family": "",
               "level": f"{len(geo)} levels: " + ", ".join(f for f in GEOMETRY_FAMILIES if f in set(geo["attack_family"]))}
        avg.update({names[s]: float(geo[names[s]].mean()) for s in settings})
        table = pd.concat([table, pd.DataFrame([avg])], ignore_index=True)
    return table.drop(columns=["attack_family"]), {s: which[s] for s in settings}


def winners(table: pd.DataFrame, which: dict[str, str]) -> pd.Series:
    """Per row, per model: the setting with the lowest BER (or highest rho, when all use rho)."""
    out = []
    cols = [c for c in table.columns if c not in ("attack", "level")]
    for _, r in table.iterrows():
        best = []
        models = dict.fromkeys(c.split(" / ")[0] for c in cols)
        for model in models:
            mc = [c for c in cols if c.startswith(model + " / ") and np.isfinite(r[c])]
            if len(mc) < 2:
                continue
            kinds = {c.rsplit(": ", 1)[1] for c in mc}
            if len(kinds) != 1:
                continue
            vals = np.array([r[c] for c in mc])
            b = vals.min() if kinds == {"BER"} else vals.max()
            hit = [c.rsplit(": ", 1)[0].split(" / ", 1)[1] for c, v in zip(mc, vals) if np.isclose(v, b)]
            best.append(f"{model}: {'tie' if len(hit) > 1 else hit[0]}")
        out.append("; ".join(best))
    return pd.Series(out, index=table.index)


# -- plots ----------------------------------------------------------------------------------------
def plot_roc(d: pd.DataFrame, out_dir: Path, formats=("png",)) -> list[Path]:
    from .plots import panel_grid, save_figure

    curves = stats.roc_curves(d)
    if not curves:
        return []
    aucs = stats.auc_table(d).set_index(["setting", "attack", "level"])["auc"]
    fam_of = dict(zip(d["attack"], d["attack_family"]))
    settings = list(dict.fromkeys(k[0] for k in curves))
    written = []
    for family in dict.fromkeys(fam_of[k[1]] for k in curves):
        keys = [k for k in curves if fam_of[k[1]] == family]
        fig, axes = panel_grid(len(settings), 4.2, 3.9)
        for ax, s in zip(axes, settings):
            for k in (k for k in keys if k[0] == s):
                fpr, tpr = curves[k]
                label = k[1] + ("" if k[2] == "-" else f" {k[2]}") + f" (AUC {aucs.get(k, np.nan):.3f})"
                ax.plot(fpr, tpr, drawstyle="default", marker=".", ms=3, lw=1.2, label=label)
            ax.plot([0, 1], [0, 1], color="0.6", ls=":", lw=1)
            ax.set_xlim(-0.02, 1.02)
            ax.set_ylim(-0.02, 1.02)
            ax.set_xlabel("false-positive rate (H0 rows)")
            ax.set_ylabel("true-positive rate")
            ax.set_title(s, fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, loc="lower right")
        fig.suptitle(f"ROC of rho, {family}", fontsize=10)
        fig.tight_layout()
        written += save_figure(fig, out_dir, f"roc_{family}", formats)
    return written


def plot_distortion_scatter(d: pd.DataFrame, out_dir: Path, formats=("png",)) -> list[Path]:
    """rho against the attacked mesh's d_MRMS (vs the watermarked mesh), geometry attacks, H1 rows."""
    from .plots import pyplot, save_figure

    plt = pyplot()

    h1 = d[(d["hypothesis"] == stats.H1) & (d["status"] == "ok") & d["attack_family"].isin(GEOMETRY_FAMILIES)]
    x = 100 * pd.to_numeric(h1.get("attack_mrms", pd.Series(index=h1.index, dtype=float)), errors="coerce")
    h1 = h1.assign(x=x)[np.isfinite(x)]
    # d_MRMS below 1e-8 % is rounding noise (midpoint subdivision moves no point): off a log axis
    zero = h1[h1["x"] <= ZERO_MRMS_PCT]
    h1 = h1[h1["x"] > ZERO_MRMS_PCT]
    if h1.empty:
        return []
    markers = dict(zip(GEOMETRY_FAMILIES, "osD^v"))
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (s, g) in enumerate(h1.groupby("setting", sort=False)):
        c = colours[i % len(colours)]
        for fam, gf in g.groupby("attack_family", sort=False):
            ax.scatter(gf["x"], gf["rho"], s=16, color=c, marker=markers.get(fam, "o"), alpha=0.75,
                       label=s if fam == g["attack_family"].iloc[0] else None)
    for fam, mk in markers.items():
        if fam in set(h1["attack_family"]):
            ax.scatter([], [], color="0.3", marker=mk, s=16, label=fam)
    ax.set_xscale("log")
    ax.set_xlabel("d_MRMS of the attack (% of the diagonal, attacked vs watermarked)")
    ax.set_ylabel("correlation ρ")
    ax.set_ylim(-1.05, 1.05)
    ax.axhline(0, color="0.6", lw=0.8)
    ax.grid(alpha=0.3, which="both")
    dropped = "" if zero.empty else (f"\n{len(zero)} points with d_MRMS ≈ 0 not shown "
                                      f"({', '.join(dict.fromkeys(zero['attack']))})")
    ax.set_title(f"robustness against distortion (geometry attacks, H1 rows){dropped}", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return save_figure(fig, out_dir, "robustness_vs_distortion", formats)


# -- the report -----------------------------------------------------------------------------------
def write_table(table: pd.DataFrame, out_dir: Path, name: str, floatfmt="{:.4g}", note: str | None = None) -> list[Path]:
    """``name.csv`` and ``name.md`` (the Markdown after ``note``, when given) in ``out_dir``."""
    md = markdown(table, floatfmt)
    paths = []
    for suffix, text in ((".csv", table.to_csv(index=False)), (".md", md if note is None else f"{note}\n\n{md}")):
        p = out_dir / f"{safe_name(name, 80)}{suffix}"
        atomic_write_text(p, text)
        paths.append(p)
    return paths


def write_report(results_csv: str | Path, out_dir: str | Path, plots: bool = True,
                 settings: list | None = None) -> list[Path]:
    """Read ``results_csv`` and write every table (CSV + Markdown), ``report.md`` and the plots.
    ``settings``: what each setting declared (``bench.sweep.declared``); default: the
    ``manifest.json`` beside the CSV, when there is one."""
    results_csv, out_dir = Path(results_csv), Path(out_dir)
    raw = read_results(results_csv)
    if settings is None:
        settings = declared.manifest_settings(read_manifest(results_csv.parent / "manifest.json"))
    raw = declared.attach(raw, settings)
    d = prepare(raw)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    sections = [f"# meshmark report: {results_csv}\n"]
    n_err = int((d["status"] != "ok").sum())
    counts = d["hypothesis"].value_counts().to_dict()
    sections.append(f"{len(d)} rows ({', '.join(f'{k}: {v}' for k, v in counts.items())}), {n_err} in error "
                    f"(left out of every table).\n")

    base = baseline(d)
    written += write_table(base, out_dir, "baseline")
    sections += ["## Baseline: capacity, cost, embedding distortion\n",
                 "Means over keys. d_MRMS and Hausdorff in % of the bounding-box diagonal; times in seconds "
                 "(extraction: mean over the H1 extractions).\n", markdown(base)]
    decl = declared_table(d)
    if len(decl):
        sections += ["### Settings as declared (manifest.json)\n",
                     "The self-check: the embedding's read-back from its own stored mesh (`exact`: rho 1 and BER 0; "
                     "`detect`: detected with a p-value below the method's bound; `off`: none).\n", markdown(decl)]

    rob, which = robustness(d)
    rob_md = rob.assign(best=winners(rob, which))
    written += write_table(rob_md, out_dir, "robustness", "{:.3f}")
    rob_rho, _ = robustness(d, score="rho")
    written += write_table(rob_rho, out_dir, "robustness_rho", "{:.3f}")
    sections += ["## Robustness (Wang et al. 2010 layout)\n",
                 "Mean over keys and trials of the H1 rows: BER for a setting with a payload, rho for a zero-bit one "
                 "(column header). `best`: lowest BER per model (ties within 1e-8 named `tie`). The last row "
                 f"averages the level means of the geometry attacks ({', '.join(GEOMETRY_FAMILIES)}), every level "
                 "weighted alike; identity, similarity and reordering are left out.\n",
                 markdown(rob_md, "{:.3f}"),
                 "### Mean rho, every setting\n", markdown(rob_rho, "{:.3f}")]

    eq = damage.equal_damage(d)
    if len(eq):
        written += write_table(eq, out_dir, "equal_damage", "{:.3g}")
        sections += ["## Attacks at equal damage\n",
                     "Attack entries calibrated to a target d_MRMS of the attacked mesh against the watermarked one "
                     "(`calibrate:` on an attack): the strength each attack needed (mean over cells) and the mean BER "
                     "(1 - rho for a zero-bit setting) per setting. d_MRMS in % of the diagonal.\n",
                     markdown(eq, "{:.3g}")]

    cov = stats.p_value_coverage(raw)
    if stats.has_null(d):
        fp = stats.false_positive_table(d)
        thr = stats.threshold_table(d)
        tpr = stats.tpr_table(d)
        au = stats.auc_table(d)
        for name, t in (("detection_fpr", fp), ("detection_thresholds", thr), ("detection_tpr", tpr),
                        ("detection_auc", au)):
            written += write_table(t, out_dir, name)
        sections += ["## Detection statistics\n",
                     "H0 rows: `h0_unwatermarked` (the same attack, same seed, on the unwatermarked original) and "
                     "`h0_wrong_key` (the attacked watermarked mesh read with a wrong key). Null rows of one key are "
                     "correlated across attacks (a mild attack leaves the extracted signs unchanged), so the "
                     "effective null sample is closer to `n_keys` than to `n`. See docs/detection-statistics.md.\n",
                     "### False positives at the detector's threshold\n", markdown(fp),
                     "### Thresholds for a target false-positive rate\n", markdown(thr),
                     "### True-positive rate at those thresholds\n", markdown(tpr, "{:.3g}"),
                     "### AUC (H1 rho against the same level's H0 rho)\n", markdown(au, "{:.3f}")]
    else:
        sections.append("## Detection statistics\n\nNo null-hypothesis rows in this run (config `null_runs`).\n")
    sections += ["### p-value coverage\n", markdown(cov)]

    if plots:
        from .plots import plot_results

        plot_dir = out_dir / "plots"
        h1 = d[d["hypothesis"] == stats.H1].drop(columns=["setting"])
        written += plot_results(h1, plot_dir, formats=("png",))
        written += plot_roc(d, plot_dir)
        written += plot_distortion_scatter(d, plot_dir)
        written += damage.plot_ber_vs_damage(d, plot_dir)
        rel = [p.relative_to(out_dir) for p in written if p.suffix == ".png"]
        sections += ["## Plots\n", "\n".join(f"![{p.stem}]({p})" for p in rel) + "\n"]

    p = out_dir / "report.md"
    atomic_write_text(p, "\n".join(sections))
    written.append(p)
    return written
