"""Issue 35: detection ranked as the field ranks it (bench.report.league_detection), and a run that
mixes calibrated and uncalibrated settings through ``meshmark report --html`` and ``meshmark
leaderboard`` (the pandas 3 crash).

The methods are test-only: synthetic rows of methods no registry knows (``test_zero_*``,
``test_*keyed``) for the ranking rules, and, end to end, two multi-bit methods of a ``plugins:``
file, one of which ignores its key.
"""
from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.cli import main
from bench.report.leaderboard import leagues, read_source
from bench.sweep.results import COLUMNS, rows_to_csv, write_manifest
from test_leaderboard_ranking import ATTACKS, LEVELS  # the four geometry levels of the synthetic runs

MODEL = "pymeshlab:cow"
KEYS = list(range(101, 111))  # 10 keys: 4 levels x 10 keys x 3 null rows = 120 null rows, enough for FPR 1 %
THRESHOLD = 0.15


def _row(label, method, li, ki, hyp, rho, ber, n_bits, extract_key):
    name, family, level = LEVELS[li]
    return {"model": MODEL, "n_vertices": 100, "n_faces": 196, "method": method, "method_label": label,
            "method_params": json.dumps({"n_bits": n_bits, "threshold": THRESHOLD}), "key": KEYS[ki],
            "attack": name, "attack_family": family, "level": json.dumps(level), "trial": 0, "rho": rho, "ber": ber,
            "detected": bool(rho > THRESHOLD), "status": "ok", "hypothesis": hyp, "extract_key": extract_key,
            "embed_mrms": 1e-4, "n_watermarked": 64, "t_embed_s": 0.1, "t_extract_s": 0.01}


def zero_bit_rows(label, method, h1_rho, null_rho):
    """Per level and key: one H1 row (``h1_rho(li, ki)``), one unwatermarked and two wrong-key rows
    (``null_rho(li, ki, j)``, j = 0, 1, 2)."""
    out = []
    for li in range(len(LEVELS)):
        for ki in range(len(KEYS)):
            out.append(_row(label, method, li, ki, "h1", h1_rho(li, ki), None, 0, KEYS[ki]))
            for j, hyp in enumerate(("h0_unwatermarked", "h0_wrong_key", "h0_wrong_key")):
                out.append(_row(label, method, li, ki, hyp, null_rho(li, ki, j), None, 0, KEYS[ki] + 1000 * j))
    return out


def multi_bit_rows(label, method, h1_ber, wrong_ber):
    out = []
    for li in range(len(LEVELS)):
        for ki in range(len(KEYS)):
            b = h1_ber(li, ki)
            out.append(_row(label, method, li, ki, "h1", 1 - 2 * b, b, 64, KEYS[ki]))
            w = wrong_ber(li, ki)
            out.append(_row(label, method, li, ki, "h0_wrong_key", 1 - 2 * w, w, 64, KEYS[ki] + 1000))
    return out


def _folder(folder: Path, rows, labels) -> Path:
    folder.mkdir(parents=True)
    (folder / "results.csv").write_text(rows_to_csv(rows, COLUMNS))
    methods = [{"name": m, "label": lb, "params": {}} for lb, m in labels.items()]
    config = {"name": folder.name, "seed": 5, "keys": KEYS, "trials": 1, "models": [MODEL], "methods": methods,
              "attacks": ATTACKS, "metrics": ["mrms"], "attack_metrics": []}
    write_manifest(folder / "manifest.json", config, "", Path("c.yaml"), {MODEL: {"path": MODEL, "sha256": "ab" * 32}},
                   {"cells": len(rows)})
    return folder


def _wave(li, ki):  # differs from level to level and key to key, in [0, 0.3]
    return 0.05 * ((3 * li + 5 * ki) % 7)


def _clean_h1(li, ki):
    return 0.4 + _wave(li, ki)


def _leaky_h1(li, ki):  # a little more correlation than the clean method on every cell
    return 0.45 + _wave(li, ki)


def _clean_null(li, ki, j):  # |rho| <= 0.1: never detected at 0.15
    return 0.02 * (((li + 2 * ki + 3 * j) % 11) - 5)


