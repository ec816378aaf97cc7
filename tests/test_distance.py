"""MRMS and Hausdorff distance (bench.metrics.distance), checked against vcglib Metro."""
from __future__ import annotations

import functools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import read_tsv_rows

from bench.metrics.distance import metro_sample_points, surface_distance
from watermark.mesh import Mesh, load_mesh, load_mesh_as_given, load_mesh_with_report

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
METRO_TSV = SHARED / "reference" / "metro" / "values.tsv"
# the Dragon rows (issue 18) are kept apart in hard.tsv; ../shared is read-only, so both are read
METRO_HARD_TSV = SHARED / "reference" / "metro" / "hard.tsv"
PAIRS = SHARED / "reference" / "pairs"
COW = SHARED / "models" / "cow_classic_viewpoint_2904v_5804f_mepp2.off"


def _metro_rows() -> list[dict]:
    return read_tsv_rows(METRO_TSV, METRO_HARD_TSV)


METRO_ROWS = _metro_rows()
needs_shared = pytest.mark.skipif(not METRO_ROWS, reason=f"reference values not found at {METRO_TSV}")


@functools.lru_cache(maxsize=None)
def _ours(original: str, attacked: str) -> dict:
    # metrics measure the files as given, as Metro reads them (no merging, nothing dropped)
    return surface_distance(load_mesh_as_given(PAIRS / original), load_mesh_as_given(PAIRS / attacked))


def _ids(rows):
    return [r["attacked"].removesuffix(".off") for r in rows]


@needs_shared
@pytest.mark.parametrize("row", METRO_ROWS, ids=_ids(METRO_ROWS))
@pytest.mark.slow
def test_matches_metro(row):
    d = _ours(row["original"], row["attacked"])
    assert d["diag"] == pytest.approx(float(row["diag"]), rel=1e-7)
    mrms, hausdorff = float(row["mrms_rel"]), float(row["hausdorff_rel"])
    if mrms == 0.0:  # midpoint subdivision: the same surface
        assert d["mrms"] < 1e-6
    else:
        assert d["mrms"] == pytest.approx(mrms, rel=1e-3)  # issue 18: within 0.1 % of Metro
    if hausdorff == 0.0:
        assert d["hausdorff"] < 1e-6
    else:
        assert d["hausdorff"] == pytest.approx(hausdorff, rel=0.01)


@needs_shared
@pytest.mark.parametrize("row", METRO_ROWS, ids=_ids(METRO_ROWS))
def test_reproduces_metro_sampling(row):
    """Metro's default sampling is deterministic and reproduced: agreement to Metro's printed digits."""
    d = _ours(row["original"], row["attacked"])
    for ours, metro in (("rms_fwd", "rms_fwd_rel"), ("rms_bwd", "rms_bwd_rel"), ("hausdorff", "hausdorff_rel")):
        if ours == "rms_fwd" and row["attacked"] in FWD_KNOWN_OFF:
            continue  # see test_forward_rms_on_quantized_dragon
        if float(row[metro]) > 0:
            assert d[ours] == pytest.approx(float(row[metro]), rel=5e-4), ours


# Open (issue 18, reported to the distance module's owner): on the quantized Dragon the forward
# RMS (samples on the original, distances to the quantized copy with its zero-area faces) is
# above Metro's (q11 +0.37 %, q9 +8.3 %); the backward RMS, the MRMS (their maximum) and the
# Hausdorff distance agree, with either loading.
FWD_KNOWN_OFF = {"dragon__q11.off", "dragon__q9.off"}


@needs_shared
@pytest.mark.xfail(strict=True, reason="forward RMS on the quantized Dragon is above Metro's (open)")
@pytest.mark.parametrize("attacked", sorted(FWD_KNOWN_OFF))
def test_forward_rms_on_quantized_dragon(attacked):
    row = next(r for r in METRO_ROWS if r["attacked"] == attacked)
    d = _ours(row["original"], row["attacked"])
    assert d["rms_fwd"] == pytest.approx(float(row["rms_fwd_rel"]), rel=5e-4)


def _quantized(v: np.ndarray, bits: int) -> np.ndarray:
    """Per-axis quantization to a 2^bits grid over the bounding box, nearest node."""
    lo, hi = v.min(axis=0), v.max(axis=0)
    step = (hi - lo) / (2 ** bits - 1)
    return lo + np.round((v - lo) / step) * step


# vcglib Metro (c94ef4e, default sampling, on copies scaled to a diagonal of 1000, max of the two
# RMS divided back by 1000 and by the diagonal) on the classic cow and its quantized copies
# written by _quantized with 17 significant digits. Loaded as given, ours is within 0.001 %;
# with the repairing loader (one duplicated vertex merged) it was 0.024 % / 0.031 % high.
COW_METRO = {9: 2.264350e-04, 11: 5.827500e-05}


