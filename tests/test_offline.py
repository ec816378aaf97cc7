"""Issue 12: the offline protocol (``meshmark attack-set`` + ``meshmark score``, ``bench.offline``).

A round trip with a built-in method's own extraction as the "user's extractor": embed through the
CLI, write the attack set, extract every attacked file, score the detections; every rho, BER,
p-value and attack MRMS equals the sweep's for the same config and key.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from bench.api import run
from bench.cli import main
from bench.offline import detections_csv
from watermark.base import get_method
from watermark.mesh import load_mesh_as_given

KEY = 77
CONFIG = f"""\
name: offline
seed: 5
trials: 2
models: [pymeshlab:cow]
methods:
  - name: cho2007_mean
    params: {{n_bits: 16}}
keys: [{KEY}]
attacks:
  - name: none
  - name: noise_uniform
    levels: {{amplitude: [0.001, 0.005]}}
  - name: quantize
    levels: {{bits: [9]}}
  - name: smooth_laplacian
    levels: {{lambda_: 0.1, iterations: [10]}}
  - name: rotate
    levels: {{degrees: [30.0], axis: random}}
  - name: reorder
metrics: [mrms]
attack_metrics: [mrms]
plots: false
"""


@pytest.fixture(scope="module")
def roundtrip(tmp_path_factory):
    d = tmp_path_factory.mktemp("offline")
    cfg = d / "offline.yaml"
    cfg.write_text(CONFIG)
    sweep = run(cfg, out=d / "sweep", jobs=1)
    assert main(["embed", "pymeshlab:cow", "--method", "cho2007_mean", "--key", str(KEY), "--param", "n_bits=16",
                 "--out", str(d / "wm.ply")]) == 0
    record = json.loads((d / "wm.json").read_text())
    assert main(["attack-set", str(cfg), "--watermarked", f"pymeshlab:cow={d / 'wm.ply'}", "--out", str(d / "set"),
                 "--quiet"]) == 0
    index = list(csv.DictReader((d / "set" / "index.csv").open()))
    method = get_method("cho2007_mean")  # the "user's extractor": reads each attacked file
    dets = [{"id": r["id"], "bits": "".join(map(str, method.extract(load_mesh_as_given(d / "set" / r["path"]), record).bits))}
            for r in index]
    (d / "detections.csv").write_text(detections_csv(dets))
    payload = "".join(map(str, record["payload"]))
    assert main(["score", str(d / "set" / "index.csv"), str(d / "detections.csv"), "--payload", payload,
                 "--key", str(KEY), "--out", str(d / "scored"), "--no-plots"]) == 0
    scored = list(csv.DictReader((d / "scored" / "results.csv").open()))
    return d, sweep, index, scored


def test_attack_set_index_lists_every_cell_with_its_seed(roundtrip):
    d, sweep, index, _ = roundtrip
    h1 = [r for r in sweep.rows if r["hypothesis"] == "h1"]
    assert len(index) == len(h1) == 1 + 2 * 2 + 1 + 1 + 2 + 2
    for i, s in zip(index, h1):
        assert (i["attack"], i["level"], int(i["trial"]), int(i["attack_seed"])) == \
               (s["attack"], s["level"], s["trial"], s["attack_seed"])
        assert (d / "set" / i["path"]).is_file() and i["status"] == "ok"


def test_score_reproduces_the_sweep_exactly(roundtrip):
    _, sweep, index, scored = roundtrip
    h1 = [r for r in sweep.rows if r["hypothesis"] == "h1"]
    assert len(scored) == len(h1)
    for got, want in zip(scored, h1):
        assert got["status"] == "ok", got["error"]
        for col in ("rho", "ber", "p_value", "attack_mrms"):
            assert float(got[col]) == float(want[col]), (want["attack"], want["level"], col)
        assert got["detected"] == ("true" if want["detected"] else "false")
    assert any(float(r["ber"]) > 0 for r in scored)  # the set has attacks that cost bits, not only lossless ones


def test_score_reports_missing_and_bad_detections_as_error_rows(roundtrip, tmp_path):
    d, _, index, _ = roundtrip
    rows = [{"id": index[0]["id"], "bits": "01"}, {"id": index[1]["id"], "bits": "0" * 16}]
    (tmp_path / "det.csv").write_text(detections_csv(rows))
    assert main(["score", str(d / "set" / "index.csv"), str(tmp_path / "det.csv"), "--payload", "1" * 16,
                 "--out", str(tmp_path / "o"), "--no-plots"]) == 1
    out = list(csv.DictReader((tmp_path / "o" / "results.csv").open()))
    assert out[0]["status"] == "error" and "2 bits, expected 16" in out[0]["error"]
    assert out[1]["status"] == "ok" and float(out[1]["ber"]) == 1.0
    assert all(r["status"] == "error" and "no detection for id" in r["error"] for r in out[2:])
    (tmp_path / "dup.csv").write_text("id,bits\nc00001,0\nc00001,1\n")
    assert main(["score", str(d / "set" / "index.csv"), str(tmp_path / "dup.csv"), "--payload", "1",
                 "--out", str(tmp_path / "o2")]) == 2


def test_attack_set_refuses_a_model_not_in_the_config(roundtrip, tmp_path, capsys):
    d = roundtrip[0]
    assert main(["attack-set", str(d / "offline.yaml"), "--watermarked", f"cow={d / 'wm.ply'}",
                 "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "'cow'" in err and "pymeshlab:cow" in err and "\n" == err[-1] and err.count("\n") == 1
    assert not (tmp_path / "s" / "index.csv").exists()


def test_meshmark_extract_prints_the_bits_a_detections_csv_takes(roundtrip, capsys):
    d, _, index, _ = roundtrip
    dets = {r["id"]: r["bits"] for r in csv.DictReader((d / "detections.csv").open())}
    for r in index[:3]:
        capsys.readouterr()
        assert main(["extract", str(d / "set" / r["path"]), "--record", str(d / "wm.json"), "--bits"]) == 0
        assert json.loads(capsys.readouterr().out)["bits"] == dets[r["id"]]
    assert main(["extract", str(d / "set" / index[0]["path"]), "--record", str(d / "wm.json")]) == 0
    assert "bits" not in json.loads(capsys.readouterr().out)  # the payload is not printed unasked


def test_score_carries_the_attack_sets_protocol_and_ranks_with_the_sweep(roundtrip):
    """Issue 35, item 4: the attack set's set.json holds the config's protocol and score's
    manifest.json carries it, so the leaderboard puts the offline rows and the sweep's of the same
    config in one protocol group and one league (no "differs" note)."""
    from bench.report.leaderboard import leagues, protocol_groups, read_source

    d, sweep, _, _ = roundtrip
    sweep_manifest = json.loads((d / "sweep" / "manifest.json").read_text())
    scored_manifest = json.loads((d / "scored" / "manifest.json").read_text())
    assert scored_manifest["protocol"] == sweep_manifest["protocol"]
    assert scored_manifest["protocol_sha256"] == sweep_manifest["protocol_sha256"]
    sources = [read_source(d / "sweep"), read_source(d / "scored")]
    groups, prints, notes = protocol_groups(sources)
    assert groups == [0, 0] and prints == [sweep_manifest["protocol_sha256"]] and notes == []
    (lg,) = leagues(sources)
    assert set(lg.data["method_label"]) == {"cho2007_mean", "offline"}
    assert not any("differs" in n or "vs" in n for n in lg.notes)
