"""MSDM (bench.metrics.msdm) against a standalone build of MEPP v1's component, and its properties.

The reference values are in ``tests/data/msdm_mepp1/`` (README there: how they were made). The
pairs are either files of ``../shared/reference/pairs`` or watermarked / attacked copies of
``../shared/models`` rebuilt here with meshmark, checked byte for byte against the SHA-256 of the
files the reference program read.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED, read_tsv_rows
from test_msdm2 import _noisy, _sphere  # the bumpy sphere and Wang's uniform noise

from bench.metrics import measure
from bench.metrics.msdm import _halfedges, mepp_float32, msdm
from bench.metrics.msdm_kernels import _jacobi, rings
from watermark.errors import MeshError

DATA = Path(__file__).resolve().parent / "data" / "msdm_mepp1"
ROWS = read_tsv_rows(DATA / "values.tsv")


# --- properties that need no reference data --------------------------------------------------
def _fan(faces):
    f = np.asarray(faces, dtype=np.int64)
    return rings(f, 5, *_ring_args(f, 5))


def _ring_args(f, n):
    opp, border_next, lone, start = _halfedges(f, n)
    return start, opp, border_next, lone


def test_ring_order_is_cgal_builders():
    """An open fan around vertex 0, by hand from CGAL's Polyhedron_incremental_builder_3 (the
    vertex keeps the incoming halfedge of its last face) and the circulator h <- opp(next(h))."""
    ptr, nb, f_in, f_out = _fan([(0, 1, 2), (0, 2, 3), (0, 3, 4)])
    # last face (0, 3, 4): start at 4 -> 0; then 3 -> 0, 2 -> 0, the border 1 -> 0
    assert nb[ptr[0]:ptr[1]].tolist() == [4, 3, 2, 1]
    assert f_in[ptr[0]:ptr[1]].tolist() == [2, 1, 0, -1]
    assert f_out[ptr[0]:ptr[1]].tolist() == [-1, 2, 1, 0]
    # the same faces in reverse file order: last face (0, 1, 2), start at 2 -> 0
    ptr, nb, _, _ = _fan([(0, 3, 4), (0, 2, 3), (0, 1, 2)])
    assert nb[ptr[0]:ptr[1]].tolist() == [2, 1, 4, 3]


def test_jacobi_eigenvalues():
    rng = np.random.default_rng(3)
    for _ in range(50):
        m = rng.normal(size=(3, 3))
        m = m + m.T
        a, u = m.copy(), np.empty((3, 3))
        assert _jacobi(a, u)
        assert np.allclose(np.sort(np.diag(a)), np.linalg.eigvalsh(m), rtol=0, atol=1e-12)


def test_float32_rounding_is_strtofs():
    """MEPP parses the %.17g text into float: C's strtof, here through ctypes (glibc's is correctly
    rounded). Quantized values have short mantissas, so many lie exactly halfway between two
    floats, where rounding the float64 instead would round to even."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        pytest.skip("needs glibc's strtof")
    strtof = ctypes.CDLL(None).strtof
    strtof.restype, strtof.argtypes = ctypes.c_float, [ctypes.c_char_p, ctypes.c_void_p]
    rng = np.random.default_rng(5)
    # a 10-bit quantization grid over a float32 bounding box (an STL's): sums of two short
    # mantissas, often exactly halfway between two floats
    lo, step = float(np.float32(-0.7123456789)), float(np.float32(1.3)) / 1024
    x = lo + rng.integers(0, 1024, size=3000) * step
    x = np.concatenate([x, rng.normal(size=1000)])
    ref = np.array([strtof(b"%.17g" % v, None) for v in x], dtype=np.float64)
    ours = mepp_float32(x)
    assert np.array_equal(ours, ref)
    assert not np.array_equal(x.astype(np.float32).astype(np.float64), ref)  # the case is real


@pytest.mark.slow
def test_self_distance_and_growth():
    v, f = _sphere()
    # MEPP keeps the variance's weights in float32 and the covariance's in double: a mesh against
    # itself is not exactly 0, but far below any distortion
    assert msdm(v, f, v, f)["msdm"] < 1e-6
    values = [msdm(v, f, _noisy(v, a), f)["msdm"] for a in (0.0005, 0.002, 0.008)]
    assert 0 < values[0] < values[1] < values[2] < 1


def test_needs_correspondence():
    v, f = _sphere()
    with pytest.raises(MeshError, match="correspondence"):
        msdm(v, f, v[:-1], f[:-1])
    from watermark.mesh import Mesh

    a, b = Mesh(v, f), Mesh(v[:-2], f[f.max(axis=1) < len(v) - 2])
    assert np.isnan(measure(["msdm"], a, b)["msdm"])  # no value, not an error, in a sweep


