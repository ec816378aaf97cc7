"""Issue 7, execution at scale: groups split into chunks when there are fewer groups than workers,
native threads capped per worker, reference samples and AABB tree cached, meshes sent to workers
without their caches, and a resumed run that ran nothing leaving its CSV and report untouched.

The split and the thread cap must not change a single number: every CSV here is compared with
the plain in-process run (``--jobs 1``), timing columns aside.
"""
from __future__ import annotations

import csv
import json
import multiprocessing
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from attacks import apply_attack
from attacks.registry import ATTACKS, attack
from bench.sweep import executors
from bench.cli import main
from bench.sweep.config import load_config
from bench.metrics.distance import surface_distance
from bench.sweep.results import rows_to_csv
from bench.sweep.results import COLUMNS, TIMING_COLUMNS
from bench.sweep.runner import make_plan
from bench.sweep.driver import execute
from watermark.mesh import Mesh, load_mesh
from watermark.params import Param

needs_fork = pytest.mark.skipif(multiprocessing.get_start_method() != "fork",
                                reason="the test-only attack reaches the workers by fork")

CONFIG = """\
name: scaling
seed: 3
models: [pymeshlab:cow]
methods:
  - name: average_normal
    params: {{alpha: 0.05, capacity: 0.05}}
keys: {keys}
attacks:
  - name: none
  - name: noise_uniform
    levels: {{amplitude: [0.001, 0.002, 0.004]}}
  - name: rotate
    levels: {{degrees: [3.0], axis: random}}
  - name: quantize
    levels: {{bits: [10, 8]}}
metrics: [mrms]
attack_metrics: [mrms]
null_runs: {{unwatermarked: true, wrong_keys: 2}}
plots: false
"""
N_CELLS = 7  # cells per group: none + 3 noise + rotate + 2 quantize


def _write(tmp_path: Path, keys: int = 1, extra: str = "") -> Path:
    p = tmp_path / "scaling.yaml"
    p.write_text(CONFIG.format(keys=keys) + extra)
    return p


def _csv(rows) -> str:
    return rows_to_csv(rows, [c for c in COLUMNS if c not in TIMING_COLUMNS])


def _run(path: Path, jobs: int, **kw):
    cfg, _ = load_config(path)
    plan = make_plan(cfg, path)
    return plan, execute(plan, cfg, jobs, progress=False, **kw)


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    """The one-group sweep run in this process: (plan, CSV without timing columns)."""
    path = _write(tmp_path_factory.mktemp("ref"))
    plan, rows = _run(path, 1)
    return plan, _csv(rows)


# -- how the work is cut ---------------------------------------------------------------------

def _sizes(chunks):
    return [len(c) for c in chunks]


def test_guided_chunks_halve_the_remaining_work_per_worker():
    # hand-computed: ceil(remaining / (2 * workers)) cells, until none remain
    assert _sizes(executors.guided_chunks(23, 1)) == [12, 6, 3, 1, 1]
    assert _sizes(executors.guided_chunks(7, 2)) == [2, 2, 1, 1, 1]
    assert executors.guided_chunks(1, 4) == [[0]]
    for n, w in ((1, 1), (10, 4), (23, 8), (100, 1.5)):
        chunks = executors.guided_chunks(n, w)
        assert [i for c in chunks for i in c] == list(range(n))  # consecutive, every index once
        assert _sizes(chunks) == sorted(_sizes(chunks), reverse=True) and _sizes(chunks)[-1] == 1


def test_plan_chunks():
    assert executors.plan_chunks([23, 23], 1) == [None, None]  # one worker: every task whole
    # 8 tasks on 2 workers: the first 4 whole, the last 4 (2 per worker) split as by one worker each
    plan = executors.plan_chunks([5] * 8, 2)
    assert plan[:4] == [None] * 4 and [_sizes(c) for c in plan[4:]] == [[3, 1, 1]] * 4
    # a one-cell task is never split; one task on 2 workers is split as shared by both
    plan = executors.plan_chunks([23, 1], 2)
    assert plan[1] is None and _sizes(plan[0]) == [6, 5, 3, 3, 2, 1, 1, 1, 1]


def test_threads_per_worker_shares_the_cores():
    cores = executors.cpu_cores()
    assert executors.threads_per_worker(1) == cores
    assert executors.threads_per_worker(cores) == 1
    assert executors.threads_per_worker(4 * cores) == 1  # never 0
    assert executors.threads_per_worker(2, threads=3) == 3


