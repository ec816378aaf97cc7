"""``meshmark leaderboard`` (bench.report.leaderboard, bench.report.htmlpage) on small real runs made here.

Two runs on ``pymeshlab:cow`` with ``average_normal`` and ``cho2007_mean`` (16 bits): one
uncalibrated, one calibrated to d_MRMS (as ``configs/wang2010-quick.yaml``). The ranking is checked
against a pandas computation straight from ``results.csv``; the page is opened in headless
Chromium when it is installed.
"""
from __future__ import annotations

import base64
import html
import json
import re
import shutil
import subprocess
from pathlib import Path
from urllib.parse import quote

import pandas as pd
import pytest

from bench.api import run
from bench.cli import main
from bench.report.leaderboard import NOTE_ONE, NOTE_UNCALIBRATED, write_leaderboard
from conftest import chromium, console, needs_chromium

GEOMETRY = ("noise", "smoothing", "quantization", "subdivision", "simplification")  # Wang et al. 2010's
ATTACKS = [
    {"name": "similarity"},
    {"name": "noise_uniform", "levels": {"amplitude": [0.001, 0.005]}},
    {"name": "smooth_laplacian", "levels": {"lambda_": 0.1, "iterations": [5]}},
    {"name": "quantize", "levels": {"bits": [9]}},
    {"name": "simplify", "levels": {"edges_removed": [0.3]}},
]
TARGET = 0.001
#: keys whose calibration reaches the target for both methods (cho2007_mean misses it with some keys on the cow)
KEYS = [2, 3411086371]


def _config(methods):
    return {"name": "lb-test", "seed": 7, "keys": KEYS, "jobs": 2, "models": ["pymeshlab:cow"], "methods": methods,
            "attacks": ATTACKS, "metrics": ["mrms", "msdm2"], "attack_metrics": ["mrms"], "plots": False}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("lb")
    uncal = root / "uncal"
    run(_config([{"name": "average_normal", "label": "an", "params": {"capacity": 0.05}},
                 {"name": "cho2007_mean", "label": "cho", "params": {"n_bits": 16}}]), out=uncal)
    cal = root / "cal"
    calib = {"metric": "mrms", "target": TARGET}
    run(_config([{"name": "average_normal", "label": "an-geo", "params": {"capacity": 0.05, "n_bits": 16},
                  "calibrate": calib},
                 {"name": "cho2007_mean", "label": "cho-geo", "params": {"n_bits": 16}, "calibrate": calib}]), out=cal)
    out = root / "board"
    files = write_leaderboard([uncal, cal], out)
    return {"root": root, "uncal": uncal, "cal": cal, "out": out, "files": files}


def _expected(csv_path: Path) -> pd.DataFrame:
    """Independent of bench.report.run_report: mean over the geometry levels of the level means of BER (1 - rho
    for a zero-bit setting), per label; and per family."""
    d = pd.read_csv(csv_path)
    d = d[(d["status"] == "ok") & (d["hypothesis"].fillna("h1") == "h1") & d["attack_family"].isin(GEOMETRY)].copy()
    zero_bit = d.groupby("method_label")["ber"].apply(lambda s: s.isna().all())
    d["err"] = [1 - r if zero_bit[m] else b for m, r, b in zip(d["method_label"], d["rho"], d["ber"])]
    lev = d.groupby(["method_label", "attack_family", "attack", "level"])["err"].mean().reset_index()
    overall = lev.groupby("method_label")["err"].mean()
    fam = lev.groupby(["method_label", "attack_family"])["err"].mean()
    return overall, fam


def _md_tables(text: str) -> dict[str, pd.DataFrame]:
    """league heading -> its ranking tables (one per model and track) stacked, with a ``track``
    column from the heading above each, parsed back from leaderboard.md."""
    out = {}
    for block in re.split(r"\n(?=## )", text):
        if not block.startswith("## "):
            continue
        lines, frames, heading = block.splitlines(), [], None
        for i, line in enumerate(lines):
            if line.startswith("#"):
                heading = line.lstrip("# ")
            if line.startswith("|") and i + 1 < len(lines) and lines[i + 1].startswith("|---"):
                head = [c.strip() for c in line.strip("|").split("|")]
                rows = []
                for l in lines[i + 2:]:
                    if not l.startswith("|"):
                        break
                    rows.append([c.strip() for c in l.strip("|").split("|")])
                frames.append(pd.DataFrame(rows, columns=head).assign(track=heading.split(": ", 1)[1]))
        out[lines[0][3:]] = pd.concat(frames, ignore_index=True)
    return out


def _value(cell: str) -> float:
    """The value of a cell shown as 'value [low, high]'."""
    return float(cell.split(" [")[0])


@pytest.mark.slow
def test_writes_the_three_files(runs):
    assert sorted(p.name for p in runs["files"]) == ["leaderboard.html", "leaderboard.md", "leaderboard.tex"]
    assert all(p.stat().st_size > 0 for p in runs["files"])


