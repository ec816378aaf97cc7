"""``meshmark leaderboard``: one ranking of every method setting of one or more run folders.

A run folder is what ``meshmark run`` writes: ``results.csv`` and ``manifest.json``. The rows of
all folders are pooled and split into **leagues**, one per calibration target (metric + target,
e.g. the Wang et al. 2010 "Geometric" protocol, d_MRMS = 0.02 % of the diagonal, and its
"Perceptual" one, MSDM2 = 0.15; Wang et al. 2010, Sec. 3): methods are only ranked against each
other at the same embedding distortion. Uncalibrated settings form one league of their own, with a
note that its methods are not at equal distortion.

Within a league, per model, a setting's **error** is the mean BER (``1 - rho`` for a zero-bit
setting: 0 = perfect, 1 = no correlation, 2 = inverted) over the geometry attacks
(``bench.report.run_report.GEOMETRY_FAMILIES``), every level weighted alike, exactly the "average over
geometry attacks" row of the report's robustness table (``bench.report.run_report.robustness``, whose level
means are reused here); the per-family columns are the means of the same level means within a
family. Beside it: embedding d_MRMS and MSDM2, capacity, embedding and extraction time
(``bench.report.run_report.baseline``) and blindness (the method's registry entry; the ``command`` method
says it in its ``blind`` parameter). Settings are ranked by error, ties share a rank.

Deviation from Wang et al. 2010: the benchmark reports per-attack tables and leaves the
aggregation to the reader; the single geometry average used for the ranking is ours (the same
average the report prints) and the per-family columns show what it hides.

Outputs (all through ``bench.sweep.results.atomic_write``): ``leaderboard.md``, ``leaderboard.tex``
(booktabs) and ``leaderboard.html``, one self-contained page (``bench.report.htmlpage``): sortable tables,
the Wang tables per model, the robustness curves per family, the robustness-vs-distortion scatter
and a shaded rendering of each setting's watermarked model with its MSDM2 local map. The
renderings embed again with the setting's first key, from the manifest's model path and the row's
``method_params`` with the calibrated ``strength`` put back into the calibrated parameter (the
manifest's config names it); when that is impossible (no manifest, a plugin method not installed
here, a model file that moved or changed) the page says why instead.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from watermark.errors import MeshmarkError

from . import stats
from .run_report import AVERAGE_ROW, GEOMETRY_FAMILIES, baseline, prepare, robustness, winners
from bench.sweep.results import atomic_write, read_results
from .tables import markdown

UNCALIBRATED = "uncalibrated"
METRIC_NAMES = {"mrms": "d_MRMS", "hausdorff": "d_Hausdorff", "msdm2": "MSDM2", "msdm": "MSDM"}
PROTOCOLS = {"mrms": "Geometric", "msdm2": "Perceptual", "msdm": "Perceptual"}
NOTE_UNCALIBRATED = ("These settings were not calibrated: each embeds at its own strength, so the methods are "
                     "**not at equal embedding distortion**; read the error beside the d_MRMS and MSDM2 columns.")
NOTE_ONE = "Only one method setting per model in this league: there is nothing to rank it against."


@dataclass
class Source:
    """One run folder: its rows and its manifest (None when the folder has none)."""

    path: Path
    name: str
    rows: pd.DataFrame
    manifest: dict | None


@dataclass
class League:
    key: str  # 'mrms=0.0002', 'msdm2=0.15' or UNCALIBRATED
    title: str
    notes: list[str]
    data: pd.DataFrame  # prepared rows (bench.report.run_report.prepare) of this league
    ranking: pd.DataFrame
    figures: dict[str, bytes] = field(default_factory=dict)  # plot name -> PNG
    renderings: list[dict] = field(default_factory=list)


# -- reading ----------------------------------------------------------------------------------------
def read_source(path: str | Path) -> Source:
    """A run folder (or its ``results.csv``); a one-line ``MeshmarkError`` when it is not one."""
    path = Path(path)
    csv_path = path if path.is_file() else path / "results.csv"
    if not csv_path.is_file():
        raise MeshmarkError(f"{path}: no results.csv here (write one with `meshmark run CONFIG --out {path}`)")
    rows = read_results(csv_path)
    manifest = None
    mpath = csv_path.parent / "manifest.json"
    if mpath.is_file():
        try:
            manifest = json.loads(mpath.read_text())
        except (OSError, ValueError) as exc:
            raise MeshmarkError(f"{mpath}: cannot read the manifest: {exc}") from None
        if not isinstance(manifest, dict):
            raise MeshmarkError(f"{mpath}: not a meshmark manifest (not a JSON object)")
    return Source(csv_path.parent, csv_path.parent.resolve().name, rows, manifest)


def _calibration_of(manifest: dict | None) -> dict[str, dict]:
    """method label -> its ``calibrate`` entry (metric, target, param), from the manifest's config."""
    methods = ((manifest or {}).get("config") or {}).get("methods") or []
    out = {}
    for m in methods:
        if isinstance(m, dict) and m.get("calibrate"):
            out[m.get("label") or m.get("name")] = m["calibrate"]
    return out


