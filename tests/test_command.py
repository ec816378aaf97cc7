"""Issue 12: command-line methods in any language (``watermark.command``).

The tool driven here is ``examples/awk-method/awkmark``, POSIX sh + awk: no Python. It runs in a
sweep next to ``average_normal``; each way a tool can fail (non-zero exit, timeout, bad JSON, no
mesh written, an unreadable mesh) is one ``status=error`` row carrying the tool's last stderr
line, and the rest of the sweep is unaffected.
"""
from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from bench.cli import main
from watermark.base import get_method
from watermark.command import ToolError, fill_template
from watermark.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
AWKMARK = ROOT / "examples" / "awk-method" / "awkmark"

pytestmark = pytest.mark.skipif(shutil.which("awk") is None or shutil.which("sh") is None,
                                reason="the example tool needs sh and awk")

EMBED = f"{AWKMARK} embed {{input}} {{output}} {{key}} {{payload}}"
EXTRACT = f"{AWKMARK} extract {{tested}} {{original}} {{key}} {{n_bits}}"


def _params(**over):
    p = {"embed": EMBED, "extract": EXTRACT, "blind": False, "n_bits": 16, "format": "off"}
    p.update(over)
    return p


def test_templates_split_like_a_shell_and_keep_other_braces():
    argv = fill_template("awk '{print $1}' {input} \"a b/{output}\" --key={key}",
                         {"input": "/t/in.off", "output": "o.off", "key": "7"})
    assert argv == ["awk", "{print $1}", "/t/in.off", "a b/o.off", "--key=7"]
    with pytest.raises(ParameterError):
        fill_template("tool 'unclosed", {})


@pytest.mark.slow
def test_awk_tool_round_trip_in_memory(bunny):
    method = get_method("command")
    wm, rec = method.embed(bunny, 4242, **_params())
    assert wm.n_vertices == bunny.n_vertices and np.array_equal(wm.faces, bunny.faces)
    moved = np.linalg.norm(wm.vertices - bunny.vertices, axis=1)
    assert moved.min() > 0  # the tool moved every vertex (radially, alpha 0.002 of the mean radius)
    res = method.extract(wm, rec, bunny)
    assert res.ber == 0.0 and res.rho == 1.0 and res.detected and res.n_watermarked == 16
    wrong = method.extract(wm, dict(rec, key=999), bunny)
    assert wrong.ber > 0.2  # another key's chips: about half the bits
    # zero-bit: the tool answers rho on stdout (no {result} in the template), with the symbol count
    wm0, rec0 = method.embed(bunny, 5, **_params(n_bits=0))
    r0 = method.extract(wm0, rec0, bunny)
    assert r0.ber is None and r0.rho == 1.0 and r0.n_watermarked == bunny.n_vertices and r0.p_value < 1e-12


def test_tool_failures_raise_tool_error_with_its_stderr(bunny):
    method = get_method("command")
    with pytest.raises(ToolError, match="exited with status 3: embed exploded"):
        method.embed(bunny, 1, **_params(embed="sh -c 'echo embed exploded >&2; exit 3'"))
    with pytest.raises(ToolError, match="wrote no mesh"):
        method.embed(bunny, 1, **_params(embed="true"))
    with pytest.raises(ToolError, match="not found"):
        method.embed(bunny, 1, **_params(embed="no-such-tool-for-meshmark {input} {output}"))
    with pytest.raises(ParameterError, match="'extract'"):
        method.embed(bunny, 1, **_params(extract=""))


