"""The command line, end to end, through real subprocesses."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from watermark.mesh import load_mesh, load_mesh_as_given


def meshmark(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "bench", *map(str, args)], capture_output=True, text=True, cwd=cwd)


@pytest.mark.slow
def test_embed_attack_extract_distortion_round_trip(tmp_path):
    wm = tmp_path / "cow_wm.ply"
    r = meshmark("embed", "pymeshlab:cow", "--method", "average_normal", "--key", 42, "--out", wm,
                 "--param", "capacity=0.05", "--param", "alpha=0.05")
    assert r.returncode == 0, r.stderr
    rec = tmp_path / "cow_wm.json"
    assert rec.exists() and (os.stat(rec).st_mode & 0o777) == 0o600
    assert "42" not in r.stdout  # the key is not echoed
    # the saved mesh keeps full precision: extraction from the file gives rho = 1
    r = meshmark("extract", wm, "--record", rec, "--original", "pymeshlab:cow")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["rho"] == 1.0 and out["detected"] is True
    rot = tmp_path / "rot.off"
    r = meshmark("attack", wm, "rotate", "--seed", 3, "--out", rot, "--param", "degrees=33", "--param", "axis=y")
    assert r.returncode == 0, r.stderr
    out = json.loads(meshmark("extract", rot, "--record", rec, "--original", "pymeshlab:cow").stdout)
    assert out["rho"] == 1.0
    # the rotation is exact: pairwise distances kept
    a, b = load_mesh(wm), load_mesh(rot)
    assert np.allclose(np.linalg.norm(a.vertices - a.vertices[0], axis=1),
                       np.linalg.norm(b.vertices - b.vertices[0], axis=1), atol=1e-12)
    d = json.loads(meshmark("distortion", "pymeshlab:cow", wm).stdout)
    assert 0 < d["mrms"] < d["hausdorff"] < 0.05


@pytest.mark.slow
def test_blind_method_extracts_without_original(tmp_path):
    wm = tmp_path / "b.obj"
    assert meshmark("embed", "pymeshlab:bunny", "--method", "cho2007_mean", "--key", 5, "--out", wm).returncode == 0
    out = json.loads(meshmark("extract", wm, "--record", tmp_path / "b.json").stdout)
    assert out["ber"] == 0.0


@pytest.mark.parametrize("args, needle", [
    (("extract", "nope.ply", "--record", "nope.json"), "nope.json"),
    (("embed", "pymeshlab:cow", "--method", "average_normall", "--key", 1, "--out", "x.ply"), "did you mean 'average_normal'"),
    (("embed", "pymeshlab:cow", "--method", "average_normal", "--key", 1, "--out", "x.ply", "--param", "alpha=3"), "out of range"),
    (("attack", "pymeshlab:cow", "quantise", "--out", "x.ply"), "did you mean 'quantize'"),
    (("distortion", "pymeshlab:cow", "missing.off"), "missing.off: no such file"),
])
@pytest.mark.slow
def test_user_errors_exit_2_with_one_line(tmp_path, args, needle):
    r = meshmark(*args, cwd=tmp_path)
    assert r.returncode == 2
    assert needle in r.stderr and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "x.ply").exists()


def test_listings_name_every_registered_entry():
    from attacks import list_attacks
    from watermark.base import METHODS

    out = meshmark("attacks").stdout
    assert all(a.name in out for a in list_attacks())
    out = meshmark("methods").stdout
    assert all(name in out for name in METHODS)


@pytest.mark.slow
def test_quick_sweep_end_to_end(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "name: tiny\nmodels: [pymeshlab:cow]\nkeys: 2\ntrials: 2\n"
        "methods:\n  - name: average_normal\n    params: {capacity: [0.03, 0.05]}\n"
        "attacks:\n  - name: none\n  - name: noise_uniform\n    levels: {amplitude: [0.001, 0.003]}\n"
        "  - name: scale\n    levels: {factor: 0.5}\n"
    )
    r = meshmark("run", cfg, "--out", tmp_path / "out", "--quiet")
    assert r.returncode == 0, r.stderr
    import pandas as pd

    df = pd.read_csv(tmp_path / "out" / "results.csv")
    # 2 settings x 2 keys x (none + 2 levels x 2 trials + scale) = 24 rows
    assert len(df) == 24 and (df["status"] == "ok").all()
    assert (df.loc[df["attack"].isin(["none", "scale"]), "rho"] == 1.0).all()
    assert df["embed_mrms"].gt(0).all() and df["attack_mrms"].notna().all()
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["summary"]["cells"] == 24 and "pymeshlab" in manifest["packages"]
    for f in ("baseline.md", "robustness.csv", "plots/robustness_noise.png"):
        assert (tmp_path / "out" / f).exists(), f


@pytest.mark.slow
def test_distortion_writes_the_msdm2_local_map(tmp_path):
    noisy = tmp_path / "noisy.ply"
    assert meshmark("attack", "pymeshlab:cow", "noise_uniform", "--seed", 1, "--out", noisy,
                    "--param", "amplitude=0.003").returncode == 0
    ply = tmp_path / "local.ply"
    r = meshmark("distortion", "pymeshlab:cow", noisy, "--local-ply", ply)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    import trimesh

    from bench.metrics.msdm2 import msdm2

    tm = trimesh.load(ply, process=False)
    local = tm.metadata["_ply_raw"]["vertex"]["data"]["msdm2"]
    a, b = load_mesh_as_given("pymeshlab:cow"), load_mesh_as_given(noisy)  # what `distortion` measures
    res = msdm2(b.vertices, b.faces, a.vertices, a.faces)
    assert np.allclose(local, res["local_x"], rtol=1e-6)  # float32 in the file
    assert out["msdm2"] == pytest.approx(res["msdm2"])
    # the global value is the cube-mean of the local ones (Lavoue 2011), those of the vertex copies
    # MEPP2's reader makes included (docs/msdm2.md)
    every = np.concatenate([res["local_x"], res["local_x_copies"]])
    assert res["x_to_y"] == pytest.approx(np.mean(every ** 3) ** (1 / 3), rel=1e-9)
    assert len(tm.vertices) == b.n_vertices and np.ptp(tm.visual.vertex_colors[:, :3]) > 0
