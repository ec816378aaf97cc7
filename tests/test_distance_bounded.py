"""Issue 15: the bounded grid search (``engine="grid"``, the default) gives libigl's floats.

Every test compares against libigl itself (``igl.AABB.squared_distance`` for every sample, the
``igl`` engine, or ``igl.point_simplex_squared_distance``), sample by sample and bit for bit.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from bench.metrics import closest_point as C
from bench.metrics import distance as D
from bench.metrics.closest_point import CellGrid, FaceTree
from bench.metrics.closest_point_kernels import point_triangle_sqr
from bench.metrics.distance import metro_sample_points, surface_distance
from watermark.mesh import Mesh, load_mesh

PAIRS = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "pairs"
PAIR_FILES = sorted(p.name for p in PAIRS.glob("*__*.off")) if PAIRS.is_dir() else []
needs_pairs = pytest.mark.skipif(not PAIR_FILES, reason=f"reference pairs not found at {PAIRS}")

pytestmark = pytest.mark.skipif(D.njit is None, reason="numba is not installed (the grid engine is libigl then)")


def _igl_sq(target: Mesh, points: np.ndarray) -> np.ndarray:
    import igl

    tree = igl.AABB()
    tree.init(target.vertices, target.faces)
    return tree.squared_distance(target.vertices, target.faces, points)[0]


def _grid_sq(target: Mesh, points: np.ndarray, threads: int = 1) -> tuple[np.ndarray, int]:
    """Grid search with the face tree for the given-up points, as the engine does; and how many gave up."""
    grid = CellGrid(target.vertices, target.faces)
    d2 = grid.squared_distances(points, threads=threads)
    gave_up = int(np.isnan(d2).sum())
    far = np.flatnonzero(np.isnan(d2))
    if gave_up:
        d2[far] = FaceTree(target.vertices, target.faces).squared_distances(points, far, threads=threads)[far]
    return d2, gave_up


def _assert_same_per_sample(a: Mesh, b: Mesh) -> dict:
    """Both directions, every Metro sample: grid == libigl bit for bit; the engines' outputs equal."""
    n_target = int(D.METRO_SAMPLES_PER_FACE * max(a.n_faces, b.n_faces))
    gave_up = {}
    for name, src, dst in (("fwd", a, b), ("bwd", b, a)):
        pts = metro_sample_points(src, n_target)
        ours, gave_up[name] = _grid_sq(dst, pts)
        ref = _igl_sq(dst, pts)
        mismatch = np.flatnonzero(ours != ref)
        assert len(mismatch) == 0, (f"{name}: {len(mismatch)} of {len(pts)} samples differ, e.g. sample "
                                    f"{mismatch[0]}: {ours[mismatch[0]]!r} vs libigl {ref[mismatch[0]]!r}")
    assert surface_distance(a, b) == surface_distance(a, b, engine="igl")
    return gave_up


@needs_pairs
@pytest.mark.parametrize("attacked", PAIR_FILES, ids=[f.removesuffix(".off") for f in PAIR_FILES])
@pytest.mark.slow
def test_reference_pairs_bit_identical(attacked):
    original = attacked.split("__")[0] + ".off"
    _assert_same_per_sample(load_mesh(PAIRS / original), load_mesh(PAIRS / attacked))


ATTACKS = [
    ("noise_uniform", {"amplitude": 0.003}),
    ("noise_gaussian", {"sigma": 0.0005}),
    ("smooth_laplacian", {}),
    ("quantize", {"bits": 8}),
    ("simplify", {"edges_removed": 0.5}),
    ("subdivide_loop", {}),
    ("subdivide_midpoint", {}),
    ("rotate", {"degrees": 1.0}),
    ("translate", {"offset": [0.3, 0.0, 0.0]}),
    ("crop", {"keep": 0.7}),
]


@pytest.mark.parametrize("name,params", ATTACKS, ids=[a for a, _ in ATTACKS])
@pytest.mark.slow
def test_attacked_pairs_bit_identical(name, params, sphere):
    from attacks import apply_attack

    cow = load_mesh("pymeshlab:cow")
    for mesh, seed in ((cow, 3), (sphere, 11)):
        attacked = apply_attack(name, mesh, seed=seed, **params)
        gave_up = _assert_same_per_sample(mesh, attacked)
        if name == "translate":  # 0.3 diagonals away: most bounds are many cells wide
            assert gave_up["fwd"] > 0 and gave_up["bwd"] > 0


