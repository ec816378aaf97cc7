"""``meshmark paper``: the seed paper's Figures 2-5 and Table 1, regenerated from a sweep config.

The config (``configs/paper.yaml`` by default) is run as an ordinary sweep (``results.csv``,
``baseline``/``robustness`` tables, manifest). Then, from the first key and the first trial of
each cell (the very meshes the sweep measured):

- Figure 2 (one file per model): the original and every method setting of the config, shaded;
  under them the per-vertex displacement the watermark made (|v' - v| over the bounding-box
  diagonal) and the MSDM2 local map of the watermarked mesh against the original;
- Figures 3, 4, 5 (first model of the config, first method setting): the watermarked mesh under
  Gaussian noise, Taubin smoothing and simplification at the levels of the config, with the
  MSDM2 local map of each attacked mesh against the watermarked one;
- Table 1: rho under every similarity-family cell of the config (mean and minimum over keys and
  trials), the paper's value beside it; ``robustness_vs_paper``: the paper's survive/fail claims
  of Sec. 3.2-3.3 beside our rho and detection rate.

Every panel is captioned with its rho, MRMS (% of the reference's diagonal) and MSDM2 (Fig. 2:
against the original; Figs. 3-5: against the watermarked mesh, the attack's own distortion);
``figures.csv`` lists those numbers. ``--quick`` runs the same on a reduced copy of the embedded
bunny (``pymeshlab:bunny`` simplified to ``QUICK_FACES`` faces), one key, one trial, small
images: seconds, for the tests.

``--ablation`` runs the lever ablation of ``docs/ablation.md`` instead: the settings of
:func:`ablation_settings`, built from the ``faithful`` and ``beat`` methods of
``configs/paper-beat.yaml``, on that config's models and attacks.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from watermark.errors import ConfigError

from .render import HEAT_CMAP, VIEWS, camera_for, heat_scale, msdm2_local  # noqa: F401 (VIEWS: re-export)
from .report import write_table
from .results import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "configs" / "paper.yaml"
BEAT_CONFIG = ROOT / "configs" / "paper-beat.yaml"
QUICK_FACES = 6000

#: Paper, Table 1 (Cow and Bunny together): attack -> {level value: the paper's rho}.
PAPER_TABLE1 = {
    "translate": {None: "ρ > 0.95"},
    "rotate": {1.0: "ρ > 0.89", 2.0: "ρ > 0.66", 5.0: "ρ < 0.43"},
    "scale": {0.9: "ρ < 0.53", 0.99: "ρ > 0.73", 1.001: "ρ > 0.81", 1.009: "ρ < 0.55"},
}
_TABLE1_LEVEL_KEY = {"rotate": "degrees", "scale": "factor"}

#: Paper, Sec. 3.2-3.3 (Bunny): what survives. attack -> (level key, {value: claim}).
PAPER_CLAIMS = {
    "noise_gaussian": ("sigma", {0.0001: "survives (Fig. 3b)", 0.0005: "fails (Fig. 3c)"}),
    "smooth_taubin": ("k_pb", {0.08: "survives (Fig. 4a)", 0.2: "survives (Fig. 4b)", 0.4: "survives (Fig. 4c)"}),
    "simplify": ("faces_removed", {0.05: "survives (Fig. 5b)", 0.2: "fails (Fig. 5c)"}),
}

#: Figures 3-5: (file stem, title, attack) on the first model with the first method setting.
ATTACK_FIGURES = (
    ("fig3_noise", "Figure 3: Gaussian noise", "noise_gaussian"),
    ("fig4_taubin", "Figure 4: Taubin smoothing", "smooth_taubin"),
    ("fig5_simplification", "Figure 5: simplification", "simplify"),
)

SHORT_NAMES = (("spot", "spot"), ("cow", "cow"), ("bunny", "bunny"))


def short_name(model: str) -> str:
    low = Path(model.replace("pymeshlab:", "")).stem.lower()
    for part, name in SHORT_NAMES:
        if part in low:
            return name + ("-quick" if "quick" in low else "")
    return low


def _camera(mesh, model: str):
    return camera_for(mesh, model)


# -- the sweep -------------------------------------------------------------------------------------
def _run_sweep(cfg, cfg_path: Path, out: Path, jobs: int | None, progress: bool, base: Path | None = None):
    """``meshmark run`` on an in-memory config (``bench.api.run``: results.csv, the report, the
    manifest, the cell store). Model paths are relative to ``base`` (default: the config's folder).
    Returns the rows (null-hypothesis rows left out), the plan and the files written."""
    from .api import run

    # fresh: the figures need the rows as values, which stored cells hold as CSV text
    res = run(cfg, out=out, jobs=jobs, progress=progress, fresh=True, config_path=cfg_path, models_dir=base)
    rows = [r for r in res.rows if r.get("hypothesis", "h1") == "h1"]  # null-hypothesis rows: `meshmark report`
    return rows, res.plan, list(res.files)


def _quick_config(cfg, out: Path):
    """The reduced mode: the embedded bunny simplified to QUICK_FACES faces, 1 key, 1 trial.

    Returns the config and the folder its model path is relative to: the model is named
    ``bunny-quick.ply`` whatever ``out`` is, so the attack seeds (derived from the model's name)
    and every number are the same in any output folder.
    """
    from attacks import apply_attack
    from watermark.mesh import load_mesh, save_mesh

    bunny = load_mesh("pymeshlab:bunny")
    small = apply_attack("simplify", bunny, 0, faces_removed=1.0 - QUICK_FACES / bunny.n_faces)
    path = out / "quick-model" / "bunny-quick.ply"
    path.parent.mkdir(parents=True, exist_ok=True)
    save_mesh(small, path)
    return cfg.model_copy(update={"models": [path.name], "keys": 1, "trials": 1, "jobs": 1,
                                  "metrics": ["mrms", "msdm2"], "attack_metrics": [], "plots": False}), path.parent


# -- tables ----------------------------------------------------------------------------------------
def _level(row) -> dict:
    return json.loads(row["level"]) if row.get("level") else {}


def _rho_summary(rows: list[dict]) -> str:
    rho = np.array([r["rho"] for r in rows if r.get("status") == "ok"], dtype=float)
    if not len(rho):
        return "error"
    return f"{rho.mean():.2f} [{rho.min():.2f}]"


def _settings(rows: list[dict]) -> list[tuple[str, str]]:
    return list(dict.fromkeys((r["model"], r["method_label"]) for r in rows))


def _column(model: str, label: str) -> str:
    return f"{short_name(model)} / {label}"


def _level_text(attack: str, level: dict) -> str:
    """A short name of an attack level, as the paper names it."""
    if attack == "translate":
        return f"translation {level.get('offset')} ({level.get('units', 'diagonal')})"
    if attack == "rotate":
        return f"rotation {level['degrees']:g}° (axis {level.get('axis')})"
    if attack == "scale":
        return f"scale {level['factor']:g}"
    if attack == "similarity":
        return "random similarity (any axis and angle, scale 0.5-2, offset)"
    if attack == "noise_gaussian":
        unit = {"diagonal": "× diagonal", "absolute": "model units"}.get(level.get("relative_to"), level.get("relative_to"))
        return f"noise σ = {level['sigma']:g} ({unit})"
    if attack == "smooth_taubin":
        return f"Taubin k = {level.get('k_pb')} (λ = {level.get('lambda_')}, {level.get('iterations')} it.)"
    if attack == "simplify":
        share = level.get("faces_removed")
        return f"simplify {share:.0%} faces" if share is not None else f"simplify {level.get('edges_removed'):.0%} edges"
    return f"{attack} " + ", ".join(f"{k}={v}" for k, v in level.items())


def table1(rows: list[dict]):
    """Table 1: every similarity-family cell, the paper's rho beside ours (mean [min])."""
    import pandas as pd

    sim = [r for r in rows if r.get("attack_family") == "similarity"]
    cells = list(dict.fromkeys((r["attack"], r["level"]) for r in sim))
    out = []
    for attack, level_json in cells:
        level = json.loads(level_json)
        key = _TABLE1_LEVEL_KEY.get(attack)
        paper = PAPER_TABLE1.get(attack, {}).get(None if key is None else level.get(key), "—")
        rec = {"attack": _level_text(attack, level), "paper (Cow, Bunny)": paper}
        for model, label in _settings(rows):
            sub = [r for r in sim if r["attack"] == attack and r["level"] == level_json
                   and r["model"] == model and r["method_label"] == label]
            rec[_column(model, label)] = _rho_summary(sub)
        out.append(rec)
    return pd.DataFrame(out)


def claims_table(rows: list[dict]):
    """Sec. 3.2-3.3: the paper's survive/fail claims beside our rho and detection rate."""
    import pandas as pd

    out = []
    for attack, (key, claims) in PAPER_CLAIMS.items():
        sub = [r for r in rows if r["attack"] == attack]
        for level_json in dict.fromkeys(r["level"] for r in sub):
            level = json.loads(level_json)
            rec = {"attack": _level_text(attack, level), "paper": claims.get(level.get(key), "—")}
            for model, label in _settings(rows):
                cell = [r for r in sub if r["level"] == level_json and r["model"] == model
                        and r["method_label"] == label and r.get("status") == "ok"]
                det = np.mean([bool(r["detected"]) and r["p_value"] < 1e-6 for r in cell]) if cell else np.nan
                rec[_column(model, label)] = f"{_rho_summary(cell)} det {det:.0%}" if cell else "error"
            out.append(rec)
    return pd.DataFrame(out)


# -- figures ---------------------------------------------------------------------------------------
def _msdm2_local(reference, other):
    """MSDM2 local map on ``other`` and the global value (``bench.render.msdm2_local``)."""
    return msdm2_local(reference, other)


def _distortion(reference, other):
    """MRMS (fraction of the reference's diagonal), MSDM2 and its local map on ``other``."""
    from .metrics import measure

    local, value = _msdm2_local(reference, other)
    return measure(["mrms"], reference, other)["mrms"], value, local


def _caption(title: str, rho: float | None, mrms: float | None, msdm2: float | None) -> str:
    lines = [title]
    if rho is not None:
        lines.append(f"ρ = {rho:.2f}")
    if mrms is not None:
        lines.append(f"MRMS {100 * mrms:.4f} %  MSDM2 {msdm2:.3f}")
    return "\n".join(lines)


def _figure(path: Path, title: str, rows: list[list[dict]], size_in: float) -> Path:
    """Panels (image, caption, optional heat scale) in rows; one colour bar per heat row."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    from .plots import pyplot

    plt = pyplot()

    n_cols = max(len(r) for r in rows)
    fig, axes = plt.subplots(len(rows), n_cols, figsize=(size_in * n_cols + 0.8, (size_in + 0.5) * len(rows) + 0.3),
                             squeeze=False, layout="constrained")
    for i, row in enumerate(rows):
        for j in range(n_cols):
            ax = axes[i][j]
            ax.axis("off")
            if j < len(row) and row[j] is not None:
                ax.imshow(row[j]["image"], interpolation="nearest")
                ax.set_title(row[j]["caption"], fontsize=7.5)
        heat = next((p for p in row if p is not None and p.get("scale")), None)
        if heat:
            label, vmax = heat["scale"]
            sm = ScalarMappable(Normalize(0, vmax), HEAT_CMAP)
            fig.colorbar(sm, ax=list(axes[i]), fraction=0.015, pad=0.01).set_label(label, fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)
    return path


def _heat_scale(values: list[np.ndarray]) -> float:
    return heat_scale(values)


def _setting_title(m: dict) -> str:
    n = f"{m['n_moved']} v moved" if m["n_moved"] is not None else "remeshed"
    if m["n_symbols"] != m["n_moved"]:
        n += f", {m['n_symbols']} symbols"
    return f"{m['label']} ({n})"


def _moved(original, wm) -> int | None:
    """How many vertices the embedding moved: read from the meshes, not from a method's record (any
    method, built-in or plugin, is a black box here); None when it changed the vertex count."""
    if wm.n_vertices != original.n_vertices:
        return None
    return int(np.count_nonzero(np.any(wm.vertices != original.vertices, axis=1)))


def _figure2(model: str, original, marked: list[dict], out: Path, px: int, ss: int, size_in: float) -> Path:
    from .render import raster, render

    cam = _camera(original, model)
    diag = original.bbox_diagonal
    disp = [np.linalg.norm(m["mesh"].vertices - original.vertices, axis=1) / diag for m in marked]
    dmax = _heat_scale(disp)
    smax = _heat_scale([m["local"] for m in marked])
    shaded = [{"image": render(original, cam, px, px, ss), "caption": "original"}]
    heat = [None]
    local = [None]
    for m, d in zip(marked, disp):
        r = raster(m["mesh"], cam, px, px, ss)
        shaded.append({"image": r.image(), "caption": _caption(_setting_title(m), m["rho"], m["mrms"], m["msdm2"])})
        heat.append({"image": r.image(vertex_scalars=d, cmap=HEAT_CMAP, vmin=0, vmax=dmax),
                     "caption": "displacement", "scale": ("|v' − v| / diagonal", dmax)})
        local.append({"image": r.image(vertex_scalars=m["local"], cmap=HEAT_CMAP, vmin=0, vmax=smax),
                      "caption": "MSDM2 local", "scale": ("MSDM2 local", smax)})
    name = short_name(model)
    return _figure(out / f"fig2_{name}.png",
                   f"Figure 2: {name} ({original.n_vertices} v / {original.n_faces} f), original and watermarked",
                   [shaded, heat, local], size_in)


def _attack_figure(stem: str, title: str, model: str, wm, panels: list[dict], ref_caption: str, out: Path,
                   px: int, ss: int, size_in: float) -> Path:
    from .render import raster, render

    cam = _camera(wm, model)
    smax = _heat_scale([p["local"] for p in panels])
    shaded = [{"image": render(wm, cam, px, px, ss), "caption": ref_caption}]
    local = [None]
    for p in panels:
        r = raster(p["mesh"], cam, px, px, ss)
        shaded.append({"image": r.image(), "caption": _caption(p["title"], p["rho"], p["mrms"], p["msdm2"])})
        local.append({"image": r.image(vertex_scalars=p["local"], cmap=HEAT_CMAP, vmin=0, vmax=smax),
                      "caption": "MSDM2 local", "scale": ("MSDM2 local", smax)})
    return _figure(out / f"{stem}.png", title, [shaded, local], size_in)


def _embedded(model_path: str, key: int, setting: tuple[str, str, str], embed_mrms: float | None):
    """The watermarked mesh of one setting (as the sweep made it), its rho, MRMS and MSDM2 (+ local)."""
    from watermark.base import get_method

    from .runner import _model

    name, label, params_json = setting
    original = _model(model_path)
    method = get_method(name)
    wm, rec = method.embed(original, key, **json.loads(params_json))
    res = method.extract(wm, rec, original)
    if embed_mrms is None:
        mrms, msdm2, local = _distortion(original, wm)
    else:
        mrms, (local, msdm2) = embed_mrms, _msdm2_local(original, wm)
    return {"label": label, "mesh": wm, "record": rec, "method": method, "rho": res.rho, "p_value": res.p_value,
            "mrms": mrms, "msdm2": msdm2, "local": local, "n_moved": _moved(original, wm),
            "n_symbols": res.n_watermarked}


def _fig2_task(model: str, model_path: str, key: int, settings, embed_mrms: dict, out: Path, look: tuple):
    """Figure 2 of one model: every setting's watermarked mesh. Returns (path, numbers)."""
    from .runner import _model

    original = _model(model_path)
    marked = [_embedded(model_path, key, s, embed_mrms.get(s[1])) for s in settings]
    numbers = [{"figure": "fig2", "model": model, "setting": m["label"], "attack": "none", "level": "{}", "key": key,
                "rho": m["rho"], "p_value": m["p_value"], "mrms": m["mrms"], "msdm2": m["msdm2"],
                "against": "original"} for m in marked]
    return _figure2(model, original, marked, out, *look), numbers


def _attack_task(stem: str, title: str, attack: str, model: str, model_path: str, key: int, setting, cells,
                 embed_mrms: float | None, out: Path, look: tuple):
    """One of Figures 3-5: the first setting's watermarked mesh under the attack's levels."""
    from attacks import apply_attack

    from .runner import _model

    original = _model(model_path)
    ref = _embedded(model_path, key, setting, embed_mrms)
    panels, numbers = [], []
    for c in cells:
        attacked = apply_attack(c.attack, ref["mesh"], c.seed, **c.level)
        res = ref["method"].extract(attacked, ref["record"], original)
        mrms, msdm2, local = _distortion(ref["mesh"], attacked)
        panels.append({"title": _level_text(attack, c.level), "mesh": attacked, "rho": res.rho, "mrms": mrms,
                       "msdm2": msdm2, "local": local})
        numbers.append({"figure": stem, "model": model, "setting": ref["label"], "attack": attack,
                        "level": json.dumps(c.level, sort_keys=True), "key": key, "rho": res.rho,
                        "p_value": res.p_value, "mrms": mrms, "msdm2": msdm2, "against": "watermarked"})
    path = _attack_figure(stem, f"{title} on the {short_name(model)}, {ref['label']} (distortion against the "
                                f"watermarked mesh)", model, ref["mesh"], panels,
                          _caption(f"watermarked ({ref['label']})", ref["rho"], ref["mrms"], ref["msdm2"]),
                          out, *look)
    return path, numbers


def _figures(cfg, plan, rows: list[dict], out: Path, quick: bool, jobs: int, log) -> tuple[list[Path], list[dict]]:
    """Figure 2 per model and Figures 3-5 on the first model, as independent tasks on ``jobs`` workers.

    Each task embeds again with the first key (cheap, deterministic: the sweep's very meshes) and
    takes the embedding MRMS from the sweep's rows; MSDM2 is computed again for its local map.
    """
    from concurrent.futures import ProcessPoolExecutor

    from .config import derive_keys

    look = (160, 1, 1.9) if quick else (520, 2, 3.3)  # pixels per panel, supersampling, inches per panel
    key = derive_keys(cfg)[0]
    settings = list(dict.fromkeys((g.method, g.method_label, json.dumps(g.method_params, sort_keys=True))
                                  for g in plan.groups))
    paths = {g.model: g.model_path for g in plan.groups}
    mrms = {(r["model"], r["method_label"]): r.get("embed_mrms") for r in rows if r["key"] == key}
    tasks = [(_fig2_task, (m, paths[m], key, settings, {lb: v for (mm, lb), v in mrms.items() if mm == m}, out, look))
             for m in cfg.models]
    first = cfg.models[0]
    for stem, title, attack in ATTACK_FIGURES:
        cells = [c for c in plan.cells_by_model[first] if c.attack == attack and c.trial == 0]
        if cells:
            tasks.append((_attack_task, (stem, title, attack, first, paths[first], key, settings[0], cells,
                                         mrms.get((first, settings[0][1])), out, look)))
    if jobs <= 1:
        results = [fn(*a) for fn, a in tasks]
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
            results = [f.result() for f in [pool.submit(fn, *a) for fn, a in tasks]]
    for path, _ in results:
        log(f"wrote {path}")
    return [p for p, _ in results], [n for _, ns in results for n in ns]


# -- entry points ----------------------------------------------------------------------------------
def run_paper(config: str | Path | None = None, out: str | Path = "results/paper-figures", quick: bool = False,
              jobs: int | None = None, progress: bool = True) -> list[Path]:
    """Run the sweep, then write Table 1, the claims table and Figures 2-5 into ``out``."""
    import pandas as pd

    from .config import load_config
    from .sweep import check_output_dir

    log = (lambda msg: print(msg, file=sys.stderr)) if progress else (lambda msg: None)
    cfg_path = Path(config) if config else DEFAULT_CONFIG
    cfg, _ = load_config(cfg_path)
    out = Path(out)
    check_output_dir(out)
    t0 = time.perf_counter()
    base = None
    if quick:
        cfg, base = _quick_config(cfg, out)
    rows, plan, written = _run_sweep(cfg, cfg_path, out, jobs or cfg.workers, progress, base)
    log(f"sweep: {len(rows)} cells in {time.perf_counter() - t0:.0f} s")
    note = (f"Table 1 of the paper beside ours: rho mean [min] over {cfg.keys} key(s) and the trials; "
            f"config {cfg_path.name}{' (quick)' if quick else ''}.")
    written += write_table(table1(rows), out, "table1", note=note)
    written += write_table(claims_table(rows), out, "robustness_vs_paper",
                           note="Sec. 3.2-3.3 claims of the paper beside ours: rho mean [min]; det = share of "
                                "cells with rho > threshold and p < 1e-6.")
    figs, numbers = _figures(cfg, plan, rows, out, quick, jobs or cfg.workers, log)
    written += figs
    p = out / "figures.csv"
    atomic_write_text(p, pd.DataFrame(numbers).to_csv(index=False))
    written.append(p)
    log(f"meshmark paper: {len(written)} files in {out}, {time.perf_counter() - t0:.0f} s")
    return written


ABLATION_KEYS, ABLATION_TRIALS = 2, 2  # 17 settings: fewer keys and trials than the config's

#: Levers the winner does not use: (label, the setting it changes, the parameters changed).
ABLATION_EXTRAS = (
    ("faithful + frame_fit procrustes (region only)", "faithful", {"frame_fit": "procrustes"}),
    ("faithful + resample auto_ray", "faithful", {"resample": "auto_ray"}),
    ("beat + resample auto_ray", "beat", {"resample": "auto_ray"}),
    ("faithful + region_share 0.005", "faithful", {"region_share": 0.005}),
    ("faithful + region_share 0.05", "faithful", {"region_share": 0.05}),
    ("faithful, alpha 0.025 at 20 % (1-ring exclusion)", "faithful",
     {"alpha": 0.025, "capacity": 0.2, "exclusion_rings": 1}),
)


def ablation_settings(faithful: dict, beat: dict) -> list[tuple[str, dict]]:
    """The ablation: faithful, faithful + each lever alone, the winner, the winner minus each lever,
    then ``ABLATION_EXTRAS``.

    A lever is a parameter whose value differs between the ``faithful`` and the ``beat``
    settings; ``shape`` moves ``bump_rings`` and ``alpha`` with it (a bump needs a smaller alpha
    for the same distortion). Taking a lever out restores the faithful value (or the default).
    """
    coupled = {"shape": ("shape", "bump_rings", "alpha")}
    levers = [k for k in beat if beat.get(k) != faithful.get(k) and k not in ("bump_rings", "alpha")]

    def without(keys):
        d = dict(beat)
        for x in keys:
            if x in faithful:
                d[x] = faithful[x]
            else:
                d.pop(x, None)
        return d

    out = [("faithful", dict(faithful))]
    for k in levers:
        out.append((f"faithful + {k}", dict(faithful, **{x: beat[x] for x in coupled.get(k, (k,)) if x in beat})))
    if beat.get("alpha") != faithful.get("alpha") and "shape" not in levers:
        out.append(("faithful + alpha", dict(faithful, alpha=beat["alpha"])))
    out.append(("beat", dict(beat)))
    out += [(f"beat − {k}", without(coupled.get(k, (k,)))) for k in levers]
    base = {"faithful": faithful, "beat": beat}
    out += [(label, dict(base[which], **change)) for label, which, change in ABLATION_EXTRAS]
    return out


def run_ablation(config: str | Path | None = None, out: str | Path = "results/ablation", jobs: int | None = None,
                 progress: bool = True) -> list[Path]:
    """The lever ablation (``docs/ablation.md``) on the models and attacks of ``paper-beat.yaml``."""
    from .config import MethodSpec, load_config
    from .sweep import check_output_dir

    cfg_path = Path(config) if config else BEAT_CONFIG
    cfg, _ = load_config(cfg_path)
    by_label = {m.label: m for m in cfg.methods}
    if "faithful" not in by_label or "beat" not in by_label:
        raise ConfigError(f"{cfg_path}: the ablation needs methods labelled 'faithful' and 'beat'")
    faithful, beat = by_label["faithful"], by_label["beat"]
    if faithful.name != beat.name:
        raise ConfigError(f"{cfg_path}: 'faithful' and 'beat' must be the same method")
    extra = [m for m in cfg.methods if m.label not in ("faithful", "beat")]
    methods = [MethodSpec(name=beat.name, label=label, params=params)
               for label, params in ablation_settings(dict(faithful.params), dict(beat.params))] + extra
    cfg = cfg.model_copy(update={"methods": methods, "plots": False, "keys": ABLATION_KEYS,
                                 "trials": ABLATION_TRIALS})
    out = Path(out)
    check_output_dir(out)
    t0 = time.perf_counter()
    rows, _, written = _run_sweep(cfg, cfg_path, out, jobs or cfg.workers, progress)
    written += write_table(ablation_table(rows), out, "ablation",
                           note=f"Lever ablation, config {cfg_path.name} ({ABLATION_KEYS} keys, {ABLATION_TRIALS} "
                                f"trials): embedding distortion (mean over keys) and rho mean [min] over keys and "
                                f"trials; ' p!' marks a p-value above 1e-6.")
    if progress:
        print(f"meshmark paper --ablation: {len(rows)} cells, {time.perf_counter() - t0:.0f} s -> {out}",
              file=sys.stderr)
    return written


#: Ablation columns: (header, attack, level filter).
ABLATION_COLUMNS = (
    ("noise σ=0.0005", "noise_gaussian", {"sigma": 0.0005}),
    ("Taubin 0.08", "smooth_taubin", {"k_pb": 0.08}),
    ("Taubin 0.2", "smooth_taubin", {"k_pb": 0.2}),
    ("Taubin 0.4", "smooth_taubin", {"k_pb": 0.4}),
    ("simplify 20 %", "simplify", {"faces_removed": 0.2}),
    ("simplify 50 %", "simplify", {"faces_removed": 0.5}),
    ("remesh", "remesh", {}),
    ("Loop subdivision", "subdivide_loop", {}),
)


def ablation_table(rows: list[dict]):
    import pandas as pd

    out = []
    for model, label in _settings(rows):
        sub = [r for r in rows if r["model"] == model and r["method_label"] == label]
        first = {r["key"]: r for r in sub if r.get("embed_mrms") not in (None, "")}.values()
        rec = {"setting": label, "model": short_name(model),
               "MRMS %": 100 * np.mean([r["embed_mrms"] for r in first]) if first else np.nan,
               "MSDM2": np.mean([r["embed_msdm2"] for r in first if r.get("embed_msdm2") is not None]) if first else np.nan,
               "symbols": int(np.mean([r["n_watermarked"] for r in sub if r.get("n_watermarked")])) if sub else 0}
        for head, attack, filt in ABLATION_COLUMNS:
            cell = [r for r in sub if r["attack"] == attack and all(_level(r).get(k) == v for k, v in filt.items())]
            ok = [r for r in cell if r.get("status") == "ok"]
            worst_p = max((r["p_value"] for r in ok), default=np.nan)
            rec[head] = _rho_summary(cell) + ("" if not ok or worst_p < 1e-6 else " p!")
        sim = [r for r in sub if r.get("attack_family") == "similarity" and r.get("status") == "ok"]
        rec["similarity min"] = f"{min(r['rho'] for r in sim):.2f}" if sim else "-"
        out.append(rec)
    return pd.DataFrame(out)
