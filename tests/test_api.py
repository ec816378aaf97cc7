"""Issue 12: the public Python API (``bench.run_sweep``) is what ``meshmark run`` calls."""
from __future__ import annotations

import json

import pandas as pd

import bench
from bench.cli import main
from bench.sweep.results import TIMING_COLUMNS

CONFIG = {
    "name": "api", "seed": 2, "models": ["pymeshlab:cow"],
    "methods": [{"name": "cho2007_mean", "params": {"n_bits": 16}}],
    "keys": 1, "attacks": [{"name": "none"}, {"name": "noise_uniform", "levels": {"amplitude": [0.002]}}],
    "metrics": ["mrms"], "attack_metrics": [], "plots": False,
}


def test_run_sweep_from_a_dict_returns_the_csv_as_a_frame(tmp_path):
    df = bench.run_sweep(CONFIG, out=tmp_path / "api")
    on_disk = pd.read_csv(tmp_path / "api" / "results.csv")
    pd.testing.assert_frame_equal(df, on_disk)
    assert list(df.attack) == ["none", "noise_uniform"] and (df.status == "ok").all()
    assert df.loc[0, "ber"] == 0.0 and df.loc[0, "rho"] == 1.0
    assert (tmp_path / "api" / "manifest.json").is_file() and (tmp_path / "api" / "baseline.csv").is_file()


def test_cli_and_api_write_the_same_csv(tmp_path):
    import yaml

    cfg = tmp_path / "api.yaml"
    cfg.write_text(yaml.safe_dump(CONFIG))
    assert main(["run", str(cfg), "--out", str(tmp_path / "cli"), "--quiet"]) == 0
    res = bench.run(cfg, out=tmp_path / "py")
    drop = list(TIMING_COLUMNS)
    a = pd.read_csv(tmp_path / "cli" / "results.csv").drop(columns=drop)
    pd.testing.assert_frame_equal(a, res.frame().drop(columns=drop))
    ran = res.stats.pop("execution")
    assert res.stats == {"reused_cells": 0, "run_cells": 2, "embeddings": 1} and res.n_errors == 0
    # what ran (issue 24): the two cells on a local pool, one worker per core (at most two), sharing the cores
    from bench.sweep.config import cpu_cores
    from bench.sweep.executors import threads_per_worker

    workers = min(cpu_cores(), 2)
    want = ({"executor": "local", "scheduler": None, "workers": workers, "threads": threads_per_worker(workers)}
            if workers > 1 else {"executor": "in-process", "scheduler": None, "workers": 1, "threads": None})
    assert ran == want
    manifest = json.loads((tmp_path / "py" / "manifest.json").read_text())
    assert manifest["execution"] == dict(ran, jobs=cpu_cores(), run_cells=2)
    assert manifest["config"]["executor"] == "local" and manifest["config"]["scheduler"] is None
    again = bench.run(cfg, out=tmp_path / "py")  # resumed: every cell from the store, report current
    assert again.unchanged and again.stats["run_cells"] == 0
    # nothing ran: no workers, and the manifest says so
    assert again.stats["execution"]["workers"] == 0