@pytest.mark.parametrize("name,params", [("noise_uniform", {"amplitude": 0.003}), ("subdivide_midpoint", {}),
                                         ("translate", {"offset": [0.3, 0.0, 0.0]})])
@pytest.mark.slow
def test_a_chunked_budget_gives_the_whole_budgets_floats(name, params, monkeypatch):
    """A budget above ``SAMPLE_CHUNK`` is sampled and measured a chunk at a time in both
    directions, and the reference keeps nothing of it: the very values of libigl on the whole
    arrays (far samples, handed to the trees, included)."""
    from attacks import apply_attack

    cow = load_mesh("pymeshlab:cow")
    attacked = apply_attack(name, cow, seed=5, **params)
    expected = surface_distance(cow, attacked, engine="igl")
    monkeypatch.setattr(D, "SAMPLE_CHUNK", 20_000)  # the cow's 58 k (116 k subdivided) samples in chunks
    fresh = load_mesh("pymeshlab:cow")
    assert surface_distance(fresh, attacked) == expected
    assert not [k for k in fresh.__dict__.get("_topology_cache", {}) if k[0] in ("metro_samples", "metro_order")]


@pytest.mark.parametrize("n, dims", [(100_000, (10, 10, 10)), (2_000, (30, 40, 50))])
def test_cell_order_is_a_stable_sort_of_the_cells(n, dims):
    """Counting sort (few cells a point) and key sort (many): the points cell by cell, each cell's
    in index order, points on cell walls and outside the grid included."""
    from bench.metrics.closest_point_kernels import cell_order

    rng = np.random.default_rng(4)
    h = 0.37
    pts = rng.uniform(-0.5, 1.2, (n, 3)) * np.array(dims) * h
    pts[::5] = np.round(pts[::5] / h) * h  # on walls
    cells = np.clip(np.floor(pts / h).astype(np.int64), 0, np.array(dims) - 1)
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    order = cell_order(pts, np.zeros(3), h, np.array(dims, dtype=np.int64))
    assert np.array_equal(order, np.argsort(keys, kind="stable"))


def test_a_streamed_sum_is_numpys_sum_of_the_whole_array():
    """``PairwiseSum`` fed in chunks against ``np.add.reduce`` of the concatenation: lengths around
    numpy's blocks of 8 and 128 and their splits, chunks cut anywhere (inside a leaf run too)."""
    from bench.metrics.pairwise_sum import PairwiseSum

    rng = np.random.default_rng(3)
    for n in [*range(0, 300, 7), 1023, 1024, 1025, 4096, 100_003, 1_000_001]:
        a = rng.random(n) * 10.0 ** rng.uniform(-4, 4, n)
        for pieces in (1, 2, 5, 40):
            cuts = np.unique(np.r_[0, rng.integers(0, n + 1, pieces - 1), n])
            total = PairwiseSum(n)
            for lo, hi in zip(cuts[:-1], cuts[1:]):
                total.add(a[lo:hi])
            assert total.total() == np.add.reduce(a)
    with pytest.raises(ValueError, match="given 3"):
        short = PairwiseSum(4)
        short.add(np.ones(3))
        short.total()


def test_far_samples_are_handed_to_the_tree_and_near_ones_are_not(sphere):
    moved = sphere.with_vertices(sphere.vertices + [10.0, 0.0, 0.0])
    pts = metro_sample_points(sphere, 10 * sphere.n_faces)
    d2 = CellGrid(moved.vertices, moved.faces).squared_distances(pts, threads=1)
    assert np.isnan(d2).all()  # every bound spans far more than GRID_MAX_SPAN cells
    near = CellGrid(sphere.vertices, sphere.faces).squared_distances(pts, threads=1)
    assert not np.isnan(near).any()
    assert near.max() < 1e-28  # the samples lie on that surface


