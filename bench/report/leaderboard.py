"""``meshmark leaderboard``: one ranking of every method setting of one or more run folders.

A run folder is what ``meshmark run`` writes: ``results.csv`` and ``manifest.json``. Run folders
of one **protocol** (``bench.sweep.protocol``: the fingerprint of attacks, levels, trials, keys,
models, metrics and library versions in the manifest) are pooled; runs of different protocols are
kept apart and a note names what differs (``pooled=True``, ``--pool``: together, with that note).
The pooled rows are split into **leagues**, one per calibration metric (Wang et al. 2010, Sec. 3:
the "Geometric" protocol calibrates d_MRMS, the "Perceptual" one MSDM2): methods are only ranked
against each other at the same embedding distortion, at each **target** of the metric the league
holds. Uncalibrated settings form one league of their own, with a note that its methods are not
at equal distortion.

Within a league, per target, model and **track** (blind / non-blind x zero-bit / multi-bit), a
setting's **error** is the mean BER over the geometry attacks (``bench.report.run_report.GEOMETRY_FAMILIES``);
for a zero-bit setting ``1 - TPR@1%FPR`` when the run has null-hypothesis rows (the threshold from
the setting's null rows, ``bench.report.league_detection``), else ``1 - rho`` (0 = perfect, 1 = no
correlation, 2 = inverted; a note says that it ignores false positives),
every level weighted alike, the "average over geometry attacks" row of the report's robustness
table; the per-family columns average the same level means within a family. Each comes with a 95 %
bootstrap interval, and ranks admit ties decided by a paired test (``bench.report.league_ranking``,
``bench.report.ranking_stats``). With several targets, the settings of a method form a trade-off
curve (error against embedding distortion), drawn with the non-dominated front and ranked by its
area. Beside the error: embedding d_MRMS and MSDM2, capacity, embedding and extraction time
(``bench.report.run_report.baseline``); with null rows, each setting's FPR at its own threshold
(unwatermarked and wrong key), a multi-bit setting's wrong-key BER, TPR at 1 % and 0.1 % FPR, and
a flag on a setting whose detection does not depend on its key.

Deviation from Wang et al. 2010: the benchmark reports per-attack tables and leaves the
aggregation to the reader; the single geometry average used for the ranking is ours (the same
average the report prints) and the per-family columns show what it hides.

Outputs (all through ``bench.sweep.results.atomic_write``): ``leaderboard.md``, ``leaderboard.tex``
(booktabs), both laid out by ``bench.report.leaderboard_text``, and ``leaderboard.html``, one
self-contained page (``bench.report.htmlpage``): sortable tables, the trade-off figure, the Wang tables per model, the robustness curves per family, the robustness-vs-distortion scatter
and a shaded rendering of each setting's watermarked model with its MSDM2 local map. The
renderings embed again with the setting's first key, from the manifest's model path and the row's
``method_params`` with the calibrated ``strength`` put back into the calibrated parameter (the
manifest's config names it); when that is impossible (no manifest, a plugin method not loaded
here: ``--plugin`` loads it, a model file that moved or changed) the page says why instead.
Blindness (the tracks), capacity units, self-check criteria and origins are read from each run's
manifest (``bench.sweep.declared``), so a method need not be importable to be ranked; the
registry is asked only for a run written before the manifest recorded them.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from watermark.errors import MeshmarkError

from bench.sweep.protocol import differences as protocol_differences
from bench.sweep.protocol import fingerprint, from_manifest
from bench.sweep import declared
from bench.sweep.results import atomic_write, read_manifest, read_results

from . import league_detection, league_ranking, stats
from .leaderboard_text import (DETECTION_LINE, ERROR_LINE, STATS_LINE, has_null, league_blocks, to_markdown,
                               to_tex)
from .run_report import GEOMETRY_FAMILIES, baseline, prepare, robustness, winners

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
    key: str  # 'mrms', 'msdm2' or UNCALIBRATED; '#i' follows for protocol group i when runs differ
    title: str
    notes: list[str]
    data: pd.DataFrame  # prepared rows (bench.report.run_report.prepare) of this league
    ranking: pd.DataFrame  # bench.report.league_ranking.ranking: per target, model and track
    area: pd.DataFrame  # league_ranking.area_ranking (empty with one target)
    metric: str | None  # the calibration metric (None: uncalibrated)
    targets: list[float]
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
    manifest = read_manifest(csv_path.parent / "manifest.json")
    return Source(csv_path.parent, csv_path.parent.resolve().name, rows, manifest)


def _calibration_of(manifest: dict | None) -> dict[str, dict]:
    """method label -> its ``calibrate`` entry (metric, target, param), from the manifest's config."""
    methods = ((manifest or {}).get("config") or {}).get("methods") or []
    out = {}
    for m in methods:
        if isinstance(m, dict) and m.get("calibrate"):
            out[m.get("label") or m.get("name")] = m["calibrate"]
    return out


