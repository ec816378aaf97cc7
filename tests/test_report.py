"""``meshmark report``: tables in the Wang et al. 2010 layout, detection statistics and plots."""
import json
import textwrap

import numpy as np
import pandas as pd
import pytest

from bench.report import run_report as report
from bench.cli import main
from bench.sweep.results import read_results

TINY = """
name: tiny
seed: 11
trials: 2
models: [pymeshlab:cow]
methods:
  - name: average_normal
    params: {alpha: 0.05, capacity: 0.05}
  - name: cho2007_mean  # 64 bins on the 2.9 k-vertex cow: the outer bin cannot move for some keys
    params: {n_bits: 32}  # (the embedding's self-check refuses those), 32 bins embed for this key
keys: 1
attacks:
  - name: none
  - name: noise_uniform
    levels: {amplitude: [0.001, 0.005]}
metrics: []
attack_metrics: [mrms]
plots: false
"""


def _run(tmp_path, name, extra="", attack_metrics="[mrms]"):
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(textwrap.dedent(TINY.replace("attack_metrics: [mrms]", f"attack_metrics: {attack_metrics}") + extra))
    out = tmp_path / name
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    return (_run(tmp, "null", "null_runs: {unwatermarked: true, wrong_keys: 2}\n"),
            _run(tmp, "plain", "", attack_metrics="[]"))


TABLES = ("baseline", "robustness", "robustness_rho")
DETECTION = ("detection_fpr", "detection_thresholds", "detection_tpr", "detection_auc")


@pytest.mark.slow
def test_report_writes_every_file(run_dirs, capsys):
    out = run_dirs[0]
    assert main(["report", str(out)]) == 0
    rep = out / "report"
    for name in TABLES + DETECTION:
        for suffix in (".csv", ".md"):
            assert (rep / f"{name}{suffix}").stat().st_size > 0, name
    for plot in ("robustness_identity", "robustness_noise", "roc_noise", "roc_identity", "robustness_vs_distortion"):
        assert (rep / "plots" / f"{plot}.png").stat().st_size > 0, plot
    text = (rep / "report.md").read_text()
    assert "Detection statistics" in text and "average over geometry attacks" in text
    printed = capsys.readouterr().out.split()
    assert str(rep / "report.md") in printed
    # `meshmark run` writes the same report into its own folder (robustness from the H1 rows only)
    assert (out / "robustness.csv").read_text() == (rep / "robustness.csv").read_text()
    assert (out / "detection_auc.csv").exists()


def test_report_without_null_rows_or_msdm2(run_dirs, tmp_path):
    out = tmp_path / "rep"
    assert main(["report", str(run_dirs[1] / "results.csv"), "--out", str(out)]) == 0
    for name in TABLES:
        assert (out / f"{name}.md").exists()
    for name in DETECTION:
        assert not (out / f"{name}.csv").exists()
    assert "No null-hypothesis rows" in (out / "report.md").read_text()
    base = pd.read_csv(out / "baseline.csv")
    assert "MSDM2" not in base.columns and base["d_MRMS_pct"].isna().all()
    assert (out / "plots" / "robustness_noise.png").exists()
    assert not list((out / "plots").glob("roc_*"))
    assert not (out / "plots" / "robustness_vs_distortion.png").exists()  # no attack_mrms measured


def test_report_of_a_missing_run_is_a_user_error(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "no results.csv" in capsys.readouterr().err


def test_baseline_capacity_and_robustness_columns(run_dirs):
    d = report.prepare(read_results(run_dirs[0] / "results.csv"))
    base = report.baseline(d).set_index("method setting")
    assert base.loc["cho2007_mean", "capacity"] == "32 bits"
    assert base.loc["average_normal", "capacity"] == f"zero-bit ({int(base.loc['average_normal', 'n_watermarked'])} vertices)"
    table, which = report.robustness(d)
    assert which == {"cow / average_normal": "rho", "cow / cho2007_mean": "ber"}
    assert list(table.columns) == ["attack", "level", "cow / average_normal: rho", "cow / cho2007_mean: BER"]
    assert table["level"].tolist() == ["-", "amplitude=0.001", "amplitude=0.005", "2 levels: noise"]
    assert table["attack"].iloc[-1] == report.AVERAGE_ROW


def _synthetic():
    """Two settings on one model: 'an' zero-bit (rho), 'cho' with a payload (BER)."""
    rows = []
    cells = [("none", "identity", "{}", 0.0), ("similarity", "similarity", "{}", 0.0), ("reorder", "reordering", "{}", 0.0),
             ("noise_uniform", "noise", '{"amplitude":0.001}', 0.1), ("noise_uniform", "noise", '{"amplitude":0.005}', 0.3),
             ("quantize", "quantization", '{"bits":8}', 0.2)]
    for method, label, params in (("average_normal", "an", '{"n_bits":0}'), ("cho2007_mean", "cho", '{"n_bits":64}')):
        for attack, fam, level, x in cells:
            for trial, delta in enumerate((-0.05, 0.05)):
                rho = 1 - x + delta
                rows.append({"model": "pymeshlab:cow", "n_vertices": 10, "method": method, "method_label": label,
                             "method_params": params, "key": 1, "attack": attack, "attack_family": fam,
                             "level": level, "trial": trial, "rho": rho, "p_value": 0.1,
                             "ber": (x + delta / 2) if method == "cho2007_mean" else np.nan,
                             "n_watermarked": 64, "status": "ok", "hypothesis": "h1", "t_embed_s": 1.0,
                             "t_extract_s": 0.5, "embed_mrms": 1e-4, "embed_msdm2": 0.2})
    return pd.DataFrame(rows)


def test_robustness_table_layout_and_geometry_average():
    table, which = report.robustness(report.prepare(_synthetic()))
    assert which == {"cow / an": "rho", "cow / cho": "ber"}
    t = table.set_index(["attack", "level"])
    assert t.loc[("noise_uniform", "amplitude=0.005"), "cow / an: rho"] == pytest.approx(0.7)
    assert t.loc[("noise_uniform", "amplitude=0.005"), "cow / cho: BER"] == pytest.approx(0.3)
    avg = table.iloc[-1]
    assert avg["attack"] == report.AVERAGE_ROW
    # noise 0.001, noise 0.005, quantize 8: identity, similarity and reordering left out
    assert avg["cow / cho: BER"] == pytest.approx((0.1 + 0.3 + 0.2) / 3)
    assert avg["cow / an: rho"] == pytest.approx(1 - (0.1 + 0.3 + 0.2) / 3)
    assert avg["level"].startswith("3 levels")
    base = report.baseline(report.prepare(_synthetic()))
    assert base["MSDM2"].tolist() == pytest.approx([0.2, 0.2])
    assert base["d_MRMS_pct"].tolist() == pytest.approx([0.01, 0.01])


def test_short_model_names():
    names = report.short_model_names(["../../shared/models/bunny_holefilled_34835v.off", "x/venus_jigsaw.stl",
                                      "pymeshlab:cow", "a/bunny_other.ply"])
    assert names == {"../../shared/models/bunny_holefilled_34835v.off": "bunny_holefilled_34835v",
                     "x/venus_jigsaw.stl": "venus", "pymeshlab:cow": "cow", "a/bunny_other.ply": "bunny_other"}


def test_winner_column():
    table, which = report.robustness(report.prepare(_synthetic()))
    # 'an' reports rho, 'cho' BER: different scores, no winner named
    assert (report.winners(table, which) == "").all()
    rho_table, w = report.robustness(report.prepare(_synthetic()), score="rho")
    best = report.winners(rho_table, w)
    assert best.iloc[0] == "cow: tie"
