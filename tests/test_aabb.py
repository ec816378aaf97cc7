"""watermark.aabb: libigl's closest-point answers (squared distance, face, closest point) bit for bit.

The expectation is libigl itself (``igl.point_mesh_squared_distance``), on queries where several
faces are equally close (a mesh's own vertices, after a tiny similarity: the refined alignment's
case), near and far points, and a subdivided mesh."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import igl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from watermark import aabb
from watermark import std_sort
from watermark.aabb import AABB, point_mesh_squared_distance


DATA = Path(__file__).parent / "data"


def _same_as_libigl(points, vertices, faces, ours=None):
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    p = np.ascontiguousarray(points, dtype=np.float64)
    sqr_d, face, closest = igl.point_mesh_squared_distance(p, v, np.ascontiguousarray(faces))
    got = ours if ours is not None else point_mesh_squared_distance(p, v, faces)
    assert np.array_equal(got[0], sqr_d)
    assert np.array_equal(got[1], np.asarray(face).ravel())
    assert np.array_equal(got[2], closest)


def _turned(vertices, rotvec, scale=1.0):
    return vertices @ Rotation.from_rotvec(rotvec).as_matrix().T * scale


@pytest.mark.slow
def test_ties_near_vertices_pick_libigls_face(bunny):
    """A mesh's own vertices moved by a tiny similarity: many points are equally close to every
    face around a vertex, and the face returned must be libigl's."""
    v = _turned(bunny.vertices, [1e-3, -2e-3, 5e-4])
    _same_as_libigl(bunny.vertices, v, bunny.faces)
    _same_as_libigl(v, v, bunny.faces)  # exactly on the vertices


def test_near_and_far_points(bunny):
    v = _turned(bunny.vertices, [0.3, 0.1, -0.2])
    rng = np.random.default_rng(5)
    diag = bunny.bbox_diagonal
    near = v[rng.choice(len(v), 3000)] + rng.normal(scale=1e-3 * diag, size=(3000, 3))
    far = rng.uniform(-2 * diag, 2 * diag, size=(2000, 3))
    _same_as_libigl(np.r_[near, far], v, bunny.faces)


def test_icosphere_vertices_and_a_subdivided_copy():
    ico = trimesh.creation.icosphere(3)
    v = _turned(ico.vertices, [0.7, -0.4, 0.2])
    _same_as_libigl(v, v, ico.faces)  # every vertex: 5 or 6 faces equally close
    _same_as_libigl(v * (1 + 1e-12), v, ico.faces)
    sub_v, sub_f = trimesh.remesh.subdivide(v, ico.faces)
    _same_as_libigl(v, _turned(sub_v, [1e-4, 0, 0]), sub_f)


def _heightfield():
    """A Delaunay-triangulated 40 x 40 grid of integer x, y: most barycentre coordinates are shared."""
    from scipy.spatial import Delaunay

    xx, yy = np.meshgrid(np.arange(40.0), np.arange(40.0))
    v = np.c_[xx.ravel(), yy.ravel(), np.round(3 * np.sin(xx.ravel() / 7))]
    return v, Delaunay(v[:, :2]).simplices


@pytest.mark.parametrize("shape", ["box", "cylinder", "heightfield"])
def test_tied_barycentres_are_ranked_as_std_sort_ranks_them(shape):
    """Equal barycentre coordinates: libigl's tree depends on the order std::sort leaves them in."""
    if shape == "heightfield":
        v, f = _heightfield()
    else:
        m = trimesh.creation.box() if shape == "box" else trimesh.creation.cylinder(radius=1, height=2, sections=48)
        v, f = m.vertices, m.faces
    bc = v[f].mean(axis=1)
    assert any(len(np.unique(bc[:, d])) < len(f) for d in range(3))  # ties there are
    assert aabb._barycentre_ranks(np.ascontiguousarray(v, dtype=np.float64), np.asarray(f)) is not None
    rng = np.random.default_rng(2)
    _same_as_libigl(np.r_[v, v + rng.normal(scale=0.3, size=v.shape)], v, f)


def test_the_benchmark_scan_with_its_quantised_coordinates(bunny):
    """pymeshlab's bunny as loaded (shared barycentre coordinates), queried at its own vertices."""
    _same_as_libigl(bunny.vertices, bunny.vertices, bunny.faces)