def protocol_groups(sources: list[Source], pooled: bool = False) -> tuple[list[int], list[str], list[str]]:
    """Per source, its protocol group (``bench.sweep.protocol``: runs of one fingerprint share one),
    the fingerprint of each group, and a note per group after the first naming what differs from
    the first. ``pooled``: every source in group 0, and the notes say what the pooled runs do not share."""
    protos = [from_manifest(s.manifest) for s in sources]
    prints = [fingerprint(p) if p is not None else "unknown" for p in protos]
    order = list(dict.fromkeys(prints))
    group = [0 if pooled else order.index(f) for f in prints]
    notes = []
    first = protos[prints.index(order[0])]
    for f in order[1:]:
        p = protos[prints.index(f)]
        runs = ", ".join(s.name for s, g in zip(sources, prints) if g == f)
        what = ("a run without a manifest has no protocol to compare" if p is None or first is None
                else "; ".join(protocol_differences(first, p)))
        if pooled:
            notes.append(f"Pooled (--pool): run(s) {runs} (protocol {f}) differ from protocol {order[0]}: {what}.")
        else:
            notes.append(f"Protocol {f} (run(s) {runs}) differs from protocol {order[0]}: {what}.")
    return group, [order[0]] if pooled else order, notes


def pool(sources: list[Source], pooled: bool = False) -> pd.DataFrame:
    """All rows, with ``run``, ``model_path``, ``calib_metric``, ``calib_param``, ``protocol`` and ``league``.

    A method label used by two run folders is renamed ``label (run)``: settings of different runs
    are never merged. The league is the protocol group and the calibration metric (or uncalibrated).
    """
    frames = []
    owners: dict[str, set] = {}
    groups, prints, _ = protocol_groups(sources, pooled)
    for s in sources:
        for lb in s.rows["method_label"].dropna().unique():
            owners.setdefault(lb, set()).add(s.name)
    for s, gi in zip(sources, groups):
        d = declared.attach(s.rows, declared.manifest_settings(s.manifest))  # blindness etc. as the run declared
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
        # the league from this list, not from the column: pandas 3 stores the column as its string
        # dtype, where a missing metric reads back as NaN, not None
        metrics = [None if pd.isna(t) else (calib.get(lb) or {}).get("metric", "unknown")
                   for lb, t in zip(d["method_label"], target)]
        d["calib_metric"] = pd.Series(metrics, index=d.index, dtype=object)
        d["calib_param"] = pd.Series([calib[lb].get("param", "alpha") if lb in calib else None
                                      for lb in d["method_label"]], index=d.index, dtype=object)
        d["protocol"] = prints[gi]
        tag = f"#{gi}" if len(prints) > 1 else ""
        d["league"] = [(UNCALIBRATED if m is None else m) + tag for m in metrics]
        d["method_label"] = [f"{lb} ({s.name})" if len(owners.get(lb, ())) > 1 else lb for lb in d["method_label"]]
        frames.append(d)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def declared_note(dl: pd.DataFrame) -> list[str]:
    """One note naming what each method setting of the league declared in its run's manifest
    (``bench.sweep.declared``: blindness, payload, capacity unit, self-check criterion, origin);
    none when no manifest records it."""
    if "declared" not in dl or not dl["declared"].notna().any():
        return []
    first = dl[dl["declared"].notna()].drop_duplicates("method_label")
    return ["Settings as declared (manifest): " + "; ".join(f"{lb}: {t}" for lb, t in
                                                             zip(first["method_label"], first["declared"])) + "."]