# -- the split changes no number -------------------------------------------------------------

def test_one_group_on_two_workers_gives_the_in_process_csv(tmp_path, in_process):
    plan, ref = in_process
    assert len(plan.groups) == 1 and len(executors.plan_chunks([N_CELLS], 2)[0]) == 5  # really split
    _, rows = _run(_write(tmp_path), 2)
    assert _csv(rows) == ref
    assert [r["hypothesis"] for r in rows[:4]] == ["h1", "h0_unwatermarked", "h0_wrong_key", "h0_wrong_key"]


def test_split_run_stores_every_cell_and_a_rerun_runs_none(tmp_path, in_process):
    out = tmp_path / "out"
    path = _write(tmp_path)
    _, rows = _run(path, 2, out=out)
    assert _csv(rows) == in_process[1]
    assert len(list((out / "cells").glob("*/*.json"))) == N_CELLS  # written by the chunk workers
    _, again = _run(path, 2, out=out)
    assert execute.last_stats["run_cells"] == 0 and execute.last_stats["reused_cells"] == N_CELLS
    assert _csv(again) == in_process[1]


def test_split_run_saves_the_meshes_once_per_group(tmp_path):
    out = tmp_path / "out"
    _run(_write(tmp_path, extra="save_meshes: true\n"), 2, out=out)
    groups = list((out / "meshes").iterdir())
    assert len(groups) == 1
    names = sorted(p.name for p in groups[0].iterdir())
    assert "watermarked.ply" in names and "record.json" in names
    assert len([n for n in names if n.endswith(".ply")]) == 1 + N_CELLS
    stored = [json.loads(p.read_text()) for p in (out / "cells").glob("*/*.json")]
    assert all(len(doc["meshes"]) == 2 and (out / doc["meshes"][0]).is_file() for doc in stored)


@pytest.mark.slow
def test_three_groups_on_two_workers_in_plan_order(tmp_path):
    path = _write(tmp_path, keys=3)
    _, ref = _run(path, 1)
    _, rows = _run(path, 2)
    assert _csv(rows) == _csv(ref)
    assert [r["key"] for r in rows if r["hypothesis"] == "h1"] == [r["key"] for r in ref if r["hypothesis"] == "h1"]


def test_failed_embedding_in_a_split_task_gives_error_rows(tmp_path):
    path = _write(tmp_path)
    path.write_text(path.read_text().replace("capacity: 0.05", "capacity: 0.9"))  # unreachable
    _, ref = _run(path, 1)
    _, rows = _run(path, 2)
    assert len(rows) == N_CELLS * 4 and all(r["status"] == "error" for r in rows)
    assert rows[0]["error"].startswith("embed: ")
    assert _csv(rows) == _csv(ref)


# -- native threads per worker ---------------------------------------------------------------

def _report_threads(mesh: Mesh, rng) -> Mesh:
    raise RuntimeError(f"IGL_NUM_THREADS={os.environ.get('IGL_NUM_THREADS')}")


@pytest.fixture()
def thread_probe():
    attack("test_threads", params=(), family="fault")(_report_threads)
    yield
    ATTACKS.pop("test_threads", None)


