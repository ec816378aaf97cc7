"""Subdivision attacks: vertex/face counts, hand-computed positions (midpoint, Loop, Kobbelt's √3),
and the √3 result's manifoldness and orientation."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from attacks import apply_attack
from watermark.mesh import Mesh
from watermark.mesh_arrays import drop_unreferenced


def _octahedron() -> Mesh:
    v = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    faces = []
    for x in (0, 1):
        for y in (2, 3):
            for z in (4, 5):
                f = [x, y, z]
                n = np.cross(v[y] - v[x], v[z] - v[x])
                faces.append(f if n @ v[f].mean(axis=0) > 0 else [x, z, y])
    return Mesh(v, faces, "octahedron")


@pytest.fixture(scope="module")
def ico():
    s = trimesh.creation.icosphere(subdivisions=2)
    return Mesh(s.vertices, s.faces, "ico2")


@pytest.fixture(scope="module")
def icosahedron():
    s = trimesh.creation.icosahedron()
    return Mesh(s.vertices, s.faces, "icosahedron")


@pytest.fixture(scope="module")
def open_cap():
    s = trimesh.creation.icosphere(subdivisions=2)
    keep = s.vertices[s.faces][:, :, 2].mean(axis=1) <= 0.5
    return Mesh(*drop_unreferenced(s.vertices, s.faces[keep]), "cap")


def _directed_edges(m: Mesh) -> np.ndarray:
    f = m.faces
    return np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])


def _assert_oriented_manifold(m: Mesh, closed: bool) -> None:
    d = _directed_edges(m)
    uniq, counts = np.unique(d, axis=0, return_counts=True)
    assert counts.max() == 1, "a directed edge is used twice: orientation is inconsistent"
    present = {tuple(e) for e in uniq}
    missing_twin = [e for e in present if (e[1], e[0]) not in present]
    if closed:
        assert not missing_twin, "an edge is not shared by exactly two faces"
    und, ucount = np.unique(np.sort(d, axis=1), axis=0, return_counts=True)
    assert ucount.max() <= 2


def _outward(m: Mesh) -> bool:
    c = m.vertices[m.faces].mean(axis=1)
    return bool(np.all(np.einsum("ij,ij->i", m.face_cross, c) > 0))


# -- midpoint ------------------------------------------------------------------------------------
def test_midpoint_splits_every_edge_and_moves_nothing(ico):
    out = apply_attack("subdivide_midpoint", ico)
    e = ico.edges_unique
    assert out.n_vertices == ico.n_vertices + len(e)
    assert out.n_faces == 4 * ico.n_faces
    np.testing.assert_array_equal(out.vertices[: ico.n_vertices], ico.vertices)
    mids = {tuple(np.round(p, 12)) for p in (ico.vertices[e[:, 0]] + ico.vertices[e[:, 1]]) / 2}
    assert {tuple(np.round(p, 12)) for p in out.vertices[ico.n_vertices:]} == mids
    assert out.face_areas.sum() == pytest.approx(ico.face_areas.sum(), rel=1e-12)
    _assert_oriented_manifold(out, closed=True)


def test_midpoint_splits_short_edges_too():
    # pymeshlab's default threshold (1 % of the diagonal) would leave the tiny triangle whole
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0.001, 0.001, 0], [0.002, 0.001, 0], [0.001, 0.002, 0]])
    m = Mesh(v, [[0, 1, 2], [3, 4, 5]])
    out = apply_attack("subdivide_midpoint", m)
    assert out.n_faces == 8


def test_midpoint_two_iterations(ico):
    out = apply_attack("subdivide_midpoint", ico, iterations=2)
    assert out.n_faces == 16 * ico.n_faces


# -- Loop ----------------------------------------------------------------------------------------
def test_loop_counts_and_loop_weights_on_the_icosahedron(icosahedron):
    m = icosahedron
    out = apply_attack("subdivide_loop", m)
    e = m.edges_unique
    assert out.n_vertices == m.n_vertices + len(e) and out.n_faces == 4 * m.n_faces
    # old vertices, valence 5: (1 - n beta) v + beta * sum of neighbours
    n = 5
    beta = (5 / 8 - (3 / 8 + np.cos(2 * np.pi / n) / 4) ** 2) / n
    nb_sum = np.array([m.vertices[m.vertex_adjacency[i].indices].sum(axis=0) for i in range(m.n_vertices)])
    np.testing.assert_allclose(out.vertices[: m.n_vertices], (1 - n * beta) * m.vertices + beta * nb_sum, atol=1e-12)
    # edge points: 3/8 (a + b) + 1/8 (c + d), c and d the opposite corners
    expected = []
    for a, b in e:
        cd = np.intersect1d(m.vertex_adjacency[a].indices, m.vertex_adjacency[b].indices)
        assert len(cd) == 2
        expected.append(3 / 8 * (m.vertices[a] + m.vertices[b]) + 1 / 8 * m.vertices[cd].sum(axis=0))
    got = {tuple(np.round(p, 10)) for p in out.vertices[m.n_vertices:]}
    assert got == {tuple(np.round(p, 10)) for p in expected}
    _assert_oriented_manifold(out, closed=True)
    assert _outward(out)


# -- sqrt3 ---------------------------------------------------------------------------------------
def test_sqrt3_on_the_octahedron_by_hand():
    m = _octahedron()
    out = apply_attack("subdivide_sqrt3", m)
    assert out.n_vertices == 6 + 8 and out.n_faces == 24
    # valence 4: alpha = (4 - 2 cos(pi/2)) / 9 = 4/9, the neighbours' mean is the origin
    np.testing.assert_allclose(out.vertices[:6], 5 / 9 * m.vertices, atol=1e-15)
    # face points: centroids (+-1/3, +-1/3, +-1/3), one per face in face order
    np.testing.assert_allclose(out.vertices[6:], m.vertices[m.faces].mean(axis=1), atol=1e-15)
    assert {tuple(np.sign(p)) for p in out.vertices[6:]} == {(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)}
    _assert_oriented_manifold(out, closed=True)
    assert _outward(out)
    # every old edge was flipped: no face has two old vertices
    assert np.all((out.faces < 6).sum(axis=1) == 1)
    # each new face joins one old vertex and the centroids of two faces that shared an edge at it
    for f in out.faces:
        old = f[f < 6][0]
        c = f[f >= 6] - 6
        shared = np.intersect1d(m.faces[c[0]], m.faces[c[1]])
        assert len(shared) == 2 and old in shared


def test_sqrt3_relaxes_with_kobbelts_weights_on_a_mixed_valence_mesh(ico):
    out = apply_attack("subdivide_sqrt3", ico)
    assert out.n_vertices == ico.n_vertices + ico.n_faces and out.n_faces == 3 * ico.n_faces
    tm = trimesh.Trimesh(ico.vertices.copy(), ico.faces.copy(), process=False)
    valences = set()
    for i, nb in enumerate(tm.vertex_neighbors):
        n = len(nb)
        valences.add(n)
        alpha = (4 - 2 * np.cos(2 * np.pi / n)) / 9
        expected = (1 - alpha) * ico.vertices[i] + alpha * ico.vertices[nb].mean(axis=0)
        np.testing.assert_allclose(out.vertices[i], expected, atol=1e-14)
    assert valences == {5, 6}
    _assert_oriented_manifold(out, closed=True)
    assert _outward(out)
    assert np.all((out.faces < ico.n_vertices).sum(axis=1) == 1)


def test_sqrt3_two_iterations_give_nine_times_the_faces(ico):
    out = apply_attack("subdivide_sqrt3", ico, iterations=2)
    assert out.n_faces == 9 * ico.n_faces
    assert out.n_vertices == ico.n_vertices + ico.n_faces + 3 * ico.n_faces
    assert out.n_vertices - len(out.edges_unique) + out.n_faces == 2  # still a sphere
    _assert_oriented_manifold(out, closed=True)
    assert _outward(out)


def test_sqrt3_on_an_open_mesh_keeps_the_boundary(open_cap):
    m = open_cap
    out = apply_attack("subdivide_sqrt3", m)
    assert out.n_vertices == m.n_vertices + m.n_faces and out.n_faces == 3 * m.n_faces
    b = m.boundary_vertices
    np.testing.assert_array_equal(out.vertices[: m.n_vertices][b], m.vertices[b])
    assert not np.allclose(out.vertices[: m.n_vertices][~b], m.vertices[~b])
    _assert_oriented_manifold(out, closed=False)
    # the old boundary edges are still edges, and still on the boundary
    old_d = {tuple(e) for e in _directed_edges(m)}
    old_boundary = [e for e in old_d if e[::-1] not in old_d]
    assert len(old_boundary) == b.sum()  # one boundary loop
    new_d = {tuple(e) for e in _directed_edges(out)}
    for i, j in old_boundary:
        assert (i, j) in new_d and (j, i) not in new_d
    assert np.array_equal(np.flatnonzero(out.boundary_vertices), np.flatnonzero(b))