@pytest.mark.skipif(not COW.is_file(), reason=f"{COW} is absent")
@pytest.mark.parametrize("bits", sorted(COW_METRO))
def test_cow_as_given_matches_metro(bits, tmp_path):
    cow = load_mesh_as_given(COW)
    assert cow.n_vertices == 2904  # the duplicated vertex is kept (the repairing loader merges it)
    assert load_mesh(COW).n_vertices == 2903
    path = tmp_path / "cow_q.off"
    q = _quantized(cow.vertices, bits)
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(q)} {cow.n_faces} 0\n")
        fh.writelines("%.17g %.17g %.17g\n" % tuple(p) for p in q)
        fh.writelines("3 %d %d %d\n" % tuple(t) for t in cow.faces)
    d = surface_distance(cow, load_mesh_as_given(path))
    assert d["mrms"] == pytest.approx(COW_METRO[bits], rel=1e-4)


@pytest.mark.skipif(not (PAIRS / "dragon__q9.off").is_file(), reason=f"{PAIRS} is absent")
@pytest.mark.slow
def test_as_given_loading_keeps_the_file():
    """The metric loading returns the OFF file's arrays exactly (parsed here independently)."""
    path = PAIRS / "dragon__q9.off"
    lines = path.read_text().split("\n")
    nv, nf = (int(x) for x in lines[1].split()[:2])
    v = np.array([[float(x) for x in ln.split()] for ln in lines[2:2 + nv]])
    f = np.array([[int(x) for x in ln.split()[1:4]] for ln in lines[2 + nv:2 + nv + nf]])
    m = load_mesh_as_given(path)
    np.testing.assert_array_equal(m.vertices, v)
    np.testing.assert_array_equal(m.faces, f)
    # the repairing loader (for embedding) measures another mesh: 672 vertices merged
    assert load_mesh(path).n_vertices == nv - 672


def test_as_given_loading_keeps_degenerate_input(tmp_path):
    path = tmp_path / "bad.off"
    # vertex 4 duplicates vertex 0; a quad; a face with a repeated corner; a duplicate face;
    # vertex 5 is used by no face
    path.write_text("OFF\n6 5 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 0\n5 5 5\n"
                    "4 0 1 2 3\n3 0 2 4\n3 1 1 2\n3 0 1 2\n3 4 1 2\n")
    m, report = load_mesh_with_report(path, repair=False)
    assert m.n_vertices == 6
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [0, 2, 3], [0, 2, 4], [1, 1, 2], [0, 1, 2], [4, 1, 2]])
    assert len(report.repairs) == 1 and report.repairs[0].startswith("triangulated")
    repaired = load_mesh(path)
    assert repaired.n_vertices == 4 and repaired.n_faces == 2
    d = surface_distance(m, m)
    assert d["mrms"] == 0.0 and d["hausdorff"] == 0.0


# -- synthetic meshes (no shared data needed) -----------------------------------------------------


def _sphere(subdivisions: int = 3) -> Mesh:
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(s.vertices, s.faces, "sphere")


def _noised(mesh: Mesh, amplitude: float, seed: int = 1) -> Mesh:
    rng = np.random.default_rng(seed)
    return mesh.with_vertices(mesh.vertices + rng.uniform(-amplitude, amplitude, mesh.vertices.shape))


UNIT_SQUARE = Mesh(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), np.array([[0, 1, 2], [0, 2, 3]]))
KEYS = {"mrms", "hausdorff", "rms_fwd", "rms_bwd", "max_fwd", "max_bwd", "mean_fwd", "mean_bwd", "diag"}


def test_identical_meshes_give_exactly_zero():
    m = _sphere()
    for other in (m, Mesh(m.vertices.copy(), m.faces.copy())):
        d = surface_distance(m, other)
        assert set(d) == KEYS
        assert all(d[k] == 0.0 for k in KEYS - {"diag"})
        assert d["diag"] == m.bbox_diagonal


def test_same_surface_measured_is_zero():
    """Without the shortcut (face corners rotated: other arrays, same surface) the filter gives ~0."""
    m = _sphere()
    d = surface_distance(m, Mesh(m.vertices, np.roll(m.faces, 1, axis=1)))
    assert d["mrms"] < 1e-12 and d["hausdorff"] < 1e-12


def test_swapping_the_meshes_swaps_the_directions():
    a = _sphere()
    b = _noised(a, 0.01)
    ab, ba = surface_distance(a, b), surface_distance(b, a)
    # relative to different diagonals, so compare absolute distances
    assert ab["hausdorff"] * ab["diag"] == pytest.approx(ba["hausdorff"] * ba["diag"], rel=1e-12)
    for key in ("rms", "max", "mean"):
        assert ab[f"{key}_fwd"] * ab["diag"] == pytest.approx(ba[f"{key}_bwd"] * ba["diag"], rel=1e-12)
        assert ab[f"{key}_bwd"] * ab["diag"] == pytest.approx(ba[f"{key}_fwd"] * ba["diag"], rel=1e-12)