def test_threads_give_the_same_floats(sphere):
    """Chunks per thread start without a warm bound (a query in an empty cell may then be handed
    to the tree), so which samples go to the tree may differ; the distances do not."""
    rng = np.random.default_rng(5)
    b = sphere.with_vertices(sphere.vertices + rng.normal(scale=0.01, size=sphere.vertices.shape))
    pts = metro_sample_points(sphere, 60 * sphere.n_faces)  # > 50,000 points: the threaded path
    assert len(pts) > 50_000
    ref = _igl_sq(b, pts)
    for threads in (1, 2, 3):
        d2, _ = _grid_sq(b, pts, threads=threads)
        assert np.array_equal(d2, ref), threads


TREE_CASES = [
    ("similarity", {}),
    ("translate", {"offset": [0.3, 0.0, 0.0]}),
    ("rotate", {"degrees": 30.0}),
    ("scale", {"factor": 2.0}),
    ("noise_uniform", {"amplitude": 0.003}),
    ("crop", {"keep": 0.5}),
]


@pytest.mark.parametrize("name,params", TREE_CASES, ids=[a for a, _ in TREE_CASES])
@pytest.mark.slow
def test_face_tree_alone_is_libigl(name, params, sphere):
    """The tree answers every query itself (no grid first), in Metro order and in a random order,
    on one and on two threads: libigl's floats for every sample, both directions."""
    from attacks import apply_attack

    cow = load_mesh("pymeshlab:cow")
    rng = np.random.default_rng(1)
    for mesh, seed in ((cow, 2), (sphere, 7)):
        other = apply_attack(name, mesh, seed=seed, **params)
        for src, dst in ((mesh, other), (other, mesh)):
            pts = metro_sample_points(src, 10 * max(mesh.n_faces, other.n_faces))
            ref = _igl_sq(dst, pts)
            tree = FaceTree(dst.vertices, dst.faces)
            assert np.array_equal(tree.squared_distances(pts, threads=1), ref)
            shuffled = rng.permutation(len(pts))
            assert np.array_equal(tree.squared_distances(pts, shuffled, threads=2), ref)


def test_face_tree_on_small_and_degenerate_meshes():
    """One face, two faces, a zero-area face, a repeated face and a lone far point: libigl's floats
    (a query order that names a subset fills exactly those entries)."""
    rng = np.random.default_rng(4)
    v = rng.normal(size=(7, 3))
    cases = [np.array([[0, 1, 2]]), np.array([[0, 1, 2], [2, 1, 3]]),
             np.array([[0, 1, 2], [3, 3, 4], [0, 1, 2], [4, 5, 6], [1, 5, 6], [0, 0, 0]])]
    pts = np.vstack([rng.normal(scale=3.0, size=(500, 3)), v, [[1e3, -1e3, 5.0]]])
    for faces in cases:
        ref = _igl_sq(Mesh(v, faces), pts)
        tree = FaceTree(v, faces)
        assert np.array_equal(tree.squared_distances(pts, threads=1), ref), faces.tolist()
        subset = np.array([3, 500, 1, 506])
        assert np.array_equal(tree.squared_distances(pts, subset, threads=1)[subset], ref[subset])


def test_face_tree_is_balanced_and_covers_every_face(sphere):
    """Median splits: every face in exactly one leaf of at most TREE_LEAF faces, depth
    ceil(log2(faces / TREE_LEAF)) + 1 at most, every node's box holding its children's."""
    tree = FaceTree(sphere.vertices, sphere.faces)
    leaves = np.flatnonzero(tree.left < 0)
    covered = np.concatenate([np.arange(tree.first[i], tree.first[i] + tree.count[i]) for i in leaves])
    assert np.array_equal(np.sort(covered), np.arange(sphere.n_faces))
    assert tree.count[leaves].max() <= C.TREE_LEAF and tree.count[leaves].min() >= 1
    inner = np.flatnonzero(tree.left >= 0)
    for kid in (tree.left[inner], tree.left[inner] + 1):
        assert (tree.node_lo[inner] <= tree.node_lo[kid]).all() and (tree.node_hi[inner] >= tree.node_hi[kid]).all()
    depth = np.zeros(len(tree.left), dtype=int)
    for i in inner:  # children are numbered after their parent
        depth[tree.left[i]] = depth[tree.left[i] + 1] = depth[i] + 1
    assert depth.max() <= math.ceil(math.log2(sphere.n_faces / C.TREE_LEAF)) + 1


