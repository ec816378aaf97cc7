"""Attacks at equal damage (issue 25): BER against the attack's own distortion, every family.

An attack entry calibrated to a target distortion (``calibrate:`` on an attack,
``bench.sweep.calibrate.calibrate_attack``) records ``attack_strength`` (the parameter value the
search found), ``attack_calib_target`` and ``attack_calib_reached``. ``equal_damage`` is the
table of those cells: rows = attack family, attack and target, one column per method setting
(mean BER over keys and trials, ``1 - rho`` for a zero-bit setting), beside the strength each
attack needed and how many cells were scored at the attack's ceiling (``calibrate: {ceiling:
true}``: the damage reached is more than the default tolerance, 2 %, below the target). ``plot_ber_vs_damage`` draws every H1 row with a measured ``attack_mrms``, calibrated
or not: BER (or 1 - rho) against d_MRMS of the attacked mesh (vs the watermarked one), one panel
per family, one line per setting and attack (the marker names the attack). Reads prepared rows (``bench.report.run_report.prepare``) only.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench.sweep.config import DEFAULT_TOLERANCE

from . import stats


def _error(g: pd.DataFrame) -> pd.Series:
    """BER per row; 1 - rho where the row has no BER (a zero-bit setting)."""
    ber = pd.to_numeric(g["ber"], errors="coerce")
    return ber.where(ber.notna(), 1.0 - pd.to_numeric(g["rho"], errors="coerce"))


def _ok_h1(d: pd.DataFrame) -> pd.DataFrame:
    return d[(d["hypothesis"] == stats.H1) & (d["status"] == "ok")]


def equal_damage(d: pd.DataFrame) -> pd.DataFrame:
    """The calibrated attack cells: family, attack, target d, mean strength found, then one error
    column per setting (mean over keys and trials; BER, or 1 - rho for a zero-bit setting)."""
    if "attack_calib_target" not in d:
        return pd.DataFrame()
    h1 = _ok_h1(d)
    h1 = h1[pd.to_numeric(h1["attack_calib_target"], errors="coerce").notna()]
    if h1.empty:
        return pd.DataFrame()
    h1 = h1.assign(err=_error(h1), target=pd.to_numeric(h1["attack_calib_target"]),
                   strength=pd.to_numeric(h1["attack_strength"], errors="coerce"),
                   reached=pd.to_numeric(h1["attack_calib_reached"], errors="coerce"))
    keys = ["attack_family", "attack", "target"]
    h1 = h1.assign(short=h1["reached"] < h1["target"] * (1 - DEFAULT_TOLERANCE))
    out = h1.groupby(keys, sort=False).agg(strength=("strength", "mean"), reached=("reached", "mean"),
                                           short=("short", "sum"))
    per = h1.pivot_table(index=keys, columns="setting", values="err", aggfunc="mean", sort=False)
    out = out.join(per).reset_index()
    out = out.rename(columns={"attack_family": "family", "target": "target d_MRMS %", "reached": "reached d_MRMS %",
                              "strength": "attack strength (mean)", "short": "cells at ceiling"})
    out["cells at ceiling"] = out["cells at ceiling"].astype(int)
    out["target d_MRMS %"] *= 100
    out["reached d_MRMS %"] *= 100
    return out.sort_values(["family", "attack", "target d_MRMS %"], kind="stable").reset_index(drop=True)


def plot_ber_vs_damage(d: pd.DataFrame, out_dir: Path, formats=("png",)) -> list[Path]:
    """BER (1 - rho for zero-bit) against the attack's d_MRMS, one panel per family with a measured
    attack distortion, one line per setting (means per attack level, sorted by distortion)."""
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    from .plots import pyplot, save_figure

    h1 = _ok_h1(d)
    x = 100 * pd.to_numeric(h1.get("attack_mrms", pd.Series(index=h1.index, dtype=float)), errors="coerce")
    h1 = h1.assign(x=x, err=_error(h1))
    h1 = h1[np.isfinite(h1["x"]) & (h1["x"] > 1e-8) & h1["err"].notna()]
    if h1.empty:
        return []
    plt = pyplot()
    families = list(dict.fromkeys(h1["attack_family"]))
    cols = min(3, len(families))
    rows = -(-len(families) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.3 * rows), squeeze=False, sharex=True, sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    settings = list(dict.fromkeys(h1["setting"]))
    for ax, fam in zip(axes.flat, families):
        gf = h1[h1["attack_family"] == fam]
        markers = dict(zip(dict.fromkeys(gf["attack"]), "osD^vP*X"))
        for i, s in enumerate(settings):
            for attack, g in gf[gf["setting"] == s].groupby("attack", sort=False):
                pts = g.groupby("level", sort=False)[["x", "err"]].mean().sort_values("x")
                ax.plot(pts["x"], pts["err"], "-", marker=markers.get(attack, "o"), ms=3.5, lw=1,
                        color=colours[i % len(colours)], label=s)
        for attack, mk in markers.items():  # one line per setting and attack; the marker names the attack
            ax.plot([], [], mk, color="0.3", ms=3.5, ls="none", label=attack)
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(NullFormatter())  # one shared axis: families compared at equal damage
        ax.legend([h for h, lb in zip(*ax.get_legend_handles_labels()) if lb in markers],
                  [lb for lb in ax.get_legend_handles_labels()[1] if lb in markers], fontsize=6, loc="upper left")
        ax.set_title(fam, fontsize=9)
        ax.set_xlabel("attack d_MRMS (% of diagonal)", fontsize=8)
        ax.axhline(0.5, color="0.6", lw=0.8, ls="--")
        ax.grid(alpha=0.3, which="both")
    for ax in axes.flat[len(families):]:
        ax.set_visible(False)
    axes[0, 0].set_ylabel("BER (1 - ρ zero-bit)")
    axes[0, 0].set_ylim(-0.03, 1.03)
    handles, labels = [], []
    for ax in axes.flat[:len(families)]:
        for h, lb in zip(*ax.get_legend_handles_labels()):
            if lb in settings and lb not in labels:
                handles.append(h)
                labels.append(lb)
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=min(4, len(labels)))
    fig.suptitle("BER against the attack's distortion, per family (H1 rows)", fontsize=10)
    fig.tight_layout(rect=(0, 0.04 + 0.03 * -(-len(labels) // 4), 1, 0.96))
    return save_figure(fig, out_dir, "ber_vs_attack_distortion", formats)
