"""Robustness plots in the spirit of Wang et al. 2010: rho against the attack's strength.

One figure per attack family, one panel per attack, one line per model x method setting:
mean +- std of rho over keys and trials, the detection threshold dashed.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from .tables import setting_labels


def _strength_axis(levels: list[dict]) -> tuple[str | None, list]:
    """The one numeric level parameter that varies (the x axis), or None (categorical axis)."""
    keys = set().union(*[set(l) for l in levels]) if levels else set()
    varying = [k for k in sorted(keys) if len({json.dumps(l.get(k)) for l in levels}) > 1]
    if len(varying) == 1 and all(isinstance(l.get(varying[0]), (int, float)) for l in levels):
        return varying[0], [l[varying[0]] for l in levels]
    return None, [", ".join(f"{k}={v}" for k, v in l.items()) or "-" for l in levels]


def _axis_label(attack_name: str, param: str) -> str:
    """'sigma [fraction of the diagonal]' from the attack's declared parameter unit."""
    try:
        from attacks import get_attack

        unit = {p.name: p.unit for p in get_attack(attack_name).params}.get(param, "")
    except Exception:  # an attack unknown to this installation: plot it all the same
        unit = ""
    return f"{param} [{unit}]" if unit else param


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: panels per row of a figure: 4 panels of 4-5.6 inches at 120 dpi stay within about 2700 px
MAX_COLUMNS = 4


def panel_grid(n: int, width: float, height: float, max_columns: int = MAX_COLUMNS):
    """(figure, the first ``n`` axes in reading order): ``n`` panels of ``width`` x ``height``
    inches wrapped into rows of at most ``max_columns`` (one row of 8 ROC panels was 4032 px wide);
    the unused cells of the last row are hidden."""
    columns = max(1, min(n, max_columns))
    rows = -(-n // columns)
    fig, axes = pyplot().subplots(rows, columns, figsize=(width * columns, height * rows), squeeze=False)
    flat = list(axes.flat)
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def threshold_lines(ax, thresholds: dict[str, float], colours: dict[str, str]) -> None:
    """The detection threshold(s) of the settings drawn in ``ax``, dashed: one grey line when they
    share one value, else one line per setting in its own colour, each labelled with its value."""
    values = sorted(set(thresholds.values()))
    if len(values) == 1:
        ax.axhline(values[0], color="0.4", ls="--", lw=1, label=f"threshold {values[0]:g}")
        return
    for setting, t in thresholds.items():
        ax.axhline(t, color=colours.get(setting, "0.4"), ls="--", lw=1, label=f"{setting}: threshold {t:g}")


def save_figure(fig, out_dir: Path, stem: str, formats) -> list[Path]:
    """``out_dir/stem.<fmt>`` for every format (PDFs without a creation date: the same bytes
    every run), then the figure is closed."""
    from bench.sweep.results import safe_name

    paths = []
    for fmt in formats:
        p = out_dir / f"{safe_name(stem, 80)}.{fmt}"
        fig.savefig(p, dpi=120, metadata={"CreationDate": None} if fmt == "pdf" else None)
        paths.append(p)
    pyplot().close(fig)
    return paths


def plot_results(df: pd.DataFrame, out_dir: Path, formats=("png", "pdf")) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    d = df[df["status"] == "ok"].copy()
    if d.empty:
        return []
    d["setting"] = setting_labels(d)
    thresholds = d["method_params"].map(lambda s: json.loads(s).get("threshold", 0.5) if isinstance(s, str) else 0.5)
    written = []
    for family, fam in d.groupby("attack_family", sort=False):
        attacks = list(dict.fromkeys(fam["attack"]))
        fig, axes = panel_grid(len(attacks), 4.6, 3.6)
        for ax, name in zip(axes, attacks):
            sub = fam[fam["attack"] == name]
            levels_json = list(dict.fromkeys(sub["level"]))
            xname, xs = _strength_axis([json.loads(l) for l in levels_json])
            pos = dict(zip(levels_json, xs if xname else range(len(xs))))
            colours = {}
            for setting, s in sub.groupby("setting", sort=False):
                stats = s.groupby("level", sort=False)["rho"].agg(["mean", "std"]).reindex(levels_json).dropna(how="all")
                x = [pos[l] for l in stats.index]
                order = np.argsort(x)
                line = ax.errorbar(np.asarray(x)[order], stats["mean"].to_numpy()[order],
                                   yerr=stats["std"].fillna(0).to_numpy()[order], marker="o", capsize=3, label=setting)
                colours[setting] = line[0].get_color()
            threshold_lines(ax, {st: float(t) for st, t in zip(sub["setting"], thresholds[sub.index])}, colours)
            if xname is None:
                ax.set_xticks(range(len(xs)))
                ax.set_xticklabels(xs, rotation=30, ha="right", fontsize=7)
            else:
                ax.set_xlabel(_axis_label(name, xname))
            ax.set_ylim(-1.05, 1.05)
            ax.set_ylabel("correlation ρ")
            ax.set_title(name)
            ax.grid(alpha=0.3)
        axes[-1].legend(fontsize=7, loc="lower left")
        fig.tight_layout()
        written += save_figure(fig, out_dir, f"robustness_{family}", formats)
    return written


def plot_tradeoff(points: pd.DataFrame, out_dir: Path, title: str = "", formats=("png",)) -> list[Path]:
    """The robustness-distortion trade-off: per model (one panel), every setting's error (with
    its interval) against its embedding distortion, the settings of one method joined into a
    curve (solid: blind, dashed: non-blind), the non-dominated front (``front``) ringed and joined.

    ``points``: columns model, curve, track, x, y, lo, hi, front; ``points.attrs['xlabel']``."""
    if points.empty:
        return []
    out_dir.mkdir(parents=True, exist_ok=True)
    models = list(dict.fromkeys(points["model"]))
    fig, axes = panel_grid(len(models), 5.6, 4.2)
    for ax, model in zip(axes, models):
        pm = points[points["model"] == model]
        for curve, c in pm.groupby("curve", sort=False):
            c = c.sort_values("x")
            ls = "-" if c["track"].iloc[0].startswith("blind") else "--"
            ax.errorbar(c["x"], c["y"], yerr=[c["y"] - c["lo"], c["hi"] - c["y"]], marker="o", ms=4, capsize=3,
                        ls=ls, label=curve)
        front = pm[pm["front"]].sort_values("x")
        ax.plot(front["x"], front["y"], color="k", lw=1, ls=":", drawstyle="steps-post", label="non-dominated front")
        ax.scatter(front["x"], front["y"], s=110, facecolors="none", edgecolors="k", linewidths=1.3, zorder=5)
        ax.set_xscale("log")
        ax.set_xlabel(points.attrs.get("xlabel", "embedding distortion"))
        ax.set_ylabel("error (BER, or 1 - ρ)")
        ax.set_title(f"{model}: {title}" if title else model, fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_figure(fig, out_dir, "tradeoff", formats)