def _leaky_null(li, ki, j):  # every fourth null row reads 0.6 ... 0.9: 25 % false positives at 0.15
    n = (li * len(KEYS) + ki) * 3 + j
    return 0.6 + 0.1 * ((n // 4) % 4) if n % 4 == 0 else _clean_null(li, ki, j)


def _expected_tpr(h1_rho, null_rho, fpr):
    """By hand: the threshold leaves floor(fpr n) of the n null values above it; TPR = mean over levels of
    the share of H1 rho above it."""
    null = np.sort([null_rho(li, ki, j) for li in range(4) for ki in range(len(KEYS)) for j in range(3)])[::-1]
    t = null[int(np.floor(fpr * len(null) + 1e-9))]
    return np.mean([np.mean([h1_rho(li, ki) > t for ki in range(len(KEYS))]) for li in range(4)]), t


def test_a_zero_bit_method_with_25_percent_false_positives_cannot_rank_above_one_without(tmp_path):
    rows = (zero_bit_rows("clean", "test_zero_clean", _clean_h1, _clean_null)
            + zero_bit_rows("leaky", "test_zero_leaky", _leaky_h1, _leaky_null))
    run = _folder(tmp_path / "r", rows, {"clean": "test_zero_clean", "leaky": "test_zero_leaky"})
    d = pd.read_csv(run / "results.csv")
    h1 = d[d["hypothesis"] == "h1"]
    # the premise: same TPR at their own threshold (every H1 row detected), and 1 - rho prefers the leaky one
    assert h1.groupby("method_label")["detected"].mean().to_dict() == {"clean": 1.0, "leaky": 1.0}
    mean_rho = h1.groupby("method_label")["rho"].mean()
    assert 1 - mean_rho["leaky"] < 1 - mean_rho["clean"]
    null = d[d["hypothesis"] != "h1"]
    fpr = null.groupby(["method_label", "hypothesis"])["detected"].mean()
    assert fpr["leaky"].between(0.2, 0.3).all() and (fpr["clean"] == 0).all()

    (lg,) = leagues([read_source(run)])
    r = lg.ranking.set_index("method setting")
    assert set(r["track"]) == {"blindness unknown, zero-bit (score 1 - TPR@1%FPR)"}
    assert r.loc["clean", "rank"] == 1 and r.loc["leaky", "rank"] == 2  # separated, the leaky one below
    for label, h1f, nullf in (("clean", _clean_h1, _clean_null), ("leaky", _leaky_h1, _leaky_null)):
        tpr, _ = _expected_tpr(h1f, nullf, 0.01)
        assert r.loc[label, "TPR@1%FPR"] == pytest.approx(tpr)
        assert r.loc[label, "error"] == pytest.approx(1 - tpr)
        assert r.loc[label, "TPR@1%FPR lo"] - 1e-12 <= tpr <= r.loc[label, "TPR@1%FPR hi"] + 1e-12
        want = null[null["method_label"] == label].groupby("hypothesis")["detected"].mean()
        assert r.loc[label, "FPR unwatermarked"] == pytest.approx(want["h0_unwatermarked"])
        assert r.loc[label, "FPR wrong key"] == pytest.approx(want["h0_wrong_key"])
    assert r.loc["clean", "TPR@1%FPR"] == pytest.approx(1.0) and r.loc["leaky", "TPR@1%FPR"] < 0.5
    # 120 null rows resolve 1 % but not 0.1 %: the note says so
    assert r["resolved 0.01"].all() and not r["resolved 0.001"].any()
    assert any(n.startswith("Too few null rows to resolve FPR 0.1% (needs 1000): cow / clean (120 null rows), "
                            "cow / leaky (120 null rows)") for n in lg.notes)
    assert not any("ignores false" in n for n in lg.notes)

    out = tmp_path / "o"
    assert main(["leaderboard", str(run), "--out", str(out), "--no-render"]) == 0
    md = (out / "leaderboard.md").read_text()
    head = next(l for l in md.splitlines() if l.startswith("| rank |"))
    for col in ("TPR@1%FPR", "TPR@0.1%FPR", "FPR unwatermarked", "FPR wrong key"):
        assert f"| {col} |" in head
    assert re.search(r"\| 1 \| clean \| 0\.000 \[0\.000, 0\.000\] \|", md)
    assert "TPR@FPR = share of the H1 rows" in md  # the page explains the columns


def test_without_null_rows_zero_bit_keeps_1_minus_rho_with_a_note(tmp_path):
    rows = [r for r in zero_bit_rows("clean", "test_zero_clean", _clean_h1, _clean_null) if r["hypothesis"] == "h1"]
    run = _folder(tmp_path / "r", rows, {"clean": "test_zero_clean"})
    (lg,) = leagues([read_source(run)])
    r = lg.ranking.set_index("method setting")
    assert r.loc["clean", "track"] == "blindness unknown, zero-bit (score 1 - rho)"
    want = np.mean([np.mean([1 - _clean_h1(li, ki) for ki in range(len(KEYS))]) for li in range(4)])
    assert r.loc["clean", "error"] == pytest.approx(want)
    assert any("ranked by 1 - rho: the ranking ignores false positives" in n for n in lg.notes)


def test_per_attack_thresholds_are_shown_where_they_differ(tmp_path):
    def smooth_null(li, ki, j):  # the unwatermarked mesh reads 0.3 ... 0.5 after smoothing (level 2), ~0 elsewhere
        return 0.3 + 0.02 * ((ki + j) % 11) if li == 2 else _clean_null(li, ki, j)

    def h1(li, ki):
        return 0.2 + _wave(li, ki)

    run = _folder(tmp_path / "r", zero_bit_rows("s", "test_zero_s", h1, smooth_null), {"s": "test_zero_s"})
    (lg,) = leagues([read_source(run)])
    r = lg.ranking.iloc[0]
    pooled, t = _expected_tpr(h1, smooth_null, 0.01)
    assert r["TPR@1%FPR"] == pytest.approx(pooled)
    # per attack: the noise and quantize cells meet their own (low) thresholds; smoothing its high one
    def rate(li, tt):
        return np.mean([h1(li, ki) > tt for ki in range(len(KEYS))])

    per = {}
    for li, (name, _, _) in enumerate(LEVELS):
        vals = np.sort([smooth_null(l, ki, j) for l in range(4) if LEVELS[l][0] == name
                        for ki in range(len(KEYS)) for j in range(3)])[::-1]
        per[li] = vals[int(np.floor(0.01 * len(vals) + 1e-9))] if len(vals) * 0.01 >= 1 else vals[0]
    assert r["TPR@1%FPR per attack"] == pytest.approx(np.mean([rate(li, per[li]) for li in range(4)]))
    assert r["TPR@1%FPR per attack"] > pooled
    out = tmp_path / "o"
    assert main(["leaderboard", str(run), "--out", str(out), "--no-render"]) == 0
    assert "| TPR@1%FPR per attack |" in (out / "leaderboard.md").read_text()


def test_a_keyless_multi_bit_method_is_flagged_and_shows_its_wrong_key_ber(tmp_path):
    def ber(li, ki):
        return 0.02 * ((3 * li + 5 * ki) % 7)

    def chance(li, ki):
        return 0.5 + 0.03 * (((li + 3 * ki) % 5) - 2)

    rows = (multi_bit_rows("keyless", "test_keyless", ber, ber)  # any key reads the same bits
            + multi_bit_rows("keyed", "test_keyed", ber, chance))
    run = _folder(tmp_path / "r", rows, {"keyless": "test_keyless", "keyed": "test_keyed"})
    (lg,) = leagues([read_source(run)])
    r = lg.ranking.set_index("method setting")
    assert bool(r.loc["keyless", "key-independent"]) and not bool(r.loc["keyed", "key-independent"])
    assert r.loc["keyless", "key dependence"] == pytest.approx(0.0)
    mean_chance = np.mean([np.mean([chance(li, ki) for ki in range(len(KEYS))]) for li in range(4)])
    assert r.loc["keyed", "wrong-key BER"] == pytest.approx(mean_chance)
    assert r.loc["keyless", "wrong-key BER"] == pytest.approx(r.loc["keyless", "error"])
    out = tmp_path / "o"
    assert main(["leaderboard", str(run), "--out", str(out), "--no-render"]) == 0
    md = (out / "leaderboard.md").read_text()
    assert "**cow / keyless: detection does not depend on the key**" in md and "cow / keyed: detection" not in md
    line = next(l for l in md.splitlines() if re.match(r"\| \d \| keyless \|", l))
    assert "KEY-INDEPENDENT (0.00)" in line
    assert "KEY-INDEPENDENT" not in next(l for l in md.splitlines() if re.match(r"\| \d \| keyed \|", l))
    html = (out / "leaderboard.html").read_text()
    assert "KEY-INDEPENDENT" in html and "detection does not depend on the key" in html


# -- end to end: a sweep mixing calibrated and uncalibrated settings, with null runs ----------------------
PLUGIN = '''
"""Two test-only multi-bit methods: the payload as the signs of x offsets of n_bits vertices, chosen by
the key (test_keyed) or the same vertices for every key (test_keyless: it ignores its key)."""
import numpy as np

from watermark.base import Method, key_rng, payload_from_key, register_method, score_bits
from watermark.params import Param


class _Offsets(Method):
    summary = "test plugin method"
    blind = False
    params = (Param("n_bits", "int", 16, "bits", low=1, high=64),
              Param("step", "float", 1e-3, "offset (diagonals)", low=0, low_open=True))
    keyed = True

    def _ids(self, key, n_vertices, n_bits):
        return key_rng(key if self.keyed else 0, 3).permutation(n_vertices)[:n_bits]

    def embed(self, mesh, key, payload=None, **params):
        p = self.validate(params)
        bits = payload_from_key(key, p["n_bits"])
        v = mesh.vertices.copy()
        v[self._ids(key, mesh.n_vertices, p["n_bits"]), 0] += (2.0 * bits - 1) * p["step"] * mesh.bbox_diagonal
        return mesh.with_vertices(v), {"method": self.name, "key": int(key), "payload": bits.tolist(), "params": p}

    def extract(self, tested, record, original=None):
        p = self.validate(record["params"])
        ids = self._ids(int(record["key"]), original.n_vertices, p["n_bits"])
        bits = (tested.vertices[ids, 0] - original.vertices[ids, 0] > 0).astype(int)
        return score_bits(record["payload"], bits, 0.5)


@register_method
class Keyed(_Offsets):
    name = "test_keyed"


@register_method
class Keyless(_Offsets):
    name = "test_keyless"
    keyed = False
'''

CONFIG = """\
name: mixed
seed: 7
trials: 1
plugins: [offsets.py]
models: [pymeshlab:cow]
methods:
  - {name: cho2007_mean, label: cho-geo, params: {n_bits: 16}, calibrate: {metric: mrms, target: 0.001}}
  - {name: test_keyed, label: keyed}
  - {name: test_keyless, label: keyless}
keys: [2, 3411086371]
attacks:
  - name: none
  - name: noise_uniform
    levels: {amplitude: [0.0002]}
  - name: quantize
    levels: {bits: [10]}
metrics: [mrms]
attack_metrics: []
null_runs: {unwatermarked: true, wrong_keys: 1}
plots: false
"""


def _league_labels(md: str) -> dict[str, set]:
    out = {}
    for block in re.split(r"\n(?=## )", md):
        if block.startswith("## "):
            out[block.splitlines()[0][3:]] = set(re.findall(r"^\| \d+ \| ([^|]+?) \|", block, flags=re.M))
    return out


@pytest.mark.slow
def test_a_run_mixing_calibrated_and_uncalibrated_settings_reports_and_ranks(tmp_path):
    (tmp_path / "offsets.py").write_text(textwrap.dedent(PLUGIN))
    (tmp_path / "mixed.yaml").write_text(CONFIG)
    run = tmp_path / "run"
    assert main(["run", str(tmp_path / "mixed.yaml"), "--out", str(run), "--quiet"]) == 0
    d = pd.read_csv(run / "results.csv")
    assert d["calib_target"].notna().any() and d["calib_target"].isna().any()  # the mix the crash needed
    assert main(["report", str(run), "--html"]) == 0
    assert (run / "report" / "leaderboard.html").stat().st_size > 0
    assert (run / "report" / "detection_fpr.csv").stat().st_size > 0
    board = tmp_path / "board"
    assert main(["leaderboard", str(run), "--out", str(board)]) == 0
    for name in ("leaderboard.html", "leaderboard.md", "leaderboard.tex"):
        assert (board / name).stat().st_size > 0
    md = (board / "leaderboard.md").read_text()
    assert _league_labels(md) == {"Geometric: d_MRMS = 0.1 % of the diagonal": {"cho-geo"},
                                  "Uncalibrated (each setting at its own strength)": {"keyed", "keyless"}}
    assert "**cow / keyless: detection does not depend on the key**" in md
    assert "cow / keyed: detection" not in md
    for page in (board / "leaderboard.html", run / "report" / "leaderboard.html"):
        assert "detection does not depend on the key" in page.read_text()