@needs_fork
@pytest.mark.parametrize("threads, expected", [(None, max(1, executors.cpu_cores() // 2)), (3, 3)])
def test_workers_get_their_share_of_threads(tmp_path, thread_probe, threads, expected):
    path = tmp_path / "t.yaml"
    path.write_text("name: t\nmodels: [pymeshlab:cow]\nmethods: [{name: cho2007_mean, params: {n_bits: 8}}]\n"
                    "keys: 2\nattacks: [{name: test_threads}, {name: none}]\nmetrics: []\nattack_metrics: []\n"
                    "plots: false\n")
    _, rows = _run(path, 2, threads=threads)
    errors = {r["error"] for r in rows if r["attack"] == "test_threads"}
    assert errors == {f"attack: RuntimeError: IGL_NUM_THREADS={expected}"}
    assert os.environ.get("IGL_NUM_THREADS") != "3" or threads != 3  # the parent is left alone


def test_limit_threads_sets_every_variable(monkeypatch):
    for name in executors.THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    executors.limit_threads(None)
    assert not any(name in os.environ for name in executors.THREAD_VARIABLES)
    executors.limit_threads(2)
    assert all(os.environ[name] == "2" for name in executors.THREAD_VARIABLES)


def test_threads_and_jobs_in_the_config(tmp_path):
    cfg, _ = load_config(_write(tmp_path, extra="threads: 2\n"))
    assert cfg.threads == 2 and cfg.jobs is None and cfg.workers == executors.cpu_cores()
    for bad in ("threads: 0\n", "jobs: 0\n", "threads: two\n"):
        with pytest.raises(Exception) as err:
            load_config(_write(tmp_path, extra=bad))
        assert bad.split(":")[0] in str(err.value)


def test_cli_rejects_a_zero_job_count(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", str(_write(tmp_path)), "--jobs", "0"])
    assert exc.value.code == 2
    assert "--jobs: must be in [1, 256], got 0" in capsys.readouterr().err


# -- what crosses to a worker, and what the metric keeps -------------------------------------

def test_mesh_pickles_without_its_caches():
    mesh = load_mesh("pymeshlab:cow")
    _ = mesh.face_areas, mesh.edges_unique, mesh.vertex_adjacency
    copy = pickle.loads(pickle.dumps(mesh))
    assert np.array_equal(copy.vertices, mesh.vertices) and np.array_equal(copy.faces, mesh.faces)
    assert copy.name == mesh.name and not copy.vertices.flags.writeable
    assert not {"face_areas", "edges_unique", "vertex_adjacency"} & set(vars(copy))
    assert len(pickle.dumps(mesh)) < mesh.vertices.nbytes + mesh.faces.nbytes + 2000


def test_cached_reference_gives_the_same_distances_bit_for_bit():
    """The reference's samples and AABB tree are cached; a fresh copy (nothing cached) must give
    the same floats, also for a mesh of another face count (another sample budget)."""
    ref = load_mesh("pymeshlab:cow")
    others = [apply_attack("noise_uniform", ref, 1, amplitude=0.002),
              apply_attack("subdivide_midpoint", ref, 0),
              apply_attack("noise_uniform", ref, 2, amplitude=0.004)]
    for other in others:
        cached = surface_distance(ref, other)
        fresh = surface_distance(Mesh(ref.vertices.copy(), ref.faces.copy(), ref.name), other)
        assert cached == fresh
    assert cached["mrms"] > 0


# -- a resumed run that ran nothing ----------------------------------------------------------

@pytest.mark.slow
def test_resumed_run_keeps_csv_and_report_and_remakes_a_missing_file(tmp_path, capsys):
    path = _write(tmp_path)
    path.write_text(path.read_text().replace("plots: false", "plots: true"))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    files = manifest["report"]["files"]
    assert "report.md" in files and any(f.startswith("plots/") for f in files)
    stamps = {f: (out / f).stat().st_mtime_ns for f in files + ["results.csv"]}
    capsys.readouterr()

    assert main(["run", str(path), "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    assert "unchanged, and so is its report" in capsys.readouterr().err
    assert {f: (out / f).stat().st_mtime_ns for f in stamps} == stamps
    again = json.loads((out / "manifest.json").read_text())
    assert again["report"] == manifest["report"] and again["summary"]["reused_cells"] == N_CELLS

    plot = next(f for f in files if f.startswith("plots/"))
    (out / plot).unlink()
    assert main(["run", str(path), "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    assert (out / plot).is_file() and "wrote " in capsys.readouterr().err

    (out / "results.csv").write_text("damaged\n")  # a CSV that is not the one reported: rewritten
    assert main(["run", str(path), "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    with open(out / "results.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == N_CELLS * 4


def test_progress_counts_every_row_once_with_chunks(tmp_path, monkeypatch):
    """The progress bar moves as chunks come back and ends at the plan's row count exactly."""
    import tqdm

    updates = []
    real = tqdm.tqdm

    class Bar(real):
        def update(self, n=1):
            updates.append(n)
            return super().update(n)

    monkeypatch.setattr(tqdm, "tqdm", Bar)
    plan, rows = _run(_write(tmp_path), 2)
    assert sum(updates) == plan.n_rows == len(rows) == N_CELLS * 4
    assert len([n for n in updates if n]) == 5  # one update per chunk (2, 2, 1, 1, 1 cells)