FAILING = {
    "fail-exit": {"extract": "sh -c 'echo extract exploded >&2; exit 3'"},
    "fail-timeout": {"extract": "sleep 600", "timeout_s": 0.5},  # clock: ok (a tool that never answers)
    "fail-json": {"extract": "echo not-json-at-all"},
    "fail-bits": {"extract": "echo '{\"bits\": \"0101\"}'"},
    "fail-nomesh": {"embed": "true"},
    "fail-badmesh": {"embed": "sh -c 'echo OFF > {output}; echo 5 1 0 >> {output}'"},
}
CHECK = "embed: EmbeddingError: method command: self-check: extraction from the watermarked mesh as stored"
EXPECTED = {  # an extract tool that always fails is caught by the embedding's self-check (issue 16)
    "fail-exit": f"{CHECK} (float64) failed: ToolError: command extract: sh exited with status 3: extract exploded",
    "fail-timeout": f"{CHECK} (float64) failed: ToolError: command extract: sleep timed out after 0.5 s",
    "fail-json": f"{CHECK} (float64) failed: ToolError: command extract: the answer is not a JSON object: "
                 "'not-json-at-all'",
    "fail-bits": f"{CHECK} (float64) failed: ToolError: command extract: 4 bits, expected 16",
    "fail-nomesh": "embed: ToolError: command embed: the tool wrote no mesh",
    "fail-badmesh": "embed: ToolError: command embed: the tool's mesh is unreadable",
}


def _method_yaml(label: str, params: dict) -> str:
    lines = [f"  - name: command", f"    label: {label}", "    params:"]
    for k, v in params.items():
        lines.append(f"      {k}: {json.dumps(v)}")
    return "\n".join(lines)


@pytest.mark.slow
def test_sweep_with_the_awk_tool_next_to_average_normal(tmp_path):
    methods = ["  - name: average_normal", _method_yaml("awkmark", _params())]
    methods += [_method_yaml(label, _params(**over)) for label, over in FAILING.items()]
    cfg = tmp_path / "command.yaml"
    cfg.write_text("name: command\nseed: 1\nmodels: [pymeshlab:cow]\nmethods:\n" + "\n".join(methods) + "\n"
                   "keys: 1\nattacks:\n  - name: none\n  - name: noise_uniform\n    levels: {amplitude: [0.0001]}\n"
                   "  - name: simplify\n    levels: {faces_removed: [0.1]}\n"
                   "metrics: [mrms]\nattack_metrics: []\nnull_runs: {wrong_keys: 1}\nplots: false\n")
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--jobs", "2", "--quiet"]) == 1  # some cells failed
    rows = list(csv.DictReader((out / "results.csv").open()))
    by = {}
    for r in rows:
        by.setdefault(r["method_label"], []).append(r)
    assert all(r["status"] == "ok" for r in by["average_normal"])
    awk_h1 = [r for r in by["awkmark"] if r["hypothesis"] == "h1"]
    assert [r["attack"] for r in awk_h1] == ["none", "noise_uniform", "simplify"]
    assert [r["ber"] for r in awk_h1[:2]] == ["0.0", "0.0"] and all(r["rho"] == "1.0" for r in awk_h1[:2])
    assert float(awk_h1[0]["embed_mrms"]) > 0
    # the tool itself fails on a mesh with other vertex ids: that one cell is an error, with its stderr line
    assert awk_h1[2]["status"] == "error" and awk_h1[2]["error"].startswith(
        f"extract: ToolError: command extract: {AWKMARK} exited with status 3: awkmark: the tested mesh has ")
    wrong = [r for r in by["awkmark"] if r["hypothesis"] == "h0_wrong_key" and r["status"] == "ok"]
    assert len(wrong) == 2 and all(float(r["ber"]) > 0.1 for r in wrong)
    for label, expected in EXPECTED.items():
        h1 = [r for r in by[label] if r["hypothesis"] == "h1"]
        assert len(h1) == 3 and all(r["status"] == "error" for r in h1), label
        assert all(r["error"].startswith(expected) for r in h1), (label, h1[0]["error"])


@pytest.mark.slow
def test_a_relative_program_path_is_relative_to_where_meshmark_runs(bunny, monkeypatch):
    monkeypatch.chdir(ROOT)  # the tool itself runs in a temporary folder
    rel = str(AWKMARK.relative_to(ROOT))
    method = get_method("command")
    wm, rec = method.embed(bunny, 8, **_params(embed=f"{rel} embed {{input}} {{output}} {{key}} {{payload}}",
                                               extract=f"{rel} extract {{tested}} {{original}} {{key}} {{n_bits}}"))
    assert method.extract(wm, rec, bunny).ber == 0.0


def test_a_bare_off_in_yaml_gets_a_quoting_hint():
    with pytest.raises(ParameterError, match="quote it"):
        get_method("command").validate(_params(format=False))
