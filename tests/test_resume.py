"""Issue 7, resume: the cell store under OUT/cells (bench.sweep.store) and ``meshmark run`` on an existing folder.

Every finished cell is durable as soon as it finishes; a resumed run skips the stored cells (a
fully stored group is not even embedded), reruns exactly the cells whose inputs changed, retries
error cells, and writes the same CSV (timing columns aside) as an uninterrupted run, also after
the run was killed with SIGKILL mid-sweep (held there by the test-only gate, tests/gate.py).
"""
from __future__ import annotations

import csv
import json
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from bench.sweep import executors
from bench.sweep import store as store_mod
from bench.cli import main
from bench.sweep.config import load_config
from bench.sweep.results import rows_to_csv
from bench.sweep.results import COLUMNS, TIMING_COLUMNS
from bench.sweep.runner import make_plan
from bench.sweep.driver import execute
from gate import wait_for

MESHMARK = Path(sys.executable).with_name("meshmark")

CONFIG = """\
name: resume
seed: 3
trials: 2
models: [pymeshlab:cow]
methods:
  - name: average_normal
    params: {alpha: 0.05, capacity: 0.05}
  - name: cho2007_mean
    params: {n_bits: 32}
keys: 1
attacks:
  - name: none
  - name: noise_uniform
    levels: {amplitude: [0.002, 0.004]}
metrics: []
attack_metrics: []  # the distortion metrics cost most of the time; the kill test turns one on
null_runs: {unwatermarked: true, wrong_keys: 1}
plots: false
"""
N_CELLS = 2 * (1 + 2 * 2)  # 2 method settings x (none + 2 levels x 2 trials)