def test_ranking_equals_an_independent_pandas_computation(runs):
    tables = _md_tables((runs["out"] / "leaderboard.md").read_text())
    geo = "Geometric: d_MRMS = 0.1 % of the diagonal"
    assert set(tables) == {geo, "Uncalibrated (each setting at its own strength)"}
    for league, run_dir in ((geo, runs["cal"]), ("Uncalibrated (each setting at its own strength)", runs["uncal"])):
        t = tables[league].set_index("method setting")
        overall, fam = _expected(run_dir / "results.csv")
        assert set(t.index) == set(overall.index)
        for label, value in overall.items():
            assert _value(t.loc[label, "error"]) == pytest.approx(value, abs=5.1e-4)  # md shows 3 decimals
            lo, hi = (float(x) for x in t.loc[label, "error"].split(" [")[1].rstrip("]").split(", "))
            assert lo <= _value(t.loc[label, "error"]) <= hi
            for f in ("noise", "smoothing", "quantization", "simplification"):
                assert _value(t.loc[label, f]) == pytest.approx(fam[(label, f)], abs=5.1e-4)
        # tracks: Cho 2007 is blind, the seed paper's method is not (its extraction needs the original);
        # the zero-bit average_normal is scored 1 - rho, the 16-bit settings by BER. Each setting is
        # alone in its track, so each ranks first there.
        an = "an" if "an" in t.index else "an-geo"
        cho = [i for i in t.index if i.startswith("cho")][0]
        assert t.loc[an, "track"] == ("non-blind, zero-bit (score 1 - rho)" if an == "an"
                                      else "non-blind, multi-bit (score BER)")
        assert t.loc[cho, "track"] == "blind, multi-bit (score BER)"
        assert set(t["rank"]) == {"1"}


def test_calibrated_league_is_at_the_target_distortion(runs):
    t = _md_tables((runs["out"] / "leaderboard.md").read_text())["Geometric: d_MRMS = 0.1 % of the diagonal"]
    d = pd.read_csv(runs["cal"] / "results.csv")
    d = d[d["status"] == "ok"].drop_duplicates(["method_label", "key"])
    for label, g in d.groupby("method_label"):
        want = 100 * g["embed_mrms"].mean()
        assert float(t.set_index("method setting").loc[label, "d_MRMS %"]) == pytest.approx(want, rel=2e-3)
        assert want == pytest.approx(100 * TARGET, rel=0.025)  # calibration tolerance 2 %


def test_uncalibrated_league_says_methods_are_not_at_equal_distortion(runs):
    md = (runs["out"] / "leaderboard.md").read_text()
    assert NOTE_UNCALIBRATED in md
    assert md.count(NOTE_UNCALIBRATED) == 1  # only the uncalibrated league carries it


def test_tex_is_booktabs_and_well_formed(runs, tmp_path):
    tex = (runs["out"] / "leaderboard.tex").read_text()
    tables = re.findall(r"\\begin\{tabular\}\{([lr]+)\}(.*?)\\end\{tabular\}", tex, re.S)
    assert len(tables) == 4  # 2 leagues x 2 tracks
    for spec, body in tables:
        assert body.count(r"\toprule") == body.count(r"\midrule") == body.count(r"\bottomrule") == 1
        rows = [l for l in body.splitlines() if l.endswith(r"\\")]
        assert len(rows) == 2  # header + the track's one setting
        assert re.search(r"\d\.\d{3} \[\d\.\d{3}, \d\.\d{3}\]", rows[1])  # the error with its interval
        assert all(len(re.split(r"(?<!\\)&", l)) == len(spec) for l in rows)
    assert tex.count("{") - tex.count(r"\{") == tex.count("}") - tex.count(r"\}")
    assert not re.search(r"(?<!\\)[%_#$]", tex.split("\n", 1)[1].replace("$-$", "").replace("$\\rho$", ""))  # escaped
    if shutil.which("pdflatex") is None:
        return  # compiled only where LaTeX is installed
    doc = tmp_path / "lb.tex"
    doc.write_text("\\documentclass{article}\\usepackage{booktabs}\\usepackage[margin=1cm,landscape]{geometry}"
                   "\\begin{document}\n" + tex + "\\end{document}\n")
    res = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", doc.name], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout[-2000:]