def pool(sources: list[Source]) -> pd.DataFrame:
    """All rows, with ``run``, ``model_path``, ``calib_metric``, ``calib_param`` and ``league``.

    A method label used by two run folders is renamed ``label (run)``: settings of different runs
    are never merged.
    """
    frames = []
    owners: dict[str, set] = {}
    for s in sources:
        for lb in s.rows["method_label"].dropna().unique():
            owners.setdefault(lb, set()).add(s.name)
    for s in sources:
        d = s.rows.copy()
        calib = _calibration_of(s.manifest)
        models = (s.manifest or {}).get("models") or {}
        d["run"] = s.name
        d["model_path"] = d["model"].map(lambda m: (models.get(m) or {}).get("path"))
        d["model_sha256"] = d["model"].map(lambda m: (models.get(m) or {}).get("sha256"))
        target = pd.to_numeric(d.get("calib_target", pd.Series(np.nan, index=d.index)), errors="coerce")
        # the manifest's target first: a row whose calibration failed has no calib_target but is of that league
        target = pd.Series([float(calib[lb]["target"]) if lb in calib and "target" in calib[lb] else t
                            for lb, t in zip(d["method_label"], target)], index=d.index, dtype=float)
        d["calib_target"] = target
        d["calib_metric"] = [None if pd.isna(t) else (calib.get(lb) or {}).get("metric", "unknown")
                             for lb, t in zip(d["method_label"], target)]
        d["calib_param"] = [calib[lb].get("param", "alpha") if lb in calib else None for lb in d["method_label"]]
        d["league"] = [UNCALIBRATED if pd.isna(t) else f"{m}={t:g}" for m, t in zip(d["calib_metric"], target)]
        d["method_label"] = [f"{lb} ({s.name})" if len(owners.get(lb, ())) > 1 else lb for lb in d["method_label"]]
        frames.append(d)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def league_title(key: str) -> str:
    if key == UNCALIBRATED:
        return "Uncalibrated (each setting at its own strength)"
    metric, target = key.split("=", 1)
    value = float(target)
    shown = f"{100 * value:g} % of the diagonal" if metric in ("mrms", "hausdorff") else f"{value:g}"
    protocol = PROTOCOLS.get(metric)
    return (f"{protocol}: " if protocol else "") + f"{METRIC_NAMES.get(metric, metric)} = {shown}"


# -- the ranking ------------------------------------------------------------------------------------
def _blind(method: str, params: dict) -> str:
    """'yes' / 'no' from the method's registry entry; the ``command`` method's ``blind`` parameter."""
    from watermark.base import get_method

    try:
        m = get_method(method)
    except MeshmarkError:
        return "unknown (not installed)"
    blind = params.get("blind", m.blind) if method == "command" else m.blind
    return "yes" if bool(blind) else "no"


