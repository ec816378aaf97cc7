"""Issue 8, determinism and secrets.

Determinism: the same config run three times through the real CLI (``meshmark run``: twice with
``--jobs 1``, once with ``--jobs 2``) gives byte-identical CSVs once the timing columns are blanked.

Secrets: the stego-key and the payload appear neither in what ``meshmark run``/``embed``/``extract``
print (stdout and stderr) nor in the text of the plots and tables; the record written by
``meshmark embed`` is owner-only (0o600), also over an existing world-readable record.
"""
from __future__ import annotations

import csv
import io
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from bench.cli import main
from bench.sweep.results import TIMING_COLUMNS
from watermark.base import payload_from_key

MESHMARK = Path(sys.executable).with_name("meshmark")
KEY = 918273645  # a key that no number in the output would spell by chance
N_BITS = 32

CONFIG = f"""\
name: determinism
seed: 7
trials: 2
models: [pymeshlab:cow]
methods:
  - name: average_normal
    params: {{alpha: 0.05, capacity: 0.05}}
  - name: cho2007_mean
    params: {{n_bits: {N_BITS}}}
keys: [{KEY}]
attacks:
  - name: none
  - name: noise_uniform
    levels: {{amplitude: [0.002]}}
  - name: rotate
    levels: {{degrees: [20.0], axis: random}}
  - name: reorder
  - name: quantize
    levels: {{bits: [8]}}
metrics: [mrms, hausdorff]
attack_metrics: []  # the embedding metrics are in every row; per-cell MRMS would triple the time
plots: false
"""