def test_invariant_to_vertex_and_face_order():
    a = _sphere()
    b = _noised(a, 0.01)
    rng = np.random.default_rng(7)
    pv = rng.permutation(b.n_vertices)
    b_perm = Mesh(b.vertices[pv], np.argsort(pv)[b.faces][rng.permutation(b.n_faces)])
    ref, perm = surface_distance(a, b), surface_distance(a, b_perm)
    # the sampling of the permuted mesh differs (edge and face order drive the carry-over)
    assert perm["mrms"] == pytest.approx(ref["mrms"], rel=0.02)
    assert perm["hausdorff"] == pytest.approx(ref["hausdorff"], rel=0.01)


@pytest.mark.parametrize("d", [2.0**-7, 100.0])  # dyadic: exact in float32 too
def test_square_translated_along_its_normal_exact(d):
    """Every sample is at distance d: RMS = mean = max = d, relative to the diagonal sqrt(2).

    d = 100 (far beyond the filter's default cut-off of half a diagonal) checks there is none.
    """
    r = surface_distance(UNIT_SQUARE, UNIT_SQUARE.with_vertices(UNIT_SQUARE.vertices + [0, 0, d]))
    assert r["diag"] == math.sqrt(2)
    assert all(r[k] == d / math.sqrt(2) for k in KEYS - {"diag"}), r


def test_square_translated_non_dyadic():
    # vcglib's HausdorffSampler rounds each distance to float32 (relative error <= 6e-8)
    d = 0.01
    r = surface_distance(UNIT_SQUARE, UNIT_SQUARE.with_vertices(UNIT_SQUARE.vertices + [0, 0, d]))
    for k in KEYS - {"diag"}:
        assert r[k] == pytest.approx(d / math.sqrt(2), rel=1e-7), k


def test_different_vertex_counts():
    import trimesh

    a = _sphere()
    sub = trimesh.Trimesh(a.vertices.copy(), a.faces.copy(), process=False).subdivide()  # same surface
    d = surface_distance(a, Mesh(sub.vertices, sub.faces))
    assert d["mrms"] < 1e-12 and d["hausdorff"] < 1e-12
    coarse = _sphere(2)  # a coarser polyhedron inscribed in the same unit sphere
    d = surface_distance(a, coarse)
    assert 0 < d["mrms"] < d["hausdorff"] < 0.01


def test_distances_match_an_independent_engine():
    """pymeshlab's closest-point search against libigl's on the same Metro samples."""
    import igl

    a = _sphere()
    b = _noised(a, 0.01)
    d = surface_distance(a, b)
    n_target = 10 * max(a.n_faces, b.n_faces)
    for src, dst, side in ((a, b, "fwd"), (b, a, "bwd")):
        sq, _, _ = igl.point_mesh_squared_distance(metro_sample_points(src, n_target), dst.vertices, dst.faces)
        dist = np.sqrt(sq) / d["diag"]
        assert d[f"rms_{side}"] == pytest.approx(np.sqrt(np.mean(sq)) / d["diag"], rel=1e-6)
        assert d[f"max_{side}"] == pytest.approx(dist.max(), rel=1e-6)
        assert d[f"mean_{side}"] == pytest.approx(dist.mean(), rel=1e-6)


def test_metro_sample_budget_and_placement():
    import igl

    m = _noised(_sphere(), 0.01)
    n_target = 10 * m.n_faces
    pts = metro_sample_points(m, n_target)
    # Metro counts the vertex samples twice against the face budget: about n_target - n_vertices
    assert abs(len(pts) - (n_target - m.n_vertices)) <= 0.01 * n_target
    assert np.array_equal(pts[: m.n_vertices], m.vertices)
    sq, _, _ = igl.point_mesh_squared_distance(pts, m.vertices, m.faces)
    assert np.sqrt(sq.max()) < 1e-12  # every sample lies on the surface
    assert len(metro_sample_points(m, m.n_vertices)) == m.n_vertices  # budget spent on vertices


_SUBPROCESS = """
import json, numpy as np, trimesh
from watermark.mesh import Mesh
from bench.metrics.distance import surface_distance
s = trimesh.creation.icosphere(subdivisions=3)
a = Mesh(s.vertices, s.faces)
rng = np.random.default_rng(1)
b = a.with_vertices(a.vertices + rng.uniform(-0.01, 0.01, a.vertices.shape))
print(json.dumps({k: float(v).hex() for k, v in surface_distance(a, b).items()}))
"""


def test_deterministic_across_calls_and_processes():
    a = _sphere()
    b = _noised(a, 0.01)
    first = surface_distance(a, b)
    surface_distance(b, a)  # anything in between must not change the next result
    assert surface_distance(a, b) == first
    out = subprocess.run([sys.executable, "-c", _SUBPROCESS], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == {k: float(v).hex() for k, v in first.items()}


def test_degenerate_original_is_an_error():
    flat = Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match="diagonal"):
        surface_distance(flat, UNIT_SQUARE)
