"""Issue 7, distributed execution: Dask distributed as the engine (bench.sweep.executors.run_dask).

A ``distributed.LocalCluster`` on loopback (two single-threaded worker processes) runs one task
per group; the CSV is the same (timing columns aside) as the local pool's, resumed runs reuse the
cell store the workers wrote, and ``executor: dask`` without a scheduler starts its own cluster.
"""
from __future__ import annotations

import csv
import json
import stat
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from bench.cli import main  # noqa: E402
from bench.sweep.results import rows_to_csv  # noqa: E402
from bench.sweep.results import COLUMNS, TIMING_COLUMNS  # noqa: E402

CONFIG = """\
name: dask
seed: 11
trials: 2
models: [pymeshlab:cow, {small}]
methods:
  - name: average_normal
    params: {{alpha: 0.05, capacity: 0.05}}
  - name: cho2007_mean
    params: {{n_bits: 16}}
keys: 1
attacks:
  - name: none
  - name: noise_uniform
    levels: {{amplitude: [0.002]}}
  - name: rotate
    levels: {{degrees: [10.0], axis: random}}
metrics: [mrms]
attack_metrics: [mrms]
null_runs: {{unwatermarked: true, wrong_keys: 1}}
plots: false
"""
SMALL = Path(__file__).resolve().parent / "data" / "bad" / "awkward_boundary.obj"
N_CELLS = 2 * 2 * (1 + 2 + 2)  # 2 models x 2 method settings x (none + 2 noise + 2 rotate trials)


@pytest.fixture(scope="module")
def cluster():
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                 dashboard_address=None)
    yield c
    c.close()


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    d = tmp_path_factory.mktemp("dask")
    p = d / "dask.yaml"
    p.write_text(CONFIG.format(small=SMALL))
    return p


@pytest.fixture(scope="module")
def local_csv(config, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "out"
    assert main(["run", str(config), "--out", str(out), "--jobs", "2", "--quiet"]) == 0
    return _csv(out / "results.csv")


def _csv(path: Path) -> str:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rows_to_csv(rows, [c for c in COLUMNS if c not in TIMING_COLUMNS])


@pytest.mark.slow
def test_dask_scheduler_gives_the_local_csv(cluster, config, local_csv, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--quiet", "--scheduler", cluster.scheduler_address]) == 0
    assert _csv(out / "results.csv") == local_csv
    # the manifest says what ran (issue 24): this scheduler and its task slots, not the config's "local"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["execution"]["executor"] == "dask" and manifest["execution"]["cluster"] == "remote"
    assert manifest["execution"]["scheduler"] == cluster.scheduler_address
    assert manifest["execution"]["workers"] == 2  # two single-threaded workers
    assert manifest["config"]["executor"] == "dask" and manifest["config"]["scheduler"] == cluster.scheduler_address
    assert local_csv.count("\n") == 1 + 3 * N_CELLS
    # the workers wrote the cell store: a second run reuses every cell, a partial one the rest
    cells = sorted((out / "cells").rglob("*.json"))
    assert len(cells) == N_CELLS
    capsys.readouterr()
    for f in cells[::3]:
        f.unlink()
    assert main(["run", str(config), "--out", str(out), "--quiet", "--scheduler", cluster.scheduler_address]) == 0
    err = capsys.readouterr().err
    assert f"{N_CELLS - len(cells[::3])} cell(s) already in" in err and f"ran {len(cells[::3])} cell(s)" in err
    assert _csv(out / "results.csv") == local_csv


@pytest.mark.slow
def test_dask_save_meshes(cluster, config, tmp_path):
    cfg = tmp_path / "meshes.yaml"
    cfg.write_text(config.read_text().replace("plots: false", "plots: false\nsave_meshes: true"))
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet", "--scheduler", cluster.scheduler_address]) == 0
    groups = sorted((out / "meshes").iterdir())
    assert len(groups) == 4
    for g in groups:
        assert (g / "watermarked.ply").is_file() and len(list(g.glob("*-t*-*.ply"))) == N_CELLS // 4
        assert stat.S_IMODE((g / "record.json").stat().st_mode) == 0o600
    doc = json.loads(next((out / "cells").rglob("*.json")).read_text())
    assert all((out / p).is_file() for p in doc["meshes"])


@pytest.mark.slow
def test_executor_dask_in_the_config_starts_a_local_cluster(config, local_csv, tmp_path):
    cfg = tmp_path / "own.yaml"
    cfg.write_text(config.read_text().replace("plots: false", "plots: false\nexecutor: dask\njobs: 2"))
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    assert _csv(out / "results.csv") == local_csv
    ran = json.loads((out / "manifest.json").read_text())["execution"]
    assert (ran["executor"], ran["cluster"], ran["scheduler"], ran["workers"]) == ("dask", "LocalCluster", None, 2)


def test_local_cluster_workers_get_the_thread_cap_and_no_malloc_trim(monkeypatch):
    """The environment distributed's own nanny gives a LocalCluster worker under our config."""
    import dask
    from distributed.nanny import _get_env_variables

    from bench.sweep.executors import THREAD_VARIABLES, dask_worker_environ

    for name in THREAD_VARIABLES + ("MALLOC_TRIM_THRESHOLD_",):
        monkeypatch.delenv(name, raising=False)  # an explicit variable of the parent would win
    assert _get_env_variables("distributed.nanny.pre-spawn-environ").get("MALLOC_TRIM_THRESHOLD_") == "65536"
    with dask.config.set(dask_worker_environ(3)):
        env = _get_env_variables("distributed.nanny.pre-spawn-environ")
    assert "MALLOC_TRIM_THRESHOLD_" not in env
    assert all(env[name] == "3" for name in THREAD_VARIABLES)