def target_title(metric: str | None, target: float) -> str:
    if metric is None:
        return "Uncalibrated (each setting at its own strength)"
    shown = f"{100 * target:g} % of the diagonal" if metric in ("mrms", "hausdorff") else f"{target:g}"
    return (f"{PROTOCOLS[metric]}: " if metric in PROTOCOLS else "") + f"{METRIC_NAMES.get(metric, metric)} = {shown}"


def league_title(metric: str | None, targets: list[float], protocol: str | None = None) -> str:
    if metric is None or len(targets) == 1:
        title = target_title(metric, targets[0] if targets else 0.0)
    else:
        unit = " % of the diagonal" if metric in ("mrms", "hausdorff") else ""
        scale = 100 if unit else 1
        title = ((f"{PROTOCOLS[metric]}: " if metric in PROTOCOLS else "") + f"{METRIC_NAMES.get(metric, metric)} = "
                 + ", ".join(f"{scale * t:g}" for t in targets) + unit + f" ({len(targets)} targets)")
    return title + (f" [protocol {protocol}]" if protocol else "")


def leagues(sources: list[Source], pooled: bool = False) -> list[League]:
    """The leagues of the pooled rows: per protocol group, the calibration metrics, then uncalibrated."""
    raw = pool(sources, pooled)
    if raw.empty:
        raise MeshmarkError(f"{', '.join(str(s.path) for s in sources)}: no rows in results.csv")
    _, prints, proto_notes = protocol_groups(sources, pooled)
    d = prepare(raw)
    keys = sorted(set(d["league"]), key=lambda k: (k.partition("#")[2], k.startswith(UNCALIBRATED), k))
    out = []
    for k in keys:
        dl = d[d["league"] == k]
        metric = None if k.startswith(UNCALIBRATED) else dl["calib_metric"].iloc[0]
        targets = sorted(set(dl["calib_target"].dropna())) if metric is not None else [0.0]
        r, unit = league_ranking.ranking(dl)
        area = league_ranking.area_ranking(r, unit) if len(r) else pd.DataFrame()
        fp = dl["protocol"].iloc[0]
        notes = [NOTE_UNCALIBRATED] if metric is None else []
        if len(prints) > 1:
            notes.append(f"Runs of protocol {fp}: " + ", ".join(dict.fromkeys(dl["run"])) + ". Runs of different "
                         "protocols are not compared (`meshmark leaderboard --pool` compares them all the same).")
            notes += [n for n in proto_notes if n.startswith(f"Protocol {fp} ")]
        elif pooled:
            notes += proto_notes
        if metric == "unknown":
            notes.append("The calibration metric is not in a manifest: the target is the CSV's calib_target.")
        if len(r) and r.groupby(["target", "model"]).size().max() < 2:
            notes.append(NOTE_ONE)
        bad = dl[(dl["status"] != "ok") & (dl["hypothesis"] == stats.H1)]
        if len(bad):
            per = bad.groupby("setting", sort=False).size()
            first = str(bad["error"].dropna().iloc[0]) if bad["error"].notna().any() else "no message"
            notes.append(f"{len(bad)} H1 rows in error are left out of every number "
                         f"({', '.join(f'{s}: {n}' for s, n in per.items())}; first: {first[:300]}).")
        if r.empty:
            notes.append("No successful H1 row in this league: nothing to rank.")
        notes += league_detection.notes(r)
        notes += declared_note(dl)
        title = league_title(metric, targets, fp if len(prints) > 1 else None)
        out.append(League(k, title, notes, dl, r, area, metric, targets))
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

    from .plots import plot_results, plot_tradeoff
    from .run_report import plot_distortion_scatter

    h1 = lg.data[lg.data["hypothesis"] == stats.H1]
    with tempfile.TemporaryDirectory() as tmp:
        paths = plot_results(h1.drop(columns=["setting"]), Path(tmp), formats=("png",))
        paths += plot_distortion_scatter(lg.data, Path(tmp))
        if len(lg.targets) > 1 and len(lg.ranking):
            paths += plot_tradeoff(tradeoff_points(lg), Path(tmp), lg.title)
        return {p.stem: p.read_bytes() for p in paths}