def _cfg(tmp_path: Path, text: str = CONFIG, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _csv(rows) -> str:
    return rows_to_csv(rows, [c for c in COLUMNS if c not in TIMING_COLUMNS])


def _file_csv(path: Path) -> str:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return _csv(rows)


class _Spy:
    """Records the cells every group task runs (jobs=1: the tasks run in this process)."""

    def __init__(self, monkeypatch):
        self.calls = []
        real = executors.run_group_task

        def spy(group, cells, *args, **kw):
            self.calls.append((group.method_label, group.method_params, [(c.attack, json.dumps(c.level), c.trial)
                                                                         for c in cells]))
            return real(group, cells, *args, **kw)

        monkeypatch.setattr(executors, "run_group_task", spy)

    def cells(self):
        return [(label, c) for label, _, cells in self.calls for c in cells]

    def reset(self):
        self.calls.clear()


def _execute(path: Path, out: Path, **kw):
    cfg, _ = load_config(path)
    plan = make_plan(cfg, path)
    rows = execute(plan, cfg, kw.pop("jobs", 1), progress=False, out=out, **kw)
    return plan, rows


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of CONFIG without a store: (plan, CSV text without timing)."""
    d = tmp_path_factory.mktemp("ref")
    cfg, _ = load_config(_cfg(d))
    plan = make_plan(cfg, d / "c.yaml")
    return plan, _csv(execute(plan, cfg, 1, progress=False))


def test_every_cell_is_stored_and_a_finished_run_is_skipped(tmp_path, monkeypatch, reference):
    spy = _Spy(monkeypatch)
    out = tmp_path / "out"
    plan, rows = _execute(_cfg(tmp_path), out)
    assert _csv(rows) == reference[1]
    files = sorted((out / "cells").rglob("*.json"))
    assert len(files) == N_CELLS == plan.n_cells
    doc = json.loads(files[0].read_text())
    assert doc["ok"] and len(doc["rows"]) == 3 and doc["columns"] == COLUMNS  # h1, h0 unwatermarked, 1 wrong key
    assert len(spy.cells()) == N_CELLS
    spy.reset()
    embeds = []
    from watermark.base import get_method

    for name in ("average_normal", "cho2007_mean"):
        m = get_method(name)
        monkeypatch.setattr(type(m), "embed", lambda *a, **k: embeds.append(1) or (_ for _ in ()).throw(AssertionError))
    _, again = _execute(_cfg(tmp_path), out)
    assert spy.calls == [] and embeds == []  # every group stored: no task, no embedding
    assert _csv(again) == reference[1]
    stats = dict(execute.last_stats)
    assert isinstance(stats.pop("execution"), dict)  # what ran (issue 24), for the manifest
    assert stats == {"reused_cells": N_CELLS, "run_cells": 0, "embeddings": 0}


def test_changed_attack_level_reruns_only_that_level(tmp_path, monkeypatch, reference):
    out = tmp_path / "out"
    _execute(_cfg(tmp_path), out)
    spy = _Spy(monkeypatch)
    _, rows = _execute(_cfg(tmp_path, CONFIG.replace("0.004]", "0.005]"), "c2.yaml"), out)
    ran = spy.cells()
    assert len(ran) == 2 * 2  # both method settings, both trials, of the changed level only
    assert {c[0] for _, c in ran} == {"noise_uniform"} and {json.loads(c[1])["amplitude"] for _, c in ran} == {0.005}
    assert len(spy.calls) == 2  # one (re-)embedding per method setting
    fresh_out = tmp_path / "fresh"
    _, fresh = _execute(_cfg(tmp_path, CONFIG.replace("0.004]", "0.005]"), "c2.yaml"), fresh_out)
    assert _csv(rows) == _csv(fresh)


def test_changed_method_param_reruns_only_that_setting(tmp_path, monkeypatch):
    out = tmp_path / "out"
    _execute(_cfg(tmp_path), out)
    spy = _Spy(monkeypatch)
    _execute(_cfg(tmp_path, CONFIG.replace("n_bits: 32", "n_bits: 48"), "c2.yaml"), out)
    assert [(label, p["n_bits"]) for label, p, _ in spy.calls] == [("cho2007_mean", 48)]
    assert len(spy.cells()) == N_CELLS // 2
    spy.reset()  # other dependencies of the key: the null runs and the metrics, for every cell
    _execute(_cfg(tmp_path, CONFIG.replace("wrong_keys: 1", "wrong_keys: 2"), "c3.yaml"), out)
    assert len(spy.cells()) == N_CELLS
    spy.reset()
    _execute(_cfg(tmp_path, CONFIG.replace("metrics: []\n", "metrics: [mrms]\n", 1), "c4.yaml"), out)
    assert len(spy.cells()) == N_CELLS


def test_a_cell_stored_before_a_later_timing_column_is_reused(tmp_path, monkeypatch, reference):
    """Issue 27: a timing column added to the CSV (``results.LATER_COLUMNS``) does not make every stored
    cell stale: a cell file written without it (its key and rows as an older meshmark wrote them) is
    reused, and its rows read that column as empty."""
    from bench.sweep.results import LATER_COLUMNS
    from bench.sweep.store import _rows_sha256

    out = tmp_path / "out"
    _execute(_cfg(tmp_path), out)
    files = sorted((out / "cells").glob("*/*.json"))
    assert len(files) == N_CELLS
    for f in files:  # rewrite each cell as it was stored before the later columns
        doc = json.loads(f.read_text())
        keep = [i for i, c in enumerate(doc["columns"]) if c not in LATER_COLUMNS]
        assert len(keep) == len(doc["columns"]) - len(LATER_COLUMNS)
        doc["columns"] = [doc["columns"][i] for i in keep]
        doc["rows"] = [[r[i] for i in keep] for r in doc["rows"]]
        doc["sha256"] = _rows_sha256(doc["rows"])
        f.write_text(json.dumps(doc))
    spy = _Spy(monkeypatch)
    _, rows = _execute(_cfg(tmp_path), out)
    assert spy.calls == []  # nothing ran again
    assert _csv(rows) == reference[1]
    assert {r["t_metrics_s"] for r in rows} == {""}


def test_package_version_is_part_of_the_key(tmp_path, monkeypatch):
    out = tmp_path / "out"
    _execute(_cfg(tmp_path), out)
    spy = _Spy(monkeypatch)
    monkeypatch.setattr(store_mod, "package_version", lambda: "99.0")
    _execute(_cfg(tmp_path), out)
    assert len(spy.cells()) == N_CELLS


def test_partially_stored_group_reembeds_and_runs_only_missing_cells(tmp_path, monkeypatch, reference):
    out = tmp_path / "out"
    _execute(_cfg(tmp_path), out)
    files = sorted((out / "cells").rglob("*.json"))
    for f in files[:3]:
        f.unlink()
    spy = _Spy(monkeypatch)
    _, rows = _execute(_cfg(tmp_path), out)
    assert len(spy.cells()) == 3
    assert _csv(rows) == reference[1]
    assert sorted((out / "cells").rglob("*.json")) == files
    spy.reset()
    _, rows = _execute(_cfg(tmp_path), out, fresh=True)  # --fresh: every cell again
    assert len(spy.cells()) == N_CELLS and _csv(rows) == reference[1]


def test_damaged_cell_file_counts_as_missing(tmp_path, monkeypatch, reference):
    out = tmp_path / "out"
    _execute(_cfg(tmp_path), out)
    victim = sorted((out / "cells").rglob("*.json"))[4]
    victim.write_text('{"key": "tru')
    spy = _Spy(monkeypatch)
    _, rows = _execute(_cfg(tmp_path), out)
    assert len(spy.cells()) == 1 and _csv(rows) == reference[1]
    assert json.loads(victim.read_text())["ok"]


def test_error_cells_are_stored_but_retried(tmp_path, monkeypatch):
    # a capacity larger than the cow: the average_normal embedding fails, its cells are error rows
    text = CONFIG.replace("{alpha: 0.05, capacity: 0.05}", "{alpha: 0.05, capacity: 100000}")
    out = tmp_path / "out"
    _, rows = _execute(_cfg(tmp_path, text), out)
    assert sum(r["status"] == "error" for r in rows) == 3 * N_CELLS // 2
    docs = [json.loads(f.read_text()) for f in (out / "cells").rglob("*.json")]
    assert len(docs) == N_CELLS and sum(not d["ok"] for d in docs) == N_CELLS // 2
    spy = _Spy(monkeypatch)
    _, again = _execute(_cfg(tmp_path, text), out)
    assert [label for label, _, _ in spy.calls] == ["average_normal"]  # only the failed group runs again
    assert len(spy.cells()) == N_CELLS // 2 and _csv(again) == _csv(rows)


@pytest.mark.slow
def test_cli_resume_and_fresh(tmp_path, capsys, reference):
    cfg, out = _cfg(tmp_path), tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet", "--jobs", "2"]) == 0
    first = _file_csv(out / "results.csv")
    assert first == reference[1]
    capsys.readouterr()
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"{N_CELLS} cell(s) already in" in err and "ran 0 cell(s)" in err
    assert _file_csv(out / "results.csv") == first
    assert main(["run", str(cfg), "--out", str(out), "--quiet", "--fresh"]) == 0
    assert "already in" not in capsys.readouterr().err
    assert _file_csv(out / "results.csv") == first


def test_save_meshes(tmp_path, monkeypatch):
    from watermark.mesh import load_mesh

    text = CONFIG + "save_meshes: true\n"
    out = tmp_path / "out"
    _, rows = _execute(_cfg(tmp_path, text), out, jobs=2)
    groups = sorted(p for p in (out / "meshes").iterdir())
    assert len(groups) == 2
    for g in groups:
        assert load_mesh(g / "watermarked.ply").n_vertices == rows[0]["n_vertices"]
        assert stat.S_IMODE((g / "record.json").stat().st_mode) == 0o600
        assert "key" in json.loads((g / "record.json").read_text())
        attacked = sorted(g.glob("noise_uniform-*.ply")) + sorted(g.glob("none-*.ply"))
        assert len(attacked) == N_CELLS // 2
    spy = _Spy(monkeypatch)
    _execute(_cfg(tmp_path, text), out)
    assert spy.calls == []
    victim = sorted(groups[0].glob("noise_uniform-*.ply"))[0]
    victim.unlink()  # a stored cell whose mesh is gone runs again
    _execute(_cfg(tmp_path, text), out)
    assert len(spy.cells()) == 1 and victim.is_file()


# -- SIGKILL mid-sweep, restart ---------------------------------------------------------------------
GATE_PLUGIN = Path(__file__).resolve().parent / "gate.py"  # registers test_gate in the meshmark subprocesses
#: the 4th gate cell (tests/gate.py) holds its worker: the kill always lands mid-sweep
KILL_CONFIG = (CONFIG.replace("name: resume\n", f"name: resume\nplugins: [{str(GATE_PLUGIN)!r}]\n")
               .replace("  - name: noise_uniform\n", "  - name: test_gate\n    levels: {pass_first: 3, delay: DELAY}\n  - name: noise_uniform\n")
               .replace("[0.002, 0.004]", "[0.001, 0.002, 0.003, 0.004, 0.005, 0.006]")
               .replace("unwatermarked: true", "unwatermarked: false"))
#: instant cells (no metric, no delay) and slow ones (a metric on every cell, the gate's cells 0.5 s)
KILL_COSTS = {"instant": ("0.0", "attack_metrics: []"), "slow": ("0.5", "attack_metrics: [mrms]")}
KILL_CELLS = 2 * (1 + 2 + 6 * 2)  # 2 settings x (none + the gate's 2 trials + 6 levels x 2 trials)


def _stored(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in (out / "cells").rglob("*.json")} if (out / "cells").is_dir() else {}


@pytest.mark.slow
@pytest.mark.skipif(not MESHMARK.exists(), reason="the meshmark console script is not installed")
@pytest.mark.parametrize("cost", sorted(KILL_COSTS))
def test_sigkill_and_restart_loses_and_duplicates_nothing(tmp_path, monkeypatch, cost):
    delay, metrics = KILL_COSTS[cost]
    cfg = _cfg(tmp_path, KILL_CONFIG.replace("DELAY", delay).replace("attack_metrics: []", metrics))
    gate = tmp_path / "gate"
    gate.mkdir()
    monkeypatch.setenv("MESHMARK_TEST_GATE", str(gate))
    out = tmp_path / "killed"
    argv = [str(MESHMARK), "run", str(cfg), "--out", str(out), "--jobs", "2", "--quiet"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        wait_for(lambda: any(gate.glob("held-*")) and len(_stored(out)) >= 3,
                 "a cell held at the gate with 3 cells stored", proc=proc)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the run and its worker processes, mid-sweep
        proc.wait(timeout=60)
    before = _stored(out)
    assert 3 <= len(before) < KILL_CELLS
    assert not (out / "results.csv").exists()
    (gate / "open").touch()
    resumed = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(before)} cell(s) already in" in resumed.stderr  # none lost
    assert f"ran {KILL_CELLS - len(before)} cell(s)" in resumed.stderr  # none run twice
    after = _stored(out)
    assert len(after) == KILL_CELLS and all(after[k] == v for k, v in before.items())
    clean = tmp_path / "clean"  # the same sweep, never interrupted (the gate is open)
    done = subprocess.run([str(MESHMARK), "run", str(cfg), "--out", str(clean), "--jobs", "2", "--quiet"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert _file_csv(out / "results.csv") == _file_csv(clean / "results.csv")