def test_refuses_what_cgal_refuses():
    v, f = _sphere()
    f2 = np.concatenate([f, f[:1]])  # a face twice: every edge of it used twice in one direction
    with pytest.raises(MeshError, match="not manifold"):
        msdm(v, f2, v, f2)
    # two closed surfaces sharing one vertex (two fans): CGAL's builder stops at that vertex
    n = len(v)
    v3 = np.concatenate([v, v + [3.0, 0, 0]])
    f3 = np.concatenate([f, np.where(f + n == 2 * n - 1, 0, f + n)])
    v3[0] = v3[2 * n - 1]
    with pytest.raises(MeshError, match="not manifold"):
        msdm(v3, f3, v3, f3)


# --- against MEPP v1 ------------------------------------------------------------------------
def _sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _params(text: str) -> dict:
    """``K=V,...`` of a recipe step: ints, floats, else strings."""
    def value(x: str):
        for kind in (int, float):
            try:
                return kind(x)
            except ValueError:
                pass
        return x
    return {k: value(x) for k, x in (p.split("=") for p in text.split(","))}


def _rebuild(row, tmp: Path):
    """The pair's two files: from ../shared, or rebuilt with meshmark as the reference's script did
    (``meshmark embed --no-check`` / ``meshmark attack`` on OFF files written with %.17g)."""
    from attacks import apply_attack
    from watermark.base import get_method
    from watermark.mesh import load_mesh, save_mesh

    orig = SHARED / row["original"]
    if not orig.is_file():
        pytest.skip(f"{orig} is absent (../shared is not beside the repository)")
    if not row["recipe"]:
        return orig, SHARED / row["other"]
    o = save_mesh(load_mesh(orig), tmp / "original.off")
    steps = row["recipe"].split("|")
    _, meth, key, *embed_params = steps[0].split(":")
    wm, _ = get_method(meth).embed(load_mesh(o), int(key), **(_params(embed_params[0]) if embed_params else {}))
    out = save_mesh(wm, tmp / "other.off")
    for step in steps[1:]:
        _, name, seed, params = step.split(":")
        out = save_mesh(apply_attack(name, load_mesh(out), int(seed), **_params(params)), tmp / "other.off")
    return o, out


@pytest.mark.skipif(not ROWS, reason=f"{DATA / 'values.tsv'} is absent")
@pytest.mark.parametrize("row", ROWS, ids=[r["pair"] for r in ROWS])
@pytest.mark.slow
def test_against_mepp1(row, tmp_path):
    from watermark.mesh import load_mesh_as_given

    o, d = _rebuild(row, tmp_path)
    assert (_sha(o), _sha(d)) == (row["sha256_original"], row["sha256_other"]), "the pair's files changed"
    a, b = load_mesh_as_given(o), load_mesh_as_given(d)
    res = msdm(a.vertices, a.faces, b.vertices, b.faces)
    ref = float(row["msdm_mepp1"])
    # the issue asks for 1 %; the port agrees to the last digit on every pair, so a regression
    # shows at 1e-6 long before 1 %
    assert res["msdm"] == pytest.approx(ref, rel=1e-6)
    local_file = DATA / f"{row['pair']}.local.txt"
    if local_file.is_file():
        local = np.loadtxt(local_file)
        assert np.mean(np.abs(res["local"] - local) <= 1e-6) >= 0.99


@pytest.mark.slow
def test_cli_distortion_msdm(tmp_path):
    import json
    import subprocess
    import sys

    from watermark.mesh import Mesh, load_mesh_as_given, save_mesh

    v, f = _sphere()
    a = save_mesh(Mesh(v, f), tmp_path / "a.off")
    b = save_mesh(Mesh(_noisy(v, 0.002), f), tmp_path / "b.off")
    c = save_mesh(Mesh(v[:-3], f[f.max(axis=1) < len(v) - 3]), tmp_path / "c.off")

    def run(*args):
        return subprocess.run([sys.executable, "-m", "bench", "distortion", *map(str, args)],
                              capture_output=True, text=True)

    r = run(a, b, "--msdm")
    assert r.returncode == 0, r.stderr
    x, y = load_mesh_as_given(a), load_mesh_as_given(b)
    assert json.loads(r.stdout)["msdm"] == pytest.approx(msdm(x.vertices, x.faces, y.vertices, y.faces)["msdm"])
    r = run(a, c, "--msdm")
    assert r.returncode == 2 and "correspondence" in r.stderr and len(r.stderr.strip().splitlines()) == 1