def ranking(d: pd.DataFrame) -> pd.DataFrame:
    """Per model of the prepared rows ``d`` (one league): every setting ranked by its error."""
    out = []
    for model, dm in d.groupby("model", sort=False):
        table, which = robustness(dm)
        if "attack" not in table:
            continue
        family = dict(zip(dm["attack"], dm["attack_family"]))
        lev = table[table["attack"] != AVERAGE_ROW]
        fam = lev["attack"].map(family)
        for s, kind in which.items():
            col = f"{s}: {'BER' if kind == 'ber' else 'rho'}"
            err = (lambda v: v) if kind == "ber" else (lambda v: 1.0 - v)
            geo = lev[fam.isin(GEOMETRY_FAMILIES)][col]
            sub = dm[dm["setting"] == s]
            params = json.loads(sub["method_params"].iloc[0]) if isinstance(sub["method_params"].iloc[0], str) else {}
            base = baseline(sub)
            b = base.iloc[0] if len(base) else pd.Series(dtype=object)
            row = {"model": model, "method setting": s.split(" / ", 1)[1], "method": sub["method"].iloc[0],
                   "score": "BER" if kind == "ber" else "1 - rho",
                   "error": err(float(geo.mean())) if geo.notna().any() else np.nan}
            for f in GEOMETRY_FAMILIES:
                v = lev[fam == f][col]
                row[f] = err(float(v.mean())) if v.notna().any() else np.nan
            row.update({"d_MRMS %": b.get("d_MRMS_pct", np.nan), "MSDM2": b.get("MSDM2", np.nan),
                        "capacity": b.get("capacity", ""), "blind": _blind(sub["method"].iloc[0], params),
                        "t_embed s": b.get("t_embed_s", np.nan), "t_extract s": b.get("t_extract_s", np.nan),
                        "keys": b.get("keys", np.nan), "run": sub["run"].iloc[0], "setting": s})
            out.append(row)
    r = pd.DataFrame(out)
    if r.empty:
        return r
    r = r.drop(columns=[f for f in GEOMETRY_FAMILIES if r[f].isna().all()])  # families the runs did not attack
    r["rank"] = r.groupby("model")["error"].rank(method="min", na_option="bottom").astype(int)
    r = r.sort_values(["model", "rank", "method setting"], kind="stable").reset_index(drop=True)
    cols = ["rank"] + [c for c in r.columns if c != "rank"]
    return r[cols]


def leagues(sources: list[Source]) -> list[League]:
    """The leagues of the pooled rows, calibrated ones first (by metric and target)."""
    raw = pool(sources)
    if raw.empty:
        raise MeshmarkError(f"{', '.join(str(s.path) for s in sources)}: no rows in results.csv")
    d = prepare(raw)
    keys = sorted(set(d["league"]), key=lambda k: (k == UNCALIBRATED, k))
    out = []
    for k in keys:
        dl = d[d["league"] == k]
        r = ranking(dl)
        notes = [NOTE_UNCALIBRATED] if k == UNCALIBRATED else []
        if k != UNCALIBRATED and "unknown" in k:
            notes.append("The calibration metric is not in a manifest: the target is the CSV's calib_target.")
        if len(r) and r.groupby("model").size().max() < 2:
            notes.append(NOTE_ONE)
        bad = dl[(dl["status"] != "ok") & (dl["hypothesis"] == stats.H1)]
        if len(bad):
            per = bad.groupby("setting", sort=False).size()
            first = str(bad["error"].dropna().iloc[0]) if bad["error"].notna().any() else "no message"
            notes.append(f"{len(bad)} H1 rows in error are left out of every number "
                         f"({', '.join(f'{s}: {n}' for s, n in per.items())}; first: {first[:300]}).")
        if r.empty:
            notes.append("No successful H1 row in this league: nothing to rank.")
        out.append(League(k, league_title(k), notes, dl, r))
    return out


def wang_tables(lg: League) -> list[tuple[str, pd.DataFrame, pd.DataFrame]]:
    """Per model: (model, baseline table, robustness table with ``best``), as ``meshmark report``."""
    out = []
    for model, dm in lg.data.groupby("model", sort=False):
        rob, which = robustness(dm)
        if "attack" in rob:
            rob = rob.assign(best=winners(rob, which))
        out.append((model, baseline(dm), rob))
    return out