def test_point_triangle_kernel_is_libigls_arithmetic():
    """Random points against random, needle, collinear and repeated-vertex triangles, every
    Voronoi region: the compiled kernel's floats are ``igl.point_simplex_squared_distance``'s."""
    import igl

    rng = np.random.default_rng(0)
    tris = [rng.normal(size=(3, 3)) for _ in range(40)]
    tris += [np.array([[0, 0, 0], [1, 0, 0], [1 + 1e-9, 1e-9, 0]]),  # needle
             np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]]),  # collinear
             np.array([[0.3, 0.1, 0], [0.3, 0.1, 0], [1, 2, 3.0]]),  # a == b
             np.array([[1.0, 2, 3], [1.0, 2, 3], [1.0, 2, 3]])]  # a point
    n_checked = 0
    for t in tris:
        V = np.ascontiguousarray(t, dtype=np.float64)
        F = np.array([[0, 1, 2]])
        pts = np.vstack([V.mean(axis=0) + rng.normal(scale=2.0, size=(60, 3)), V, (V[0] + V[1]) / 2])
        for p in pts:
            ours = point_triangle_sqr(p[0], p[1], p[2], V.reshape(9))
            ref = igl.point_simplex_squared_distance(p, V, F, 0)[0]
            assert ours == ref or (math.isnan(ours) and math.isnan(ref)), (t.tolist(), p.tolist(), ours, ref)
            n_checked += 1
    assert n_checked == len(tris) * 64


@pytest.mark.parametrize("model", ["pymeshlab:cow", "pymeshlab:bunny"])
def test_compiled_sampling_is_the_numpy_sampling(model):
    """Metro's sampling: the compiled edge and face point generators give the floats (and the
    order) of the numpy/Python version they replace."""
    mesh = load_mesh(model)
    n_target = 10 * mesh.n_faces
    v = mesh.vertices
    area = float(mesh.face_areas.sum())
    referenced = np.unique(mesh.faces)
    budget = n_target - len(referenced)
    edges = mesh.edges_unique
    p0, p1 = v[edges[:, 0]], v[edges[:, 1]]
    owed = np.cumsum(np.linalg.norm(p1 - p0, axis=1) * math.sqrt(budget / area))
    counts = np.diff(np.floor(owed), prepend=0.0).astype(np.int64)
    owner = np.repeat(np.arange(len(edges)), counts)
    step = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts) + 1
    edge_ref = p0[owner] + (p1 - p0)[owner] / (counts[owner] + 1)[:, None] * step[:, None]
    budget -= len(referenced) + len(edge_ref)
    nodes = D._face_grid_nodes_py(mesh.face_areas * (budget / area))
    used = np.flatnonzero(nodes > 0)
    face_ref = D._similar_triangle_samples_py(v[mesh.faces], nodes, used[np.argsort(nodes[used], kind="stable")])
    assert np.array_equal(nodes, D._face_grid_nodes(mesh.face_areas * (budget / area)))
    expected = np.concatenate([v[referenced], edge_ref, face_ref])
    got = metro_sample_points(mesh, n_target)
    assert got.shape == expected.shape
    assert np.array_equal(got, expected)
    # in chunks: the same floats in the same order, no chunk much past its size (an edge or a
    # face is never split: at most one item's points over)
    sampling = D.MetroSamples(mesh, n_target)
    assert len(sampling) == len(expected)
    chunks = list(sampling.chunks(10_000))
    assert np.array_equal(np.concatenate(chunks), expected)
    assert max(map(len, chunks)) <= 10_000 + counts.max() + (nodes.max() - 3) * (nodes.max() - 2) // 2
    assert len(chunks) >= len(expected) // 10_000


def test_unknown_engine_is_an_error(sphere):
    with pytest.raises(ValueError, match="unknown distance engine 'fast'"):
        surface_distance(sphere, sphere, engine="fast")