def _secrets() -> list[str]:
    bits = payload_from_key(KEY, N_BITS).tolist()
    return [str(KEY), "".join(map(str, bits)), json.dumps(bits), ",".join(map(str, bits)),
            " ".join(map(str, bits))]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Three runs of CONFIG: (out folder, completed process) for jobs 1, jobs 1 again, jobs 2.

    The second and third run at the same time (the machine has two cores)."""
    d = tmp_path_factory.mktemp("det")
    cfg = d / "det.yaml"
    cfg.write_text(CONFIG)

    def start(name, jobs, quiet):
        argv = [str(MESHMARK), "run", str(cfg), "--out", str(d / name), "--jobs", str(jobs)]
        return subprocess.Popen(argv + (["--quiet"] if quiet else []), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)

    first = start("jobs1_a", 1, quiet=False)  # with the summary table on stdout
    out_a = first.communicate(timeout=300)
    procs = [start("jobs1_b", 1, quiet=True), start("jobs2", 2, quiet=False)]
    outs = [p.communicate(timeout=300) for p in procs]
    result = {}
    for name, proc, (so, se) in zip(("jobs1_a", "jobs1_b", "jobs2"), [first] + procs, [out_a] + outs):
        assert proc.returncode == 0, se
        result[name] = (d / name, so, se)
    return result


def _csv_without_timing(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    timing = [header.index(c) for c in TIMING_COLUMNS]
    body = [[("" if i in timing else v) for i, v in enumerate(r)] for r in rows[1:]]
    return header, body


def _csv_text_without_timing(path: Path) -> str:
    header, body = _csv_without_timing(path)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(body)
    return buf.getvalue()


@pytest.mark.slow
def test_same_config_same_csv_across_runs_and_jobs(runs):
    texts = {name: _csv_text_without_timing(out / "results.csv") for name, (out, _, _) in runs.items()}
    assert texts["jobs1_a"] == texts["jobs1_b"]  # across runs
    assert texts["jobs1_a"] == texts["jobs2"]  # across --jobs 1 and --jobs 2
    header, body = _csv_without_timing(runs["jobs1_a"][0] / "results.csv")
    assert len(body) == 2 * 8  # 2 methods x (none + 2 noise + 2 rotate + 2 reorder + quantize)
    status = header.index("status")
    assert {r[status] for r in body} == {"ok"}
    # the timing columns are the only ones that differ, and they are filled in
    raw = [list(csv.reader(open(out / "results.csv", newline=""))) for out, _, _ in runs.values()]
    t = header.index("t_extract_s")
    assert all(r[t] for r in raw[0][1:])
    m = raw[0][0].index("t_metrics_s")  # issue 27: every row says what its attack metrics cost
    assert all(float(r[m]) >= 0 for r in raw[0][1:])


def test_random_cells_differ_between_trials(runs):
    """Determinism is not constancy: the two trials of a random attack draw different seeds."""
    header, body = _csv_without_timing(runs["jobs1_a"][0] / "results.csv")
    col = {c: header.index(c) for c in ("method", "attack", "trial", "attack_seed")}
    seeds = {(r[col["method"]], r[col["attack"]], r[col["trial"]]): r[col["attack_seed"]] for r in body}
    assert seeds[("average_normal", "noise_uniform", "0")] != seeds[("average_normal", "noise_uniform", "1")]
    # common random numbers: both methods see the same attacked realisation
    assert seeds[("average_normal", "rotate", "1")] == seeds[("cho2007_mean", "rotate", "1")]


# -- secrets -------------------------------------------------------------------------------------
def _assert_no_secret(text: str, where: str):
    for s in _secrets():
        assert s not in text, f"{where} shows the key or payload ({s[:20]}...)"


def test_run_logs_do_not_show_key_or_payload(runs):
    for name, (_, so, se) in runs.items():
        _assert_no_secret(so, f"{name} stdout")
        _assert_no_secret(se, f"{name} stderr")
    assert "average over geometry attacks" in runs["jobs1_a"][1]  # the summary table was printed


@pytest.mark.slow
def test_plots_and_tables_do_not_show_key_or_payload(runs, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.text import Text

    from bench.cli import _tables_and_plots

    texts = []
    real_close = plt.close

    def close(fig=None):
        if fig is not None and hasattr(fig, "findobj"):
            texts.extend(t.get_text() for t in fig.findobj(Text))
        return real_close(fig)

    monkeypatch.setattr(plt, "close", close)
    written = _tables_and_plots(runs["jobs1_a"][0] / "results.csv", tmp_path, plots=True)
    assert any(p.suffix == ".png" for p in written) and texts
    _assert_no_secret("\n".join(texts), "plot text")
    for p in written:
        if p.suffix in (".md", ".csv"):
            _assert_no_secret(p.read_text(), p.name)


@pytest.mark.slow
def test_embed_and_extract_do_not_print_key_or_payload(tmp_path):
    out = tmp_path / "wm.ply"
    embed = subprocess.run([str(MESHMARK), "embed", "pymeshlab:cow", "--method", "cho2007_mean", "--key", str(KEY),
                            "--param", f"n_bits={N_BITS}", "--out", str(out)],
                           capture_output=True, text=True, timeout=120)
    assert embed.returncode == 0, embed.stderr
    record = out.with_suffix(".json")
    assert json.loads(record.read_text())["key"] == KEY  # the record holds it, the logs do not
    extract = subprocess.run([str(MESHMARK), "extract", str(out), "--record", str(record)],
                             capture_output=True, text=True, timeout=120)
    assert extract.returncode == 0, extract.stderr
    assert json.loads(extract.stdout)["rho"] == 1.0
    for proc, name in ((embed, "embed"), (extract, "extract")):
        _assert_no_secret(proc.stdout + proc.stderr, name)
    assert stat.S_IMODE(record.stat().st_mode) == 0o600


def test_record_is_owner_only_whatever_the_umask(tmp_path, capsys):
    from watermark.mesh import Mesh, save_mesh

    sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
    try:
        import make_bad
    finally:
        sys.path.pop(0)
    mesh = save_mesh(Mesh(*make_bad.uv_sphere(16, 24), "sphere"), tmp_path / "sphere.off")
    old_record = tmp_path / "old.json"
    old_record.write_text("{}")
    old_record.chmod(0o644)
    old_umask = os.umask(0)
    try:
        for rec in (tmp_path / "new.json", old_record):
            assert main(["embed", str(mesh), "--method", "average_normal", "--key", str(KEY),
                         "--out", str(tmp_path / "wm.off"), "--record", str(rec)]) == 0
            assert stat.S_IMODE(rec.stat().st_mode) == 0o600, rec
    finally:
        os.umask(old_umask)
    _assert_no_secret(capsys.readouterr().out, "embed stdout")
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]