def tradeoff_points(lg: League) -> pd.DataFrame:
    """Per setting of a league with several targets: the achieved embedding distortion (x), its
    error with interval (y), its curve, and whether it is on the model's non-dominated front."""
    x_col = "d_MRMS %" if lg.metric in ("mrms", "hausdorff") else "MSDM2"
    r = lg.ranking.dropna(subset=["error", x_col])
    names = {k: league_ranking.curve_name(g["method setting"]) for k, g in r.groupby("curve")}
    pts = pd.DataFrame({"model": r["model"], "curve": r["curve"].map(names), "track": r["track"], "x": r[x_col],
                        "y": r["error"], "lo": r["error lo"], "hi": r["error hi"]})
    pts["front"] = False
    for _, idx in pts.groupby("model").groups.items():
        pts.loc[idx, "front"] = league_ranking.pareto_front(pts.loc[idx, "x"], pts.loc[idx, "y"])
    pts.attrs["xlabel"] = "embedding d_MRMS [% of the diagonal]" if x_col == "d_MRMS %" else "embedding MSDM2"
    return pts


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
    try:
        method = get_method(row["method"])
    except MeshmarkError:  # a plugin the run loaded and this process did not
        origin = row.get("origin") if isinstance(row.get("origin"), str) else "origin unknown"
        if row["method"] == "offline":
            raise MeshmarkError("offline detections (meshmark score): meshmark has no embedder of this method") from None
        raise MeshmarkError(f"method {row['method']!r} ({origin}) is not loaded in this process; name its file or "
                            f"module with --plugin") from None
    wm, _ = method.embed(original, key, **params)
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


# -- entry point ------------------------------------------------------------------------------------
def write_leaderboard(dirs, out: str | Path, formats=("html", "tex", "md"), render: bool = True,
                      pooled: bool = False) -> list[Path]:
    """Read the run folders ``dirs`` and write ``leaderboard.<fmt>`` for each of ``formats`` into ``out``.
    ``pooled``: runs of different protocols share their leagues (the page says what differs)."""
    from .htmlpage import page

    dirs = [dirs] if isinstance(dirs, (str, Path)) else list(dirs)
    if not dirs:
        raise MeshmarkError("leaderboard: name at least one run folder")
    sources = [read_source(p) for p in dirs]
    lgs = leagues(sources, pooled)
    out = Path(out)
    written = []
    if "md" in formats:
        written.append(atomic_write(out / "leaderboard.md", to_markdown(lgs, sources, target_title)))
    if "tex" in formats:
        written.append(atomic_write(out / "leaderboard.tex", to_tex(lgs, target_title)))
    if "html" in formats:
        for lg in lgs:
            lg.figures = plots(lg)
            lg.renderings = renderings(lg) if render else []
        intro = [f"Runs: {', '.join(str(s.path) for s in sources)}", ERROR_LINE.format(families=", ".join(GEOMETRY_FAMILIES))
                 + " A league is one calibration metric of one protocol: methods are only compared at the same "
                 "embedding distortion. Click a column header to sort.", STATS_LINE]
        intro += [DETECTION_LINE] if has_null(lgs) else []
        text = page(lgs, intro, [(lg, league_blocks(lg, i, target_title), wang_tables(lg)) for i, lg in enumerate(lgs)])
        written.append(atomic_write(out / "leaderboard.html", text))
    return written
