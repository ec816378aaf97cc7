"""The tables of docs/benchmark-reproduction.md, from the run folders that produced them.

    meshmark run configs/wang2010-venus.yaml      # -> results/wang2010-venus
    meshmark run configs/bin-population.yaml      # -> results/bin-population/run
    meshmark run configs/leaderboard.yaml         # -> results/leaderboard
    meshmark run configs/wang2010-venus-lambda.yaml --jobs 1   # -> results/wang2010-venus-lambda
    meshmark run configs/wang2010-venus-100k.yaml --jobs 1     # -> results/wang2010-venus-100k/run
    meshmark run configs/wang2010-venus-steps.yaml --jobs 1    # -> results/wang2010-venus-steps
    meshmark run configs/wang2011-geometric-targets.yaml --jobs 1   # -> results/wang2011-geometric-targets
    python examples/benchmark_reproduction.py [--venus DIR] [--bins DIR] [--five DIR] [--smoothing DIR] [--venus100k DIR]
        [--steps DIR] [--targets DIR]

Prints Markdown: (1) both published Venus rows of the Wang et al. 2010 benchmark beside ours,
cell by cell, with the difference; (2) Cho's BER against the vertices per bin; (3) the
five-method table under the Wang protocol with the winner of every attack level; (4) the smoothing
rows under both deformation factors λ, with the mean |difference| from the page for each.
The published values are the benchmark's results page as read in
``../shared/docs/wang2010-protocol.md`` (BER, mean of 5 trials).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

# (attack, level key, level value) -> (Cho Perceptual, Wang Perceptual, Cho Geometric, Wang Geometric)
PUBLISHED = {
    ("similarity", None): (0, 0, 0, 0),
    ("reorder", None): (0, 0, 0, 0),
    ("noise_uniform", 0.0005): (.01, 0, 0, .02),
    ("noise_uniform", 0.001): (.03, .01, .01, .15),
    ("noise_uniform", 0.003): (.13, .08, .10, .29),
    ("noise_uniform", 0.005): (.28, .16, .24, .40),
    ("smooth_laplacian", 5): (.10, 0, .06, .06),
    ("smooth_laplacian", 10): (.23, .01, .16, .18),
    ("smooth_laplacian", 30): (.38, .07, .34, .39),
    ("smooth_laplacian", 50): (.45, .14, .42, .51),
    ("quantize", 11): (0, 0, 0, .01),
    ("quantize", 10): (.04, .01, .02, .17),
    ("quantize", 9): (.14, .01, .06, .27),
    ("quantize", 8): (.26, .05, .18, .39),
    ("quantize", 7): (.46, .17, .41, .53),
    ("subdivide_midpoint", None): (.04, 0, .02, 0),
    ("subdivide_sqrt3", None): (.14, 0, .09, .01),
    ("subdivide_loop", None): (.16, 0, .09, .01),
}
PUBLISHED_DISTORTION = {"cho": ("MSDM 0.19", "d_MRMS 0.012 %"), "wang2011": ("MSDM 0.14", "d_MRMS 0.018 %")}
LEVEL_KEY = {"noise_uniform": "amplitude", "smooth_laplacian": "iterations", "quantize": "bits"}
NAMES = {"noise_uniform": "noise", "smooth_laplacian": "smoothing", "quantize": "quantization",
         "subdivide_midpoint": "subdivision midpoint", "subdivide_sqrt3": "subdivision sqrt3",
         "subdivide_loop": "subdivision Loop", "similarity": "similarity", "reorder": "reordering",
         "simplify": "simplification"}


def _rows(run: Path) -> pd.DataFrame:
    d = pd.read_csv(run / "results.csv")
    d = d[(d.hypothesis == "h1") & (d.status == "ok")].copy()
    d["model"] = [Path(m).stem.split("_")[0] + ("" if "loop" not in m else "_" + Path(m).stem.split("_")[-1])
                  for m in d.model]
    d["x"] = [json.loads(lv).get(LEVEL_KEY.get(a, ""), None) for a, lv in zip(d.attack, d.level)]
    if "edges_removed" in "".join(d.level):
        s = d.attack == "simplify"
        d.loc[s, "x"] = [json.loads(lv)["edges_removed"] for lv in d.level[s]]
    return d


def _label(attack: str, x) -> str:
    name = NAMES.get(attack, attack)
    if x is None or x != x:
        return name
    if attack == "noise_uniform":
        return f"{name} {x * 100:g} %"
    if attack == "simplify":
        return f"{name} {x * 100:g} %"
    return f"{name} {x:g}"


def side_by_side(run: Path, lam: float | None = 0.1) -> str:
    """Both published rows beside ours, cell by cell, and the mean |ours − page| of each row.

    A run with several smoothing λ (``configs/wang2010-venus-100k.yaml``) is read at ``lam``."""
    d = _rows(run)
    if lam is not None and (d.attack == "smooth_laplacian").any():
        smooth_lam = [json.loads(lv).get("lambda_") if a == "smooth_laplacian" else lam
                      for a, lv in zip(d.attack, d.level)]
        d = d[[x == lam for x in smooth_lam]]
    n_keys = d.key.nunique()
    ber = d.groupby(["method_label", "attack", "x"], dropna=False).ber.mean()
    out = []
    cols = [(c, name) for c, name in (("embed_mrms", "d_MRMS"), ("embed_msdm", "MSDM"), ("embed_msdm2", "MSDM2"))
            if c in d and d[c].notna().any()]
    emb = d.groupby("method_label")[[c for c, _ in cols]].mean()
    out.append(f"Embedding distortion reached (mean over the {n_keys} keys) and the published one:\n")
    out.append("| setting | " + " | ".join(n for _, n in cols) + " | published |\n| --- |" + " ---: |" * len(cols) + " --- |")
    for label in sorted(emb.index):
        fam = "wang2011" if label.startswith("wang2011") else "cho"
        pub = PUBLISHED_DISTORTION[fam][0 if label.endswith("perceptual") else 1]
        vals = [f"{emb.loc[label, c] * 100:.4f} %" if c == "embed_mrms" else f"{emb.loc[label, c]:.3f}" for c, _ in cols]
        out.append(f"| {label} | " + " | ".join(vals) + f" | {pub} |")
    means = []
    for proto, col_cho, col_wang in (("perceptual", 0, 1), ("geometric", 2, 3)):
        out.append(f"\n**{proto.capitalize()} protocol** (BER, mean of {n_keys} keys; difference = ours - published):\n")
        out.append("| attack | Cho published | Cho I (mean) | diff | Cho II (variance) | diff | Wang published | wang2011_moments | diff |")
        out.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        diffs = {"Cho I": [], "Cho II": [], "Wang": []}
        for (attack, x), pub in PUBLISHED.items():
            def get(label):
                try:
                    return float(ber.loc[(label, attack, x if x is not None else float("nan"))])
                except KeyError:
                    sub = ber.loc[label]
                    sub = sub[sub.index.get_level_values(0) == attack]
                    return float(sub.iloc[0]) if len(sub) == 1 else float("nan")
            c1, c2, w = get(f"cho-I-{proto}"), get(f"cho-II-{proto}"), get(f"wang2011-{proto}")
            pc, pw = pub[col_cho], pub[col_wang]
            for k, v, p in (("Cho I", c1, pc), ("Cho II", c2, pc), ("Wang", w, pw)):
                if v == v:
                    diffs[k].append(abs(v - p))
            out.append(f"| {_label(attack, x)} | {pc:.2f} | {c1:.3f} | {c1 - pc:+.3f} | {c2:.3f} | {c2 - pc:+.3f} | "
                       f"{pw:.2f} | {w:.3f} | {w - pw:+.3f} |")
        means.append(f"{proto.capitalize()}: " + ", ".join(f"{k} {sum(v) / len(v):.3f}" for k, v in diffs.items() if v))
    out.append("\nMean |ours − published| over the attack levels: " + "; ".join(means) + ".")
    return "\n".join(out)


def bin_population(run: Path) -> str:
    d = _rows(run)
    d["per_bin"] = d.n_vertices / 64
    models = d.groupby("model").n_vertices.first().sort_values()
    ber = d.groupby(["method_label", "model", "attack", "x"]).ber.mean()
    out = []
    for label in sorted(d.method_label.unique()):
        out.append(f"\n**{label}** (BER, mean of 5 keys; vertices per bin in the header):\n")
        out.append("| attack | " + " | ".join(f"{m} ({models[m] / 64:.0f})" for m in models.index) + " |")
        out.append("| --- |" + " ---: |" * len(models))
        for (attack, x) in d[["attack", "x"]].drop_duplicates().itertuples(index=False):
            vals = [ber.get((label, m, attack, x), float("nan")) for m in models.index]
            out.append(f"| {_label(attack, x)} | " + " | ".join(f"{v:.3f}" for v in vals) + " |")
        emb = d[d.method_label == label].groupby("model").embed_mrms.mean()
        out.append("| embedding d_MRMS | " + " | ".join(f"{emb[m] * 100:.4f} %" for m in models.index) + " |")
    return "\n".join(out)


def five_methods(run: Path) -> str:
    d = _rows(run)
    d["league"] = ["perceptual" if lb.endswith("perceptual") else "geometric" for lb in d.method_label]
    d["setting"] = [lb.rsplit("-", 1)[0] for lb in d.method_label]
    out = []
    for model in sorted(d.model.unique()):
        for league in ("geometric", "perceptual"):
            s = d[(d.model == model) & (d.league == league)]
            ber = s.groupby(["setting", "attack", "x"], dropna=False).ber.mean().unstack(0)
            settings = list(ber.columns)
            emb = s.groupby("setting")[["embed_mrms", "embed_msdm2"]].mean()
            out.append(f"\n**{model}, {league} protocol** (BER, mean of 5 keys; winner = lowest BER, ties listed):\n")
            out.append("| attack | " + " | ".join(settings) + " | winner |")
            out.append("| --- |" + " ---: |" * len(settings) + " --- |")
            out.append("| embedding d_MRMS | " + " | ".join(f"{emb.loc[c, 'embed_mrms'] * 100:.4f} %" for c in settings) + " | |")
            out.append("| embedding MSDM2 | " + " | ".join(f"{emb.loc[c, 'embed_msdm2']:.3f}" for c in settings) + " | |")
            order = [(a, x) for a, x in s[["attack", "x"]].drop_duplicates().itertuples(index=False)]
            for attack, x in order:
                row = ber.loc[(attack, x)] if (attack, x) in ber.index else ber.xs(attack, level=0).iloc[0]
                best = row.min()
                win = [c for c in settings if row[c] <= best + 1e-12]
                out.append(f"| {_label(attack, x)} | " + " | ".join(f"{row[c]:.3f}" for c in settings)
                           + f" | {', '.join(win) if len(win) < len(settings) else 'all'} |")
    return "\n".join(out)


ROWS = (("cho-I", "Cho I (mean)", 0, 2), ("cho-II", "Cho II (variance)", 0, 2), ("wang2011", "Wang", 1, 3))


def smoothing_lambda(run: Path) -> str:
    """Per published row and λ: our smoothing BER at 5/10/30/50 iterations and the mean |ours − page|."""
    d = _rows(run)
    d = d[d.attack == "smooth_laplacian"].copy()
    d["lam"] = [json.loads(lv)["lambda_"] for lv in d.level]
    ber = d.groupby(["method_label", "lam", "x"]).ber.mean()
    its = sorted(d.x.unique())
    lams = sorted(d.lam.unique())
    out = ["| row | protocol | λ | " + " | ".join(f"N = {n:g}" for n in its) + " | mean \\|ours − page\\| |",
           "| --- | --- | ---: |" + " ---: |" * len(its) + " ---: |"]
    for proto, col in (("perceptual", 0), ("geometric", 1)):
        for prefix, name, pc, pg in ROWS:
            pub = [PUBLISHED[("smooth_laplacian", n)][pc if col == 0 else pg] for n in its]
            out.append(f"| {name} | {proto} | page | " + " | ".join(f"{p:.2f}" for p in pub) + " | |")
            for lam in lams:
                ours = [float(ber.loc[(f"{prefix}-{proto}", lam, n)]) for n in its]
                mad = sum(abs(o - p) for o, p in zip(ours, pub)) / len(its)
                out.append(f"| | | {lam:g} | " + " | ".join(f"{o:.3f}" for o in ours) + f" | {mad:.3f} |")
    return "\n".join(out)


#: the attack parameter that holds each tool definition: (attack, parameter) -> (ours before, the tool's)
VARIANTS = {("subdivide_sqrt3", "relax"): ("simultaneous", "in_place"), ("subdivide_loop", "rule"): ("loop", "cgal3"),
            ("smooth_laplacian", "lambda_"): (0.03, 0.1)}


def _variant(attack: str, level: str):
    """The value of the tool-definition parameter of this attack level (None for the other attacks)."""
    for (a, name), _ in VARIANTS.items():
        if a == attack:
            return json.loads(level).get(name)
    return None


def _published_column(row: str, proto: str) -> int:
    """The index in a ``PUBLISHED`` value of a published row ("Cho I", "Cho II" or "Wang") and protocol."""
    return {"perceptual": 0, "geometric": 2}[proto] + (row == "Wang")


def row_means(d: pd.DataFrame, labels: dict, tool: dict) -> dict:
    """Mean |ours − page| per published row of ``d``: ``labels`` maps a row (e.g. ``("Cho I", "perceptual")``)
    to its method label; ``tool`` maps an attack to the variant read for it (``VARIANTS``), so the same run
    can be read under the earlier rules and under the tool's. Also every cell's BER, for the per-cell check."""
    d = d.assign(variant=[_variant(a, lv) for a, lv in zip(d.attack, d.level)])
    keep = [tool.get(a, v) == v for a, v in zip(d.attack, d.variant)]
    ber = d[keep].groupby(["method_label", "attack", "x"], dropna=False).ber.mean()
    out = {}
    for (row, proto), label in labels.items():
        col = _published_column(row, proto)
        cells = {}
        for (attack, x), pub in PUBLISHED.items():
            sub = ber.loc[label] if label in ber.index.get_level_values(0) else None
            if sub is None:
                break
            sub = sub[sub.index.get_level_values(0) == attack]
            if x is not None:
                sub = sub[sub.index.get_level_values(1) == x]
            if len(sub) == 1:
                cells[(attack, x)] = (float(sub.iloc[0]), pub[col])
        if len(cells) == len(PUBLISHED):
            out[(row, proto)] = (sum(abs(o - p) for o, p in cells.values()) / len(cells), cells)
    return out


def noise_floor(column: int, bits_ours: int, bits_page: int = 5 * 64) -> float:
    """The mean |ours − page| that sampling alone gives when both rows measure the same BER (the
    page's value p in every cell): E|X / n1 − Y / n2| with X ~ Bin(n1, p), Y ~ Bin(n2, p), n1 our
    bits per cell (64 x keys), n2 the page's (64 x 5 trials), averaged over the 18 cells. Bits of
    one embedding are treated as independent, so the true scatter is at least this."""
    import numpy as np
    from scipy.stats import binom

    total = 0.0
    for pub in PUBLISHED.values():
        p = pub[column]
        x, y = np.arange(bits_ours + 1), np.arange(bits_page + 1)
        px, py = binom.pmf(x, bits_ours, p), binom.pmf(y, bits_page, p)
        total += float(px @ np.abs(x[:, None] / bits_ours - y[None, :] / bits_page) @ py)
    return total / len(PUBLISHED)


def steps(run: Path, tool_run: Path, dense_run: Path) -> str:
    """Issue 22, item 5: the mean |ours − page| of each published row after each of the tool's definitions,
    in the order they were adopted: our subdivision rules and MSDM2 (``run``, read with the earlier rules),
    the tool's Loop and √3 (``run``, read with the tool's rules), MSDM for the Perceptual calibration
    (``tool_run``), the benchmark's density (``dense_run``, the 100.8 k Venus), and on that Venus the
    smoothing λ of the tool's dialog (0.03) instead of 0.1."""
    rows = [(r, proto) for proto in ("perceptual", "geometric") for r in ("Cho I", "Cho II", "Wang")]
    prefix = {"Cho I": "cho-I", "Cho II": "cho-II", "Wang": "wang2011"}

    def labels(msdm2: bool) -> dict:
        return {(r, proto): f"{prefix[r]}-{proto}" + ("-msdm2" if msdm2 and proto == "perceptual" else "")
                for r, proto in rows}

    before = {"subdivide_sqrt3": "simultaneous", "subdivide_loop": "loop", "smooth_laplacian": 0.1}
    tools = {"subdivide_sqrt3": "in_place", "subdivide_loop": "cgal3", "smooth_laplacian": 0.1}
    columns = []
    if (run / "results.csv").is_file():
        d = _rows(run)
        columns += [("our Loop/√3, MSDM2", row_means(d, labels(True), before)),
                    ("+ the tool's Loop/√3", row_means(d, labels(True), tools))]
    if (tool_run / "results.csv").is_file():
        columns.append(("+ MSDM (Perceptual)", row_means(_rows(tool_run), labels(False), tools)))
    if (dense_run / "results.csv").is_file():
        d = _rows(dense_run)
        columns += [("+ the 100.8 k Venus", row_means(d, labels(False), tools)),
                    ("(100.8 k, λ = 0.03)", row_means(d, labels(False), {**tools, "smooth_laplacian": 0.03}))]
    out = ["| row | " + " | ".join(name for name, _ in columns) + " | sampling floor, 5 keys / 2 keys |",
           "| --- |" + " ---: |" * (len(columns) + 1)]
    for r, proto in rows:
        vals = [f"{c[(r, proto)][0]:.3f}" if (r, proto) in c else "–" for _, c in columns]
        col = _published_column(r, proto)
        floor = f"{noise_floor(col, 5 * 64):.3f} / {noise_floor(col, 2 * 64):.3f}"
        out.append(f"| {r}, {proto.capitalize()} | " + " | ".join(vals) + f" | {floor} |")
    # issue 23's per-cell check: Wang's smoothing and subdivision cells within 0.10 of the page
    out.append("\nWang's smoothing and subdivision cells more than 0.10 from the page:\n")
    for name, c in columns:
        far = []
        for proto in ("perceptual", "geometric"):
            for (attack, x), (o, p) in c.get(("Wang", proto), (0, {}))[1].items():
                if attack.startswith(("smooth", "subdivide")) and abs(o - p) > 0.10:
                    far.append(f"{proto[0].upper()} {_label(attack, x)} {o:.3f} vs {p:.2f}")
        out.append(f"- {name}: " + ("; ".join(far) if far else "none"))
    return "\n".join(out)