def test_one_to_three_faces_and_non_finite_vertices_go_to_libigl():
    tri = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1]])
    assert aabb._barycentre_ranks(tri, np.array([[0, 1, 2], [1, 3, 2]])) is None
    _same_as_libigl(tri + 0.1, tri, np.array([[0, 1, 2], [1, 3, 2]]))
    bad = tri.copy()
    bad[3, 0] = np.nan
    assert aabb._barycentre_ranks(bad, np.array([[0, 1, 2], [1, 3, 2], [0, 3, 1], [0, 2, 3]])) is None


@pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++ to build the std::sort reference")
def test_std_sort_order_is_libstdcxx_std_sort(tmp_path):
    """``std_sort_order`` against std::sort (and the heap sort against std::partial_sort), compiled
    from ``tests/data/std_sort_order.cpp``, on keys with many ties, runs and sizes around 16."""
    exe = tmp_path / "std_sort_order"
    subprocess.run(["g++", "-O2", "-o", str(exe), str(DATA / "std_sort_order.cpp")], check=True)

    def reference(x, mode):
        out = subprocess.run([str(exe), mode], input=x.tobytes(), capture_output=True, check=True).stdout
        return np.frombuffer(out, dtype=np.int64)

    rng = np.random.default_rng(0)
    keys = [rng.integers(0, 20, 5000), rng.normal(size=3000), np.sort(rng.integers(0, 50, 4000)),
            np.sort(rng.integers(0, 50, 4000))[::-1], np.r_[np.arange(2000), np.arange(2000)[::-1]], np.zeros(1000)]
    keys += [rng.integers(0, 4, n) for n in range(40)]
    for x in keys:
        x = np.ascontiguousarray(x, dtype=np.float64)
        assert np.array_equal(std_sort.std_sort_order(x), reference(x, "sort"))
        heap = np.arange(len(x))
        std_sort._heap_sort(x, heap, 0, len(x))
        assert np.array_equal(heap, reference(x, "partial"))


@pytest.mark.slow
def test_a_moved_tree_keeps_its_nodes_only_when_libigl_would(bunny):
    v = np.ascontiguousarray(_turned(bunny.vertices, [1e-3, -2e-3, 5e-4]))
    tree = AABB(v, bunny.faces)
    nodes = tree.node
    tree.move(v.copy())
    assert tree.node is nodes  # the same vertices: the same nodes, refitted
    _same_as_libigl(bunny.vertices, v, bunny.faces, tree.squared_distance(bunny.vertices))
    turned = _turned(v, [0.0, 0.0, 0.9])  # a large turn: other split axes, a new build
    tree.move(turned)
    assert tree.node is not nodes
    _same_as_libigl(bunny.vertices, turned, bunny.faces, tree.squared_distance(bunny.vertices))
    kept = 0
    for k in range(1, 5):  # small steps, as the refined alignment takes: refitted or rebuilt, libigl's answers
        w = _turned(turned, [2e-9 * k, -1e-9, 3e-9 * k], 1 + 1e-11 * k)
        nodes = tree.node
        tree.move(w)
        kept += tree.node is nodes
        _same_as_libigl(bunny.vertices, w, bunny.faces, tree.squared_distance(bunny.vertices))
    assert kept  # some step kept the nodes


def test_threads_give_the_same_arrays(bunny):
    v = _turned(bunny.vertices, [0.2, 0.2, 0.2])
    tree = AABB(v, bunny.faces)
    one = tree.squared_distance(bunny.vertices, threads=1)
    two = tree.squared_distance(bunny.vertices, threads=2)
    for a, b in zip(one, two):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_queries_go_to_libigl(bunny, bad):
    v = _turned(bunny.vertices, [0.1, 0.0, 0.0])
    p = bunny.vertices[:50].copy()
    p[3, 1] = bad
    got = point_mesh_squared_distance(p, v, bunny.faces)
    want = igl.point_mesh_squared_distance(np.ascontiguousarray(p), np.ascontiguousarray(v), bunny.faces)
    keep = np.isfinite(p).all(axis=1)
    assert np.array_equal(got[0][keep], want[0][keep])
