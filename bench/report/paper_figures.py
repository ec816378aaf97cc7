"""The seed paper's tables and figures, drawn from a sweep's rows and meshes (``meshmark paper``).

Table 1 (rho under the similarity family, the paper's value beside ours), the survive/fail
claims of Sec. 3.2-3.3, the ablation table, and the panels of Figures 2-5 (shaded renderings,
displacement and MSDM2 heat maps, captions with rho, MRMS and MSDM2). ``bench.paper`` runs the
sweeps and embeds the meshes; this module only draws and tabulates them.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .render import HEAT_CMAP, camera_for, heat_scale, msdm2_local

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


def level_text(attack: str, level: dict) -> str:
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
        rec = {"attack": level_text(attack, level), "paper (Cow, Bunny)": paper}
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
            rec = {"attack": level_text(attack, level), "paper": claims.get(level.get(key), "—")}
            for model, label in _settings(rows):
                cell = [r for r in sub if r["level"] == level_json and r["model"] == model
                        and r["method_label"] == label and r.get("status") == "ok"]
                det = np.mean([bool(r["detected"]) and r["p_value"] < 1e-6 for r in cell]) if cell else np.nan
                rec[_column(model, label)] = f"{_rho_summary(cell)} det {det:.0%}" if cell else "error"
            out.append(rec)
    return pd.DataFrame(out)


# -- figures ---------------------------------------------------------------------------------------
def distortion(reference, other):
    """MRMS (fraction of the reference's diagonal), MSDM2 and its local map on ``other``."""
    from bench.metrics import measure

    local, value = msdm2_local(reference, other)
    return measure(["mrms"], reference, other)["mrms"], value, local


def caption(title: str, rho: float | None, mrms: float | None, msdm2: float | None) -> str:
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


def moved_vertices(original, wm) -> int | None:
    """How many vertices the embedding moved: read from the meshes, not from a method's record (any
    method, built-in or plugin, is a black box here); None when it changed the vertex count."""
    if wm.n_vertices != original.n_vertices:
        return None
    return int(np.count_nonzero(np.any(wm.vertices != original.vertices, axis=1)))


def figure2(model: str, original, marked: list[dict], out: Path, px: int, ss: int, size_in: float) -> Path:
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
        shaded.append({"image": r.image(), "caption": caption(_setting_title(m), m["rho"], m["mrms"], m["msdm2"])})
        heat.append({"image": r.image(vertex_scalars=d, cmap=HEAT_CMAP, vmin=0, vmax=dmax),
                     "caption": "displacement", "scale": ("|v' − v| / diagonal", dmax)})
        local.append({"image": r.image(vertex_scalars=m["local"], cmap=HEAT_CMAP, vmin=0, vmax=smax),
                      "caption": "MSDM2 local", "scale": ("MSDM2 local", smax)})
    name = short_name(model)
    return _figure(out / f"fig2_{name}.png",
                   f"Figure 2: {name} ({original.n_vertices} v / {original.n_faces} f), original and watermarked",
                   [shaded, heat, local], size_in)


def attack_figure(stem: str, title: str, model: str, wm, panels: list[dict], ref_caption: str, out: Path,
                   px: int, ss: int, size_in: float) -> Path:
    from .render import raster, render

    cam = _camera(wm, model)
    smax = _heat_scale([p["local"] for p in panels])
    shaded = [{"image": render(wm, cam, px, px, ss), "caption": ref_caption}]
    local = [None]
    for p in panels:
        r = raster(p["mesh"], cam, px, px, ss)
        shaded.append({"image": r.image(), "caption": caption(p["title"], p["rho"], p["mrms"], p["msdm2"])})
        local.append({"image": r.image(vertex_scalars=p["local"], cmap=HEAT_CMAP, vmin=0, vmax=smax),
                      "caption": "MSDM2 local", "scale": ("MSDM2 local", smax)})
    return _figure(out / f"{stem}.png", title, [shaded, local], size_in)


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
