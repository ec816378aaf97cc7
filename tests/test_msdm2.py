"""MSDM2 (bench.metrics.msdm2) against MEPP2's reference values, and its basic properties."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import read_tsv_rows

from bench.metrics.msdm2 import msdm2, msdm2_directed

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
REF = SHARED / "reference"
REF_TABLE = REF / "msdm2" / "values.tsv"
# the Dragon rows of issue 18 are kept apart in hard.tsv; ../shared is read-only, so both are read
REF_HARD = REF / "msdm2" / "hard.tsv"
needs_shared = pytest.mark.skipif(
    not REF_TABLE.is_file(), reason=f"reference data not available ({REF_TABLE} is absent)"
)


def _ref_rows():
    if not REF_TABLE.is_file():  # one placeholder, skipped by needs_shared with its reason
        return [pytest.param(None, id="no-reference-data")]
    return read_tsv_rows(REF_TABLE, REF_HARD)


def _load(path):
    """The file as given (no repair), as MEPP2 and Metro read it."""
    from watermark.mesh import load_mesh_as_given

    m = load_mesh_as_given(path)
    return m.vertices, m.faces


def _close(ours: float, ref: float) -> bool:
    """The acceptance rule: within 2 % relative or 0.005 absolute, whichever is larger."""
    return abs(ours - ref) <= max(0.02 * abs(ref), 0.005)


# --- a small synthetic pair that needs no shared data --------------------------------------
def _sphere(subdiv=3):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdiv, radius=1.0)
    v = np.asarray(s.vertices, dtype=np.float64)
    # a bumpy sphere, so that curvature varies over the surface
    d = v / np.linalg.norm(v, axis=1, keepdims=True)
    v = v * (1.0 + 0.08 * np.sin(5 * d[:, 0]) * np.cos(3 * d[:, 1]))[:, None]
    return v, np.asarray(s.faces, dtype=np.int64)


def _noisy(v, amp, seed=0):
    rng = np.random.default_rng(seed)
    dbar = np.linalg.norm(v - v.mean(axis=0), axis=1).mean()
    return v + rng.uniform(-amp * dbar, amp * dbar, v.shape)


def degenerate_cases() -> dict:
    """Three degenerate meshes, each with the clean mesh it is measured against.

    The bumpy sphere on a 2^-10 grid (exact in binary, no two vertices coincide). Four faces with
    disjoint corners (a, b, c) are then broken: ``zero_area`` moves c to the midpoint of a and b
    (exactly collinear: the cross product is 0), ``coincident`` moves c onto a (a zero-length edge
    and a zero-area face), ``nonmanifold`` adds a fin (a, b, d) on two of them (a third face on
    edge a-b, using the directed edge a -> b a second time). Returns
    ``{name: (v, f, v_clean, f_clean)}``.
    """
    v, f = _sphere(3)
    v = np.round(v * 1024.0) / 1024.0
    assert len(np.unique(v, axis=0)) == len(v)
    picks = [0, 300, 600, 900]
    corners = f[picks]
    assert len(np.unique(corners)) == corners.size  # disjoint
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    out = {}
    vz = v.copy()
    vz[c] = (v[a] + v[b]) / 2
    out["zero_area"] = (vz, f, v, f)
    vc = v.copy()
    vc[c] = v[a]
    out["coincident"] = (vc, f, v, f)
    mid = (v[a[:2]] + v[b[:2]]) / 2
    d = mid * 1.05
    vn = np.concatenate([v, d])
    fn = np.concatenate([f, np.c_[a[:2], b[:2], len(v) + np.arange(2)]])
    out["nonmanifold"] = (vn, fn, v, f)
    return out


@pytest.fixture(scope="module")
def pair():
    v, f = _sphere(3)
    return v, f, _noisy(v, 0.005), f


# --- reference table -----------------------------------------------------------------------
@needs_shared
@pytest.mark.parametrize("row", _ref_rows(), ids=lambda r: r["attacked"])
@pytest.mark.slow
def test_reference_values(row):
    vo, fo = _load(REF / "pairs" / row["original"])
    va, fa = _load(REF / "pairs" / row["attacked"])
    # deg_to_orig iterates over the attacked mesh's vertices and projects them on the original
    res = msdm2(va, fa, vo, fo)
    ref_d2o = float(row["msdm2_deg_to_orig"])
    ref_o2d = float(row["msdm2_orig_to_deg"])
    ref_sym = float(row["msdm2_symmetric"])
    msg = (f"ours d2o={res['x_to_y']:.6f} o2d={res['y_to_x']:.6f} sym={res['msdm2']:.6f}; "
           f"MEPP2 {ref_d2o} {ref_o2d} {ref_sym}")
    assert _close(res["x_to_y"], ref_d2o), msg
    assert _close(res["y_to_x"], ref_o2d), msg
    assert _close(res["msdm2"], ref_sym), msg
    assert res["local_x"].shape == (len(va),)
    assert res["local_y"].shape == (len(vo),)


# MEPP2's example_msdm2 (d977d05, CGAL 5.5.1, Eigen 3.4, g++ -O2) on degenerate_cases(), written
# as OFF with 17 significant digits: deg_to_orig (the degenerate mesh's vertices projected on the
# clean one) and orig_to_deg, and the vertex and face counts its reader reported.
MEPP2_DEGENERATE = {
    "zero_area": (0.20918786699324071, 0.19532767738596868, 642, 1280),
    "coincident": (0.2280724835495547, 0.22136901509739318, 642, 1280),
    "nonmanifold": (0.1068019691402739, 1.3430896929308722e-16, 648, 1282),
}


@pytest.mark.parametrize("name", sorted(MEPP2_DEGENERATE))
def test_degenerate_meshes_match_mepp2(name):
    """Zero-area faces, coincident vertices, a non-manifold edge: finite values, as MEPP2's.

    zero_area / coincident: MEPP2 integrates the edges of a zero-area face (NaN unit normal) and
    zero-length edges as NaN; the whole tensor is NaN, Eigen fails, the curvature is 0 (ours to
    1e-9). nonmanifold: MEPP2's reader gives the fins' corners new copies (648 vertices); 0.4 %
    remains (not traced further; within the reference tolerance).
    """
    from bench.metrics.mepp2_surface import mepp2_surface

    v, f, vc, fc = degenerate_cases()[name]
    d2o, o2d, nv, nf = MEPP2_DEGENERATE[name]
    v2, f2, copied = mepp2_surface(v, f)
    assert (len(v2), len(f2)) == (nv, nf)
    np.testing.assert_array_equal(v2[len(v):], v[copied])
    res = msdm2(v, f, vc, fc)
    assert np.all(np.isfinite(res["local_x"])) and np.all(np.isfinite(res["local_y"]))
    assert res["local_x"].shape == (len(v),)
    assert _close(res["x_to_y"], d2o) and _close(res["y_to_x"], o2d), (res["x_to_y"], res["y_to_x"])
    if name != "nonmanifold":
        assert res["x_to_y"] == pytest.approx(d2o, rel=1e-9)
        assert res["y_to_x"] == pytest.approx(o2d, rel=1e-9)


def test_zero_area_face_zeroes_curvature():
    """The vertices whose curvature neighbourhood holds an edge of a zero-area face get 0 (MEPP2:
    a NaN tensor); the rest keep a positive curvature on the bumpy sphere."""
    from bench.metrics.curvature import PreparedMesh

    v, f, _, _ = degenerate_cases()["zero_area"]
    p = PreparedMesh(v, f)
    r = 0.002 * p.maxdim
    k = p.curvatures([r])[r]
    flat = np.flatnonzero(np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1) == 0)
    assert len(flat) == 4
    # a centre integrates all its own edges, so every corner of a flat face meets a NaN edge
    zero = np.flatnonzero(k == 0)
    assert set(np.unique(f[flat])) <= set(zero)
    assert np.all(k[np.setdiff1d(np.arange(len(v)), zero)] > 0)


@needs_shared
def test_mepp2_reader_copies_on_dragon_qem50():
    """MEPP2's reader reports '77 vertices duplicated' and 25087 vertices / 50000 faces for
    dragon__qem50.off (non-manifold edges and 19 duplicate faces); the quantized copies need none."""
    from bench.metrics.mepp2_surface import mepp2_surface

    v, f = _load(REF / "pairs" / "dragon__qem50.off")
    v2, f2, copied = mepp2_surface(v, f)
    assert (len(v2), len(f2), len(copied)) == (25087, 50000, 77)
    v, f = _load(REF / "pairs" / "dragon__q9.off")
    v2, f2, copied = mepp2_surface(v, f)
    assert len(copied) == 0 and np.array_equal(v2, v) and np.array_equal(f2, f)


@needs_shared
def test_self_distance_reference_mesh():
    v, f = _load(REF / "pairs" / "bimba.off")
    g, local = msdm2_directed(v, f, v, f)
    assert g < 1e-12  # MEPP2 gives 6e-16
    assert np.all(local < 1e-12)


# --- properties ----------------------------------------------------------------------------
def test_self_distance_zero(pair):
    v, f, _, _ = pair
    res = msdm2(v, f, v.copy(), f.copy())
    assert res["msdm2"] < 1e-12
    assert res["x_to_y"] < 1e-12 and res["y_to_x"] < 1e-12
    assert np.all(res["local_x"] < 1e-12)


def test_distortion_positive_and_bounded(pair):
    vx, fx, vy, fy = pair
    g, local = msdm2_directed(vy, fy, vx, fx)
    assert 0.05 < g < 1.0
    assert np.all(np.isfinite(local)) and np.all(local >= 0) and np.all(local < 1)
    # stronger noise, larger distortion
    g2, _ = msdm2_directed(_noisy(vx, 0.02), fx, vx, fx)
    assert g2 > g


def test_local_values_shape(pair):
    vx, fx, vy, fy = pair
    vz, fz = _sphere(2)  # different vertex count and connectivity
    res = msdm2(vx, fx, vz, fz)
    assert res["local_x"].shape == (len(vx),)
    assert res["local_y"].shape == (len(vz),)
    g, local = msdm2_directed(vz, fz, vx, fx)
    assert local.shape == (len(vz),)
    assert g == pytest.approx(res["y_to_x"], rel=1e-12)
    one = msdm2(vx, fx, vy, fy, symmetric=False)
    assert one["local_y"] is None and one["msdm2"] == one["x_to_y"]


def test_symmetric_value_is_symmetric(pair):
    vx, fx, vy, fy = pair
    a = msdm2(vx, fx, vy, fy)
    b = msdm2(vy, fy, vx, fx)
    assert a["msdm2"] == pytest.approx(b["msdm2"], rel=1e-12)
    assert a["x_to_y"] == pytest.approx(b["y_to_x"], rel=1e-12)
    assert a["y_to_x"] == pytest.approx(b["x_to_y"], rel=1e-12)
    assert a["msdm2"] == pytest.approx(0.5 * (a["x_to_y"] + a["y_to_x"]), rel=1e-12)
    np.testing.assert_allclose(a["local_x"], b["local_y"], rtol=1e-12, atol=0)


def test_vertex_permutation_invariance(pair):
    vx, fx, vy, fy = pair
    base = msdm2(vx, fx, vy, fy)
    rng = np.random.default_rng(1)
    px = rng.permutation(len(vx))  # new vertex i is old vertex px[i]
    py = rng.permutation(len(vy))
    inv_x, inv_y = np.argsort(px), np.argsort(py)
    res = msdm2(vx[px], inv_x[fx], vy[py], inv_y[fy])
    assert res["msdm2"] == pytest.approx(base["msdm2"], rel=1e-9)
    assert res["x_to_y"] == pytest.approx(base["x_to_y"], rel=1e-9)
    assert res["y_to_x"] == pytest.approx(base["y_to_x"], rel=1e-9)
    np.testing.assert_allclose(res["local_x"], base["local_x"][px], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res["local_y"], base["local_y"][py], rtol=1e-9, atol=1e-12)


def test_invariant_to_uniform_scale_and_translation(pair):
    vx, fx, vy, fy = pair
    base = msdm2_directed(vy, fy, vx, fx)[0]
    # a power-of-two scale is exact in floating point: the same value to rounding
    assert msdm2_directed(vy * 8.0, fy, vx * 8.0, fx)[0] == pytest.approx(base, rel=1e-9)
    # any other similarity moves rounding, which can flip the closest face of a vertex projected
    # exactly on an edge of Y (a tie); MEPP2 weights the three corners with the unprojected vertex,
    # so the two faces give different curvatures. On this 642-vertex mesh that is < 0.1 %.
    s, t = 37.5, np.array([3.0, -2.0, 11.0])
    moved = msdm2_directed(vy * s + t, fy, vx * s + t, fx)[0]
    assert moved == pytest.approx(base, rel=5e-3)


def test_rejects_bad_input(pair):
    vx, fx, _, _ = pair
    with pytest.raises(ValueError):
        msdm2_directed(vx[:, :2], fx, vx, fx)
    with pytest.raises(ValueError):
        msdm2_directed(vx, fx + len(vx), vx, fx)


@pytest.mark.slow
def test_prepared_reference_gives_the_same_floats():
    """Issue 15: one ``prepare``d reference reused across calls (its curvatures and AABB tree kept,
    as ``bench.metrics.measure`` does) gives every value of a fresh call bit for bit, whatever
    was asked before: others with another bounding box (a different maxdim, so other radii),
    another connectivity, and the reference itself."""
    from attacks import apply_attack
    from bench.metrics import measure
    from bench.metrics.msdm2 import prepare
    from watermark.mesh import load_mesh

    cow = load_mesh("pymeshlab:cow")
    others = [apply_attack("noise_uniform", cow, seed=1, amplitude=0.002),
              apply_attack("scale", cow, factor=1.3),
              apply_attack("smooth_laplacian", cow, iterations=5),
              apply_attack("subdivide_loop", cow),
              apply_attack("noise_uniform", cow, seed=2, amplitude=0.0005),
              cow]
    prep = prepare(cow.vertices, cow.faces)
    for other in others + others[::-1]:
        fresh = msdm2(other.vertices, other.faces, cow.vertices, cow.faces)
        reused = msdm2(other.vertices, other.faces, cow.vertices, cow.faces, prep_y=prep)
        for k in ("msdm2", "x_to_y", "y_to_x"):
            assert fresh[k] == reused[k], k
        for k in ("local_x", "local_y"):
            assert np.array_equal(fresh[k], reused[k]), k
        assert measure(["msdm2"], cow, other)["msdm2"] == fresh["msdm2"]


def _same(a: dict, b: dict) -> bool:
    return all((a[k] == b[k]) if not isinstance(a[k], np.ndarray) else
               (a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k])) for k in a)


@pytest.mark.slow
def test_compiled_passes_give_the_numpy_floats(monkeypatch):
    """Issue 27: the compiled traversal, curvature tensors, local statistics and Heron weights
    (``bench.metrics.msdm2_kernels``) give every global and local value of the numpy passes
    (``curvature.COMPILED = False``: the implementation checked against MEPP2 above) bit for bit:
    noise (the reference's connectivity reused), a scaled copy (other radii), smoothing, Loop
    subdivision (another connectivity), the three degenerate meshes (NaN tensors, MEPP2's vertex
    copies), in both directions, fresh and with a prepared reference."""
    from attacks import apply_attack
    from bench.metrics import curvature
    from bench.metrics.msdm2 import prepare
    from watermark.mesh import load_mesh

    cow = load_mesh("pymeshlab:cow")
    cases = [(o.vertices, o.faces, cow.vertices, cow.faces) for o in (
        apply_attack("noise_uniform", cow, seed=1, amplitude=0.002),
        apply_attack("scale", cow, factor=1.3),
        apply_attack("smooth_laplacian", cow, iterations=5),
        apply_attack("subdivide_loop", cow))]
    cases += list(degenerate_cases().values())
    for vx, fx, vy, fy in cases:
        for x, y in (((vx, fx), (vy, fy)), ((vy, fy), (vx, fx))):
            out = {}
            for compiled in (False, True):
                monkeypatch.setattr(curvature, "COMPILED", compiled)
                prep = prepare(*y)
                out[compiled] = [msdm2(*x, *y), msdm2(*x, *y, prep_y=prep), msdm2(*x, *y, prep_y=prep)]
            for numpy_run, compiled_run in zip(out[False], out[True]):
                assert _same(numpy_run, compiled_run)
            assert _same(out[True][0], out[True][1])


def test_connectivity_is_reused_only_for_the_same_faces():
    """``PreparedMesh(v, f, like=other)`` takes ``other``'s connectivity only when the faces are
    the same array values; its edges and adjacency then equal a fresh preparation's."""
    from bench.metrics.curvature import PreparedMesh

    v, f = _sphere(2)
    ref = PreparedMesh(v, f)
    moved = PreparedMesh(_noisy(v, 0.01), f.copy(), like=ref)
    assert moved.topology is ref.topology
    fresh = PreparedMesh(_noisy(v, 0.01), f.copy())
    for name in ("indptr", "nbr", "nbr_edge", "edge_len", "edge_beta", "slot_vec", "edge_nan"):
        assert np.array_equal(getattr(moved, name), getattr(fresh, name)), name
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    assert PreparedMesh(v, flipped, like=ref).topology is not ref.topology
    assert PreparedMesh(v[:-1], f[f.max(axis=1) < len(v) - 1], like=ref).topology is not ref.topology


def test_heron_weights_are_the_normalised_areas_of_the_point_triangles():
    """MEPP2's interpolation weights: the areas of (p, x2, x3), (x1, p, x3), (x1, x2, p) with the
    unprojected point p, normalised; checked against the same areas from cross products, and on
    hand cases: a corner gets all the weight, the centroid a third each, a degenerate triple 1/3."""
    from bench.metrics.msdm2_kernels import heron_weights

    rng = np.random.default_rng(3)
    v = rng.normal(size=(30, 3))
    tri = np.array([rng.choice(30, 3, replace=False) for _ in range(200)])
    x1, x2, x3 = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    p = (x1 + x2 + x3) / 3 + 0.3 * rng.normal(size=x1.shape)
    area = lambda a, b, c: 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)  # noqa: E731
    expect = np.stack([area(p, x2, x3), area(x1, p, x3), area(x1, x2, p)], axis=1)
    expect /= expect.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(heron_weights(p, v, tri), expect, rtol=1e-7, atol=1e-9)
    corner = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(heron_weights(corner[[1]], corner, np.array([[0, 1, 2]])), [[0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(heron_weights(corner.mean(axis=0, keepdims=True), corner, np.array([[0, 1, 2]])),
                               [[1 / 3, 1 / 3, 1 / 3]], rtol=1e-12)
    line = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    assert np.array_equal(heron_weights(line[[1]], line, np.array([[0, 1, 2]])), [[1 / 3, 1 / 3, 1 / 3]])