# -- figures ----------------------------------------------------------------------------------------
def _png(img: np.ndarray) -> bytes:
    import io

    from .plots import pyplot

    buf = io.BytesIO()
    pyplot().imsave(buf, img, format="png", metadata={"Software": None})
    return buf.getvalue()


def plots(lg: League) -> dict[str, bytes]:
    """Robustness curves per family (``bench.report.plots.plot_results``) and the scatter, as PNG bytes."""
    import tempfile

    from .plots import plot_results
    from .run_report import plot_distortion_scatter

    h1 = lg.data[lg.data["hypothesis"] == stats.H1]
    with tempfile.TemporaryDirectory() as tmp:
        paths = plot_results(h1.drop(columns=["setting"]), Path(tmp), formats=("png",))
        paths += plot_distortion_scatter(lg.data, Path(tmp))
        return {p.stem: p.read_bytes() for p in paths}


def _setting_mesh(sub: pd.DataFrame):
    """(original, watermarked, key) of one setting's key (the rows ``sub`` of that key), embedded again
    as the run did: the manifest's model (its SHA-256 checked), the row's ``method_params`` and, for
    a calibrated setting, the calibrated ``strength`` in the manifest's calibrated parameter."""
    from watermark.base import get_method
    from watermark.mesh import load_mesh

    row = sub.iloc[0]
    path = row.get("model_path")
    if not isinstance(path, str) or not path:
        raise MeshmarkError("no manifest.json (or the model is not in it): the model path is unknown")
    original = load_mesh(path)
    if isinstance(row.get("model_sha256"), str) and original.sha256 != row["model_sha256"]:
        raise MeshmarkError(f"{path} changed since the run (SHA-256 differs from the manifest's)")
    params = json.loads(row["method_params"]) if isinstance(row["method_params"], str) else {}
    key = int(row["key"])
    if pd.notna(row.get("calib_target")):
        if not isinstance(row.get("calib_param"), str) or pd.isna(row.get("strength")):
            raise MeshmarkError("calibrated, but the manifest does not say which parameter the strength is")
        params[row["calib_param"]] = float(row["strength"])
    wm, _ = get_method(row["method"]).embed(original, key, **params)
    return original, wm, key


def renderings(lg: League, px: int = 300, supersample: int = 2) -> list[dict]:
    """Per model: the original, then each setting's watermarked mesh shaded and its MSDM2 local map
    (one heat scale per model, ``bench.report.render.heat_scale``), from the fixed view of ``meshmark paper``."""
    from .render import HEAT_CMAP, camera_for, heat_scale, msdm2_local, raster, render

    h1 = lg.data[(lg.data["hypothesis"] == stats.H1) & (lg.data["status"] == "ok")]
    out = []
    for model, dm in h1.groupby("model", sort=False):
        done, original = [], None
        for s, sub in dm.groupby("setting", sort=False):
            sub = sub[sub["key"] == sub["key"].iloc[0]]
            item = {"model": model, "setting": s.split(" / ", 1)[1], "key": int(sub["key"].iloc[0])}
            try:
                original, wm, key = _setting_mesh(sub)
                local, value = msdm2_local(original, wm)
                run_value = pd.to_numeric(sub.get("embed_msdm2", pd.Series([np.nan])), errors="coerce").iloc[0]
                item.update(mesh=wm, local=local, msdm2=value, run_msdm2=float(run_value))
            except Exception as exc:  # noqa: BLE001 (the page says why instead of a rendering)
                why = str(exc).strip().splitlines()
                item["error"] = f"cannot embed this setting again: {why[0] if why else type(exc).__name__}"
            done.append(item)
        if original is None:
            out += done
            continue
        cam = camera_for(original, str(dm["model_path"].iloc[0] or model))
        top = heat_scale([i["local"] for i in done if "local" in i])
        out.append({"model": model, "setting": "original", "shaded": _png(render(original, cam, px, px, supersample))})
        for i in done:
            if "mesh" in i:
                r = raster(i.pop("mesh"), cam, px, px, supersample)
                i["shaded"] = _png(r.image())
                i["heat"] = _png(r.image(vertex_scalars=i.pop("local"), cmap=HEAT_CMAP, vmin=0, vmax=top))
                i["heat_max"] = top
            out.append(i)
    return out