def test_html_is_self_contained(runs):
    page = (runs["out"] / "leaderboard.html").read_text()
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", page, re.I)
    srcs = re.findall(r'<img[^>]*\ssrc="([^"]*)"', page)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert all(base64.b64decode(s.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n" for s in srcs)
    assert "<script src" not in page and "<link" not in page


def test_renderings_reproduce_the_runs_embedding(runs):
    """Each setting is embedded again (the calibrated strength put back): its MSDM2 is the run's."""
    page = (runs["out"] / "leaderboard.html").read_text()
    found = re.findall(r"global MSDM2 re-embedded ([0-9.]+), run ([0-9.]+)", page)
    assert len(found) == 4  # 2 settings in each league
    for again, before in found:
        assert float(again) == pytest.approx(float(before), abs=2e-4)
    assert page.count('MSDM2 map" src="data:image/png') == 4


def test_without_manifest_the_page_says_why_there_is_no_rendering(runs, tmp_path):
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(runs["uncal"] / "results.csv", bare / "results.csv")
    write_leaderboard([bare], tmp_path / "out", formats=("html",))
    page = (tmp_path / "out" / "leaderboard.html").read_text()
    assert page.count("cannot embed this setting again: no manifest.json") == 2


@pytest.mark.slow
def test_one_method_run_still_gives_a_page_with_a_note(runs, tmp_path):
    one = tmp_path / "one"
    one.mkdir()
    d = pd.read_csv(runs["uncal"] / "results.csv", dtype=str, keep_default_na=False)
    d[d["method_label"] == "cho"].to_csv(one / "results.csv", index=False)
    shutil.copy(runs["uncal"] / "manifest.json", one / "manifest.json")
    assert main(["leaderboard", str(one), "--out", str(tmp_path / "out"), "--no-render"]) == 0
    md = (tmp_path / "out" / "leaderboard.md").read_text()
    assert len(re.findall(r"^## ", md, re.M)) == 1 and NOTE_ONE in md and NOTE_UNCALIBRATED in md
    assert NOTE_ONE in html.unescape((tmp_path / "out" / "leaderboard.html").read_text())


@pytest.mark.slow
def test_report_html_writes_the_page_for_one_run(runs, tmp_path):
    assert main(["report", str(runs["cal"]), "--out", str(tmp_path / "rep"), "--no-plots", "--html"]) == 0
    page = (tmp_path / "rep" / "leaderboard.html").read_text()
    assert "Geometric: d_MRMS = 0.1 % of the diagonal" in page and "Uncalibrated" not in page


@pytest.mark.parametrize("make", ["missing", "foreign", "empty"])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, make):
    target = tmp_path / "run"
    target.mkdir()
    if make == "foreign":
        (target / "results.csv").write_text("id,score\n1,0.5\n")
    elif make == "empty":
        (target / "results.csv").write_text("model,method_label,attack,level,rho,status\n")
    assert main(["leaderboard", str(target), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("meshmark: error: ") and str(target) in err
    assert not (tmp_path / "o").exists()


# -- headless Chromium -------------------------------------------------------------------------------
@needs_chromium
def test_console_check_catches_a_script_error(tmp_path):
    """The harness itself: a page that throws is seen as a console error."""
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><body><script>throw new Error('boom')</script></body></html>")
    res = chromium(bad.as_uri(), tmp_path / "profile", "--dump-dom")
    assert any("Uncaught Error: boom" in l for l in console(res.stderr))


@needs_chromium
@pytest.mark.parametrize("column,numeric", [("method setting", False), ("d_MRMS_pct", True)])
def test_chromium_renders_without_console_errors_and_the_table_sorts(runs, tmp_path, column, numeric):
    page = runs["out"] / "leaderboard.html"
    # the Wang baseline table of the first league: both settings (each ranking track holds one here;
    # tests/test_leaderboard_ranking.py sorts a ranking table by its intervals)
    res = chromium(page.as_uri() + "?selftest=" + quote(column) + "&table=base-0-0", tmp_path / "p", "--dump-dom")
    assert res.returncode == 0, res.stderr[-2000:]
    assert console(res.stderr) == []
    m = re.search(r'<pre id="selftest">(.*?)</pre>', res.stdout, re.S)
    got = json.loads(html.unescape(m.group(1)))
    before = got["before"]
    key = (lambda s: float(s)) if numeric else (lambda s: s)
    assert len(before) == 2 and got["table"] == "base-0-0"
    assert got["first"] == sorted(before, key=key) and got["first_dir"] == "asc"
    assert got["second"] == sorted(before, key=key, reverse=True) and got["second_dir"] == "desc"
    # the DOM itself was reordered: the dumped table's rows follow the last (descending) sort
    tbl = re.search(r'<table class="sortable" id="base-0-0">.*?</table>', res.stdout, re.S).group(0)
    heads = [html.unescape(h) for h in re.findall(r"<th[^>]*>(.*?)</th>", tbl)]
    rows = re.findall(r"<tr[^>]*>(.*?)</tr>", tbl.split("<tbody>", 1)[1], re.S)
    cells = [html.unescape(re.findall(r"<td[^>]*>(.*?)</td>", r)[heads.index(column)]) for r in rows]
    assert cells == got["second"]


@needs_chromium
def test_chromium_screenshot(runs, tmp_path):
    shot = tmp_path / "leaderboard.png"
    res = chromium((runs["out"] / "leaderboard.html").as_uri(), tmp_path / "p", "--window-size=1280,1600",
                    f"--screenshot={shot}", "--hide-scrollbars")
    assert res.returncode == 0 and console(res.stderr) == []
    import matplotlib.image

    img = matplotlib.image.imread(shot)
    assert img.shape[:2] == (1600, 1280) and img[..., :3].min() < 0.2  # drawn: dark text on the page
