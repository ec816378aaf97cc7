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

This module runs (sweeps, embeddings, attacks); ``bench.report.paper_figures`` draws and tabulates.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from watermark.errors import ConfigError

from .report.paper_figures import (ATTACK_FIGURES, msdm2_local, attack_figure, caption, distortion, figure2, level_text,
                                   moved_vertices, ablation_table, claims_table, short_name, table1)
from .report.run_report import write_table
from .sweep.results import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "configs" / "paper.yaml"
BEAT_CONFIG = ROOT / "configs" / "paper-beat.yaml"
QUICK_FACES = 6000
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


def _embedded(model_path: str, key: int, setting: tuple[str, str, str], embed_mrms: float | None):
    """The watermarked mesh of one setting (as the sweep made it), its rho, MRMS and MSDM2 (+ local)."""
    from watermark.base import get_method

    from .sweep.runner import _model

    name, label, params_json = setting
    original = _model(model_path)
    method = get_method(name)
    wm, rec = method.embed(original, key, **json.loads(params_json))
    res = method.extract(wm, rec, original)
    if embed_mrms is None:
        mrms, msdm2, local = distortion(original, wm)
    else:
        mrms, (local, msdm2) = embed_mrms, msdm2_local(original, wm)
    return {"label": label, "mesh": wm, "record": rec, "method": method, "rho": res.rho, "p_value": res.p_value,
            "mrms": mrms, "msdm2": msdm2, "local": local, "n_moved": moved_vertices(original, wm),
            "n_symbols": res.n_watermarked}


def _fig2_task(model: str, model_path: str, key: int, settings, embed_mrms: dict, out: Path, look: tuple):
    """Figure 2 of one model: every setting's watermarked mesh. Returns (path, numbers)."""
    from .sweep.runner import _model

    original = _model(model_path)
    marked = [_embedded(model_path, key, s, embed_mrms.get(s[1])) for s in settings]
    numbers = [{"figure": "fig2", "model": model, "setting": m["label"], "attack": "none", "level": "{}", "key": key,
                "rho": m["rho"], "p_value": m["p_value"], "mrms": m["mrms"], "msdm2": m["msdm2"],
                "against": "original"} for m in marked]
    return figure2(model, original, marked, out, *look), numbers


def _attack_task(stem: str, title: str, attack: str, model: str, model_path: str, key: int, setting, cells,
                 embed_mrms: float | None, out: Path, look: tuple):
    """One of Figures 3-5: the first setting's watermarked mesh under the attack's levels."""
    from attacks import apply_attack

    from .sweep.runner import _model

    original = _model(model_path)
    ref = _embedded(model_path, key, setting, embed_mrms)
    panels, numbers = [], []
    for c in cells:
        attacked = apply_attack(c.attack, ref["mesh"], c.seed, **c.level)
        res = ref["method"].extract(attacked, ref["record"], original)
        mrms, msdm2, local = distortion(ref["mesh"], attacked)
        panels.append({"title": level_text(attack, c.level), "mesh": attacked, "rho": res.rho, "mrms": mrms,
                       "msdm2": msdm2, "local": local})
        numbers.append({"figure": stem, "model": model, "setting": ref["label"], "attack": attack,
                        "level": json.dumps(c.level, sort_keys=True), "key": key, "rho": res.rho,
                        "p_value": res.p_value, "mrms": mrms, "msdm2": msdm2, "against": "watermarked"})
    path = attack_figure(stem, f"{title} on the {short_name(model)}, {ref['label']} (distortion against the "
                                f"watermarked mesh)", model, ref["mesh"], panels,
                          caption(f"watermarked ({ref['label']})", ref["rho"], ref["mrms"], ref["msdm2"]),
                          out, *look)
    return path, numbers


def _figures(cfg, plan, rows: list[dict], out: Path, quick: bool, jobs: int, log) -> tuple[list[Path], list[dict]]:
    """Figure 2 per model and Figures 3-5 on the first model, as independent tasks on ``jobs`` workers.

    Each task embeds again with the first key (cheap, deterministic: the sweep's very meshes) and
    takes the embedding MRMS from the sweep's rows; MSDM2 is computed again for its local map.
    """
    from concurrent.futures import ProcessPoolExecutor

    from .sweep.config import derive_keys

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

    from .sweep.config import load_config
    from .sweep.driver import check_output_dir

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
    from .sweep.config import MethodSpec, load_config
    from .sweep.driver import check_output_dir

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
