"""Issue 24 on small synthetic run folders (a results.csv and the manifest bench.sweep.results writes):
intervals, ties, tracks, the trade-off curve and the protocol leagues of ``meshmark leaderboard``."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.cli import main
from bench.report import league_ranking
from bench.report.leaderboard import read_source, leagues
from bench.sweep.results import COLUMNS, rows_to_csv, write_manifest
from conftest import chromium, console, needs_chromium

KEYS = [11, 22, 33, 44]
LEVELS = [("noise_uniform", "noise", {"amplitude": 0.001}), ("noise_uniform", "noise", {"amplitude": 0.003}),
          ("smooth_laplacian", "smoothing", {"lambda_": 0.1, "iterations": 5}),
          ("quantize", "quantization", {"bits": 9})]
ATTACKS = [{"name": "noise_uniform", "levels": {"amplitude": [0.001, 0.003]}},
           {"name": "smooth_laplacian", "levels": {"lambda_": 0.1, "iterations": [5]}},
           {"name": "quantize", "levels": {"bits": [9]}}]
MODEL = "pymeshlab:cow"


def _rows(label, method, ber, target=0.0002, n_bits=64):
    """One H1 row per level and key; ``ber(level index, key index)`` its BER (None: zero-bit, rho = 1 - value)."""
    out = []
    for li, (name, family, level) in enumerate(LEVELS):
        for ki, key in enumerate(KEYS):
            e = float(ber(li, ki))
            out.append({"model": MODEL, "n_vertices": 100, "n_faces": 196, "method": method, "method_label": label,
                        "method_params": json.dumps({"n_bits": n_bits}), "key": key, "attack": name,
                        "attack_family": family, "level": json.dumps(level), "trial": 0, "rho": 1 - 2 * e if n_bits else 1 - e,
                        "ber": e if n_bits else None, "status": "ok", "hypothesis": "h1", "embed_mrms": target,
                        "n_watermarked": 64, "t_embed_s": 0.1, "t_extract_s": 0.01, "strength": 0.01,
                        "calib_target": target, "calib_reached": target})
    return out


def _run(folder: Path, settings: dict, attacks=ATTACKS) -> Path:
    """A run folder: ``settings`` = {label: (method, ber function, target)}."""
    rows, methods = [], []
    for label, (method, ber, target) in settings.items():
        rows += _rows(label, method, ber, target)
        methods.append({"name": method, "label": label, "params": {"n_bits": 64},
                        "calibrate": {"metric": "mrms", "target": target}})
    folder.mkdir(parents=True)
    (folder / "results.csv").write_text(rows_to_csv(rows, COLUMNS))
    config = {"name": folder.name, "seed": 5, "keys": KEYS, "trials": 1, "models": [MODEL], "methods": methods,
              "attacks": attacks, "metrics": ["mrms"], "attack_metrics": ["mrms"]}
    write_manifest(folder / "manifest.json", config, "", Path("c.yaml"), {MODEL: {"path": MODEL, "sha256": "ab" * 32}},
                   {"cells": len(rows)})
    return folder


def spread(base):  # a BER that differs from level to level and key to key
    return lambda li, ki: base + 0.01 * ((3 * li + 5 * ki) % 7)


def test_intervals_ties_and_separation(tmp_path):
    run = _run(tmp_path / "r", {"a": ("cho2007_mean", spread(0.05), 0.0002),
                                "a-again": ("cho2007_mean", spread(0.05), 0.0002),  # the same numbers as a
                                "worse": ("cho2007_variance", spread(0.15), 0.0002)})  # a + 0.1 on every cell
    (lg,) = leagues([read_source(run)])
    r = lg.ranking.set_index("method setting")
    # the point error is the level-weighted mean, and the interval holds it
    want = np.mean([np.mean([spread(0.05)(li, ki) for ki in range(4)]) for li in range(4)])
    assert r.loc["a", "error"] == pytest.approx(want)
    assert r.loc["a", "error lo"] < want < r.loc["a", "error hi"]
    # identical settings tie (p = 1, rank 1 both); the one worse on all 16 cells by 0.1 is separated
    # from both, so two settings beat it: rank 3 (competition ranking, as 1, 1, 3 in sport)
    assert r.loc["a", "rank"] == r.loc["a-again", "rank"] == 1 and r.loc["worse", "rank"] == 3
    assert r.loc["worse", "error"] - r.loc["a", "error"] == pytest.approx(0.1)
    first = lg.ranking.iloc[0]
    assert first["p vs next"] == 1.0 and first["n vs next"] == 16
    md = (tmp_path / "o" / "leaderboard.md")
    assert main(["leaderboard", str(run), "--out", str(tmp_path / "o"), "--no-render"]) == 0
    text = md.read_text()
    assert re.search(rf"\| 1 \| a \| {want:.3f} \[\d\.\d{{3}}, \d\.\d{{3}}\] \|", text)
    assert "paired sign-flip permutation test" in text and "vs next" in text
    tex = (tmp_path / "o" / "leaderboard.tex").read_text()
    assert f"{want:.3f} [" in tex


def test_a_constant_error_has_a_point_interval(tmp_path):
    run = _run(tmp_path / "r", {"flat": ("cho2007_mean", lambda li, ki: 0.125, 0.0002),
                                "other": ("cho2007_variance", spread(0.2), 0.0002)})
    r = leagues([read_source(run)])[0].ranking.set_index("method setting")
    assert r.loc["flat", "error lo"] == r.loc["flat", "error"] == r.loc["flat", "error hi"] == pytest.approx(0.125)


def test_blind_and_non_blind_are_ranked_apart_and_a_lone_track_has_a_note(tmp_path):
    run = _run(tmp_path / "r", {"cho": ("cho2007_mean", spread(0.2), 0.0002),
                                "cho-var": ("cho2007_variance", spread(0.25), 0.0002),
                                "ohbuchi": ("ohbuchi2002_spectral", spread(0.01), 0.0002)})  # non-blind, the lowest
    (lg,) = leagues([read_source(run)])
    tracks = lg.ranking.groupby("track")["method setting"].apply(list).to_dict()
    assert tracks == {"blind, multi-bit (score BER)": ["cho", "cho-var"],
                      "non-blind, multi-bit (score BER)": ["ohbuchi"]}
    r = lg.ranking.set_index("method setting")
    assert r.loc["cho", "rank"] == 1 and r.loc["ohbuchi", "rank"] == 1  # each first in its own track
    assert main(["leaderboard", str(run), "--out", str(tmp_path / "o"), "--no-render"]) == 0
    md = (tmp_path / "o" / "leaderboard.md").read_text()
    assert "### cow: non-blind, multi-bit (score BER)" in md and "### cow: blind, multi-bit (score BER)" in md
    assert f"cow, non-blind, multi-bit (score BER): {league_ranking.NOTE_ONE_TRACK}" in md


@pytest.mark.slow
def test_two_targets_give_curves_ranked_by_area(tmp_path):
    # low: 0.05 at both targets; high: 0.3 at the lower target, 0.01 at the higher one
    run = _run(tmp_path / "r", {"low@0.01": ("cho2007_mean", spread(0.05), 0.0001),
                                "low@0.04": ("cho2007_mean", spread(0.05), 0.0004),
                                "high@0.01": ("cho2007_variance", spread(0.3), 0.0001),
                                "high@0.04": ("cho2007_variance", spread(0.01), 0.0004)})
    (lg,) = leagues([read_source(run)])
    assert lg.targets == [0.0001, 0.0004] and "2 targets" in lg.title
    a = lg.area.set_index("method setting")
    assert sorted(a.index) == ["high", "low"]
    e = lg.ranking.set_index("method setting")["error"]
    # two targets: the area over log10(target) is the mean of the two errors
    assert a.loc["low", "area"] == pytest.approx((e["low@0.01"] + e["low@0.04"]) / 2)
    assert a.loc["high", "area"] == pytest.approx((e["high@0.01"] + e["high@0.04"]) / 2)
    assert a.loc["low", "area"] < a.loc["high", "area"] and a.loc["low", "rank"] == 1
    # per target, each curve wins one
    ranks = lg.ranking.set_index("method setting")["rank"]
    assert ranks["low@0.01"] == 1 and ranks["high@0.04"] == 1
    assert main(["leaderboard", str(run), "--out", str(tmp_path / "o"), "--no-render"]) == 0
    page = (tmp_path / "o" / "leaderboard.html").read_text()
    assert 'id="img-tradeoff"' in page and "ranked by area" in page


def test_curve_names():
    assert league_ranking.curve_name(["wang2011-geometric", "wang2011@0.005", "wang2011@0.04"]) == "wang2011"
    assert league_ranking.curve_name(["low@0.01", "low@0.04"]) == "low"
    assert league_ranking.curve_name(["a-x-0.005", "a-x-0.01"]) == "a-x"
    assert league_ranking.curve_name(["one", "two"]) == "one / two"


def test_pareto_front():
    # (1, 0.5) and (2, 0.1) are not dominated; (2, 0.6) is dominated by (1, 0.5); equal points both stay
    front = league_ranking.pareto_front([1, 2, 2, 3, 3], [0.5, 0.1, 0.6, 0.1, 0.1])
    assert list(front) == [True, True, False, False, False]
    assert list(league_ranking.pareto_front([1, 1], [0.2, 0.2])) == [True, True]


def test_area_weights_over_log_target():
    w = league_ranking.area_weights([0.00005, 0.0001, 0.0002, 0.0004])  # equal log steps: 1/6, 1/3, 1/3, 1/6
    assert list(w.values()) == pytest.approx([1 / 6, 1 / 3, 1 / 3, 1 / 6])


@pytest.mark.slow
def test_runs_of_different_attack_levels_are_two_leagues_unless_pooled(tmp_path):
    one = _run(tmp_path / "one", {"cho": ("cho2007_mean", spread(0.1), 0.0002)})
    other_attacks = [dict(ATTACKS[0], levels={"amplitude": [0.001, 0.005]}), *ATTACKS[1:]]
    two = _run(tmp_path / "two", {"cho-var": ("cho2007_variance", spread(0.2), 0.0002)}, attacks=other_attacks)
    m1, m2 = (json.loads((p / "manifest.json").read_text()) for p in (one, two))
    assert m1["protocol_sha256"] != m2["protocol_sha256"]
    assert main(["leaderboard", str(one), str(two), "--out", str(tmp_path / "o"), "--no-render"]) == 0
    md = (tmp_path / "o" / "leaderboard.md").read_text()
    assert len(re.findall(r"^## ", md, re.M)) == 2
    assert f"[protocol {m1['protocol_sha256']}]" in md and f"[protocol {m2['protocol_sha256']}]" in md
    # the difference is named: the noise level only one of them ran
    assert re.search(r"attack levels only in the first: noise_uniform \{\"amplitude\": 0\.003.*x1; only in the second: "
                     r"noise_uniform \{\"amplitude\": 0\.005", md)
    assert main(["leaderboard", str(one), str(two), "--out", str(tmp_path / "p"), "--no-render", "--pool"]) == 0
    md = (tmp_path / "p" / "leaderboard.md").read_text()
    assert len(re.findall(r"^## ", md, re.M)) == 1 and "Pooled (--pool)" in md and "only in the second" in md
    assert "[protocol" not in md


def test_same_protocol_runs_share_a_league(tmp_path):
    one = _run(tmp_path / "one", {"cho": ("cho2007_mean", spread(0.1), 0.0002)})
    two = _run(tmp_path / "two", {"cho-var": ("cho2007_variance", spread(0.2), 0.0002)})
    lgs = leagues([read_source(one), read_source(two)])
    assert len(lgs) == 1 and set(lgs[0].ranking["method setting"]) == {"cho", "cho-var"}


# -- the page in headless Chromium ------------------------------------------------------------------
@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """A page with two targets (curves, area), two tracks and a two-setting track."""
    root = tmp_path_factory.mktemp("page")
    run = _run(root / "r", {"cho@0.01": ("cho2007_mean", spread(0.12), 0.0001),
                            "cho@0.04": ("cho2007_mean", spread(0.06), 0.0004),
                            "chovar@0.01": ("cho2007_variance", spread(0.3), 0.0001),
                            "chovar@0.04": ("cho2007_variance", spread(0.01), 0.0004),
                            "ohbuchi@0.01": ("ohbuchi2002_spectral", spread(0.02), 0.0001),
                            "ohbuchi@0.04": ("ohbuchi2002_spectral", spread(0.0), 0.0004)})
    assert main(["leaderboard", str(run), "--out", str(root / "o"), "--no-render"]) == 0
    return root / "o" / "leaderboard.html"


@needs_chromium
def test_chromium_shows_intervals_tracks_and_the_curve_at_1280_px(board, tmp_path):
    import html as html_mod

    res = chromium(board.as_uri() + "?selftest=error&table=rank-0-0-0", tmp_path / "p", "--dump-dom",
                   "--window-size=1280,1000")
    assert res.returncode == 0, res.stderr[-2000:]
    assert console(res.stderr) == []
    got = json.loads(html_mod.unescape(re.search(r'<pre id="selftest">(.*?)</pre>', res.stdout, re.S).group(1)))
    # the blind track at 0.01 %: two settings, sorted by the error's value (the interval below it is not sorted on)
    values = [float(c.split("[")[0]) for c in got["before"]]
    assert len(values) == 2 and got["first"] == sorted(got["before"], key=lambda c: float(c.split("[")[0]))
    assert got["second"] == sorted(got["before"], key=lambda c: float(c.split("[")[0]), reverse=True)
    assert all(re.fullmatch(r"\d\.\d{3}\[\d\.\d{3}, \d\.\d{3}\]", c) for c in got["before"])  # value + interval
    images = dict(got["images"])
    assert images["img-tradeoff"] > 0  # the trade-off curve decoded
    assert got["page_width"] <= 1280  # nothing off the right edge at 1280 px
    assert not [t for t in got["overflowing"] if t.startswith(("rank-", "area-"))]  # no ranking table scrolls
    dom = res.stdout
    assert "<h4>cow: blind, multi-bit (score BER)</h4>" in dom and "<h4>cow: non-blind, multi-bit (score BER)</h4>" in dom
    assert league_ranking.NOTE_ONE_TRACK in html_mod.unescape(dom)
    assert "ranked by area" in dom


@needs_chromium
def test_tables_without_javascript(board, tmp_path):
    """The tables are in the page's markup (the script only makes headers clickable): drawn without
    JavaScript (in a sandboxed iframe, where scripts do not run; headless Chromium cannot take a
    screenshot with JavaScript off altogether) the page is the same picture, pixel for pixel."""
    import matplotlib.image

    page = board.read_text()
    tbl = re.search(r'<table class="sortable" id="rank-0-0-0">.*?</table>', page, re.S).group(0)
    assert len(re.findall(r"<tr", tbl)) == 3 and tbl.count('class="ci"') >= 2  # header + 2 settings, intervals
    shots = []
    for name, sandbox in (("js", None), ("nojs", "allow-same-origin")):
        shot, frame = tmp_path / f"{name}.png", tmp_path / f"{name}.html"
        attr = "" if sandbox is None else f'sandbox="{sandbox}" '
        frame.write_text(f'<!DOCTYPE html><html><body style="margin:0"><iframe {attr}'
                         f'src="{board.as_uri()}" style="border:0;width:1280px;height:1600px"></iframe></body></html>')
        # virtual time: the screenshot waits until the page and its images have loaded, however
        # busy the machine is (a real-time screenshot could catch one of the two half-drawn)
        res = chromium(frame.as_uri(), tmp_path / f"p-{name}", "--window-size=1280,1600", "--hide-scrollbars",
                       "--allow-file-access-from-files", "--virtual-time-budget=10000",
                       "--run-all-compositor-stages-before-draw", f"--screenshot={shot}")
        blocked = [m for m in console(res.stderr) if "Blocked script execution" in m]
        assert res.returncode == 0 and console(res.stderr) == blocked and bool(blocked) == (name == "nojs")
        shots.append(matplotlib.image.imread(shot))
    assert shots[0].shape == shots[1].shape == (1600, 1280, shots[0].shape[2])
    assert shots[0][..., :3].min() < 0.2 and np.array_equal(shots[0], shots[1])


@pytest.mark.slow
def test_the_page_is_deterministic(board, tmp_path):
    """Seeded bootstrap and sign flips: the same run folder gives the same bytes."""
    run = board.parent.parent / "r"
    assert main(["leaderboard", str(run), "--out", str(tmp_path / "again"), "--no-render"]) == 0
    for name in ("leaderboard.md", "leaderboard.tex", "leaderboard.html"):
        assert (tmp_path / "again" / name).read_bytes() == (board.parent / name).read_bytes()


def test_protocol_names_seed_keys_and_versions_and_is_rebuilt_for_an_old_manifest(tmp_path):
    from bench.sweep import protocol as proto

    run = _run(tmp_path / "r", {"cho": ("cho2007_mean", spread(0.1), 0.0002)})
    m = json.loads((run / "manifest.json").read_text())
    # resolved levels: the registry's defaults are filled in
    assert {"attack": "quantize", "level": {"bits": 9}, "trials": 1} in m["protocol"]["attacks"]
    assert m["protocol"]["keys"] == KEYS and m["protocol"]["models"] == ["ab" * 32]
    # a manifest written before fingerprints: the same protocol rebuilt from its config, models, packages
    old = {k: v for k, v in m.items() if k not in ("protocol", "protocol_sha256")}
    assert proto.fingerprint(proto.from_manifest(old)) == m["protocol_sha256"]
    other = dict(m["config"], seed=6, keys=2)
    p2 = proto.protocol(other, m["models"], dict(m["packages"], pymeshlab="0.0-other"))
    diffs = proto.differences(m["protocol"], p2)
    assert "seed: 5 vs 6" in diffs and f"versions.pymeshlab: {m['packages']['pymeshlab']} vs 0.0-other" in diffs
    assert any(d.startswith("keys: [11, 22, 33, 44] vs [") for d in diffs)