# -- Markdown and LaTeX -----------------------------------------------------------------------------
RANK_COLUMNS = ["rank", "method setting", "score", "error", *GEOMETRY_FAMILIES, "d_MRMS %", "MSDM2", "capacity",
                "blind", "t_embed s", "t_extract s"]


def ranking_columns(r: pd.DataFrame) -> list[str]:
    return [c for c in RANK_COLUMNS if c in r.columns]


def to_markdown(lgs: list[League], sources: list[Source]) -> str:
    lines = ["# meshmark leaderboard\n", "Runs: " + ", ".join(f"`{s.path}`" for s in sources) + "\n",
             f"error = mean BER (1 - rho for a zero-bit setting) over the geometry attacks "
             f"({', '.join(GEOMETRY_FAMILIES)}), every level weighted alike; family columns: the same per family. "
             "d_MRMS in % of the bounding-box diagonal; times in seconds. Lower error ranks higher.\n"]
    for lg in lgs:
        lines.append(f"## {lg.title}\n")
        lines += [n + "\n" for n in lg.notes]
        for model, r in (lg.ranking.groupby("model", sort=False) if len(lg.ranking) else []):
            lines += [f"### {model}\n", markdown(r[ranking_columns(r)], "{:.4g}")]
    return "\n".join(lines)


def tex_escape(text) -> str:
    rep = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
           "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "ρ": r"$\rho$"}
    return "".join(rep.get(ch, ch) for ch in str(text))


def _tex_cell(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "--" if math.isnan(v) else f"{v:.3g}"
    return tex_escape(v)


def to_tex(lgs: list[League]) -> str:
    """One booktabs ``table`` per league and model (needs ``\\usepackage{booktabs}``)."""
    parts = ["% meshmark leaderboard; needs \\usepackage{booktabs}"]
    for lg in lgs:
        for model, r in (lg.ranking.groupby("model", sort=False) if len(lg.ranking) else []):
            cols = [c for c in ranking_columns(r) if c not in ("t_embed s", "t_extract s")]
            spec = "".join("r" if pd.api.types.is_numeric_dtype(r[c]) else "l" for c in cols)
            body = [" & ".join(_tex_cell(v) for v in row) + r" \\" for row in r[cols].itertuples(index=False)]
            note = " ".join(tex_escape(n.replace("**", "")) for n in lg.notes)
            parts += [r"\begin{table}[t]", r"\centering", r"\small",
                      rf"\caption{{{tex_escape(lg.title)}, {tex_escape(model)}: error = mean BER (1 $-$ $\rho$ for "
                      rf"zero-bit) over the geometry attacks, lower is better. {note}}}",
                      rf"\begin{{tabular}}{{{spec}}}", r"\toprule",
                      " & ".join(tex_escape(c) for c in cols) + r" \\", r"\midrule", *body, r"\bottomrule",
                      r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(parts) + "\n"


# -- entry point ------------------------------------------------------------------------------------
def write_leaderboard(dirs, out: str | Path, formats=("html", "tex", "md"), render: bool = True) -> list[Path]:
    """Read the run folders ``dirs`` and write ``leaderboard.<fmt>`` for each of ``formats`` into ``out``."""
    from .htmlpage import page

    dirs = [dirs] if isinstance(dirs, (str, Path)) else list(dirs)
    if not dirs:
        raise MeshmarkError("leaderboard: name at least one run folder")
    sources = [read_source(p) for p in dirs]
    lgs = leagues(sources)
    out = Path(out)
    written = []
    if "md" in formats:
        written.append(atomic_write(out / "leaderboard.md", to_markdown(lgs, sources)))
    if "tex" in formats:
        written.append(atomic_write(out / "leaderboard.tex", to_tex(lgs)))
    if "html" in formats:
        for lg in lgs:
            lg.figures = plots(lg)
            lg.renderings = renderings(lg) if render else []
        text = page(lgs, sources, [(lg, wang_tables(lg)) for lg in lgs], ranking_columns, GEOMETRY_FAMILIES)
        written.append(atomic_write(out / "leaderboard.html", text))
    return written