def wang_targets(run: Path, dense_run: Path) -> str:
    """Issue 23: the Geometric row of Wang 2011 at several embedding distortions (``run``: labels
    ``wang2011@T``; ``dense_run``'s ``wang2011-geometric`` is the published 0.018 %), each cell and
    the mean |ours − page| of the row at each distortion."""
    ours = _rows(run)
    dense = _rows(dense_run)  # its 0.018 % row, on the same keys
    d = pd.concat([ours, dense[(dense.method_label == "wang2011-geometric") & dense.key.isin(set(ours.key))]])
    d = d[[a != "smooth_laplacian" or json.loads(lv).get("lambda_") == 0.1 for a, lv in zip(d.attack, d.level)]]
    emb = d.groupby("method_label").embed_mrms.mean().sort_values()
    labels = list(emb.index)
    means = {lb: row_means(d, {("Wang", "geometric"): lb}, {}) for lb in labels}
    out = ["| attack | page (0.018 %) | " + " | ".join(f"{emb[lb] * 100:.4f} %" for lb in labels) + " |",
           "| --- | ---: |" + " ---: |" * len(labels)]
    for (attack, x), pub in PUBLISHED.items():
        vals = []
        for lb in labels:
            cells = means[lb].get(("Wang", "geometric"), (0, {}))[1]
            vals.append(f"{cells[(attack, x)][0]:.3f}" if (attack, x) in cells else "–")
        out.append(f"| {_label(attack, x)} | {pub[3]:.2f} | " + " | ".join(vals) + " |")
    out.append("| mean \\|ours − page\\| | | " + " | ".join(
        f"{means[lb][('Wang', 'geometric')][0]:.3f}" if ("Wang", "geometric") in means[lb] else "–" for lb in labels) + " |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--venus", default="results/wang2010-venus")
    ap.add_argument("--bins", default="results/bin-population/run")
    ap.add_argument("--five", default="results/leaderboard")
    ap.add_argument("--smoothing", default="results/wang2010-venus-lambda")
    ap.add_argument("--venus100k", default="results/wang2010-venus-100k/run")
    ap.add_argument("--steps", default="results/wang2010-venus-steps")
    ap.add_argument("--targets", default="results/wang2011-geometric-targets")
    args = ap.parse_args()
    if (Path(args.targets) / "results.csv").is_file():
        print(f"## Wang 2011, Geometric, at several embedding distortions ({args.targets}, {args.venus100k})\n")
        print(wang_targets(Path(args.targets), Path(args.venus100k)))
        print()
    if (Path(args.steps) / "results.csv").is_file():
        print(f"## What each tool definition is worth ({args.steps}, {args.venus}, {args.venus100k})\n")
        print(steps(Path(args.steps), Path(args.venus), Path(args.venus100k)))
        print()
    for title, fn, path in (("Published rows beside ours", side_by_side, args.venus),
                            ("Published rows beside ours, the 100.8 k Venus (λ = 0.1)", side_by_side, args.venus100k),
                            ("Smoothing λ, the 100.8 k Venus", smoothing_lambda, args.venus100k),
                            ("Bin population", bin_population, args.bins),
                            ("Five methods, the Wang protocol", five_methods, args.five),
                            ("Smoothing λ", smoothing_lambda, args.smoothing)):
        if (Path(path) / "results.csv").is_file():
            print(f"## {title} ({path})\n")
            print(fn(Path(path)))
            print()


if __name__ == "__main__":
    main()
