"""The Wang 2010 tool's subdivision rules (issue 22): ``subdivide_loop`` ``rule: cgal3`` (CGAL 3.x
``Loop_mask_3``) and ``subdivide_sqrt3`` ``relax: in_place`` (CGAL 3.x ``Sqrt3_1step``).

Checked three ways on ``tests/data/cgal_subdivision/disc.off`` (a curved disc, interior valences
3-9, a border of 10 vertices): positions computed here by hand from the masks' formulas, with
plain loops over the faces; the outputs of CGAL 3.5 and Debian's CGAL 5.5 on the same file
(``tests/data/cgal_subdivision/README.md``); and invariants between the variants.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from attacks import apply_attack
from attacks._pymeshlab import run_filter
from watermark.errors import MeshError
from watermark.mesh import Mesh

DATA = Path(__file__).parent / "data" / "cgal_subdivision"


def read_off(path: Path) -> tuple[np.ndarray, np.ndarray]:
    lines = path.read_text().split("\n")
    nv, nf, _ = map(int, lines[1].split())
    v = np.array([[float(x) for x in ln.split()] for ln in lines[2:2 + nv]])
    f = np.array([[int(x) for x in ln.split()[1:]] for ln in lines[2 + nv:2 + nv + nf]])
    return v, f


@pytest.fixture(scope="module")
def disc() -> Mesh:
    return Mesh(*read_off(DATA / "disc.off"), "disc")


@pytest.fixture(scope="module")
def ico1() -> Mesh:
    return Mesh(*read_off(DATA / "ico1.off"), "ico1")


def _rings(mesh: Mesh):
    """Neighbour sets, and for each border vertex its two border neighbours, by loops over faces."""
    nb = {i: set() for i in range(mesh.n_vertices)}
    edge_faces: dict[tuple[int, int], list[int]] = {}
    for fi, f in enumerate(mesh.faces.tolist()):
        for k in range(3):
            i, j = f[k], f[(k + 1) % 3]
            nb[i].add(j)
            nb[j].add(i)
            edge_faces.setdefault((min(i, j), max(i, j)), []).append(fi)
    border_nb = {i: set() for i in range(mesh.n_vertices)}
    for (i, j), fs in edge_faces.items():
        if len(fs) == 1:
            border_nb[i].add(j)
            border_nb[j].add(i)
    return nb, border_nb, edge_faces


def _old_and_new(out: Mesh, n: int):
    return out.vertices[:n], out.vertices[n:]


def _contains(points: np.ndarray, p: np.ndarray, tol: float = 1e-13) -> bool:
    return bool(np.min(np.abs(points - p).max(axis=1)) < tol)


def test_the_disc_has_every_valence_from_3_to_8_and_a_border(disc):
    nb, border_nb, _ = _rings(disc)
    interior = [i for i in nb if not border_nb[i]]
    assert {len(nb[i]) for i in interior} >= {3, 4, 5, 6, 7, 8}
    assert sum(1 for i in nb if border_nb[i]) == 10
    assert all(len(border_nb[i]) in (0, 2) for i in nb)


# -- Loop, CGAL 3.x mask -------------------------------------------------------------------------
def test_cgal3_loop_vertex_rule_by_hand_at_valences_3_to_8(disc):
    out = apply_attack("subdivide_loop", disc, rule="cgal3")
    v = disc.vertices
    old, _ = _old_and_new(out, disc.n_vertices)
    nb, border_nb, _ = _rings(disc)
    seen = set()
    for i in range(disc.n_vertices):
        n = len(nb[i])
        if border_nb[i] or n in seen:
            continue
        seen.add(n)
        r = sum(v[j] for j in nb[i])
        if n == 6:
            expected = (10 * v[i] + r) / 16
        else:  # Subdivision_mask_3.h (CGAL 3.5) line 242: a square root and 6.283
            cn = 5 / 8 - math.sqrt(3 + 2 * math.cos(6.283 / n)) / 64
            expected = (1 - cn) * v[i] + cn * r / n
        np.testing.assert_allclose(old[i], expected, rtol=0, atol=1e-15)
        # and not Loop's weight (except at valence 6, where both are 3/8)
        loop_w = 5 / 8 - (3 + 2 * math.cos(2 * math.pi / n)) ** 2 / 64
        loop = (1 - loop_w) * v[i] + loop_w * r / n
        assert (n == 6) == bool(np.allclose(old[i], loop, atol=1e-12))
    assert seen >= {3, 4, 5, 6, 7, 8}


def test_cgal3_loop_border_and_edge_rules_by_hand(disc):
    out = apply_attack("subdivide_loop", disc, rule="cgal3")
    v = disc.vertices
    old, new = _old_and_new(out, disc.n_vertices)
    nb, border_nb, edge_faces = _rings(disc)
    for i in range(disc.n_vertices):
        if border_nb[i]:  # (x + 6 v + y) / 8 over the two border neighbours only
            x, y = sorted(border_nb[i])
            np.testing.assert_allclose(old[i], (v[x] + 6 * v[i] + v[y]) / 8, rtol=0, atol=1e-15)
            assert len(nb[i]) > 2 or set(nb[i]) == {x, y}
    n_border = n_interior = 0
    for (i, j), fs in edge_faces.items():
        if len(fs) == 1:
            expected = (v[i] + v[j]) / 2
            n_border += 1
        else:
            c, d = (next(k for k in disc.faces[f] if k not in (i, j)) for f in fs)
            expected = (3 * (v[i] + v[j]) + v[c] + v[d]) / 8
            n_interior += 1
        assert _contains(new, expected)
    assert len(new) == len(edge_faces) and n_border == 10 and n_interior > 50
    assert out.n_faces == 4 * disc.n_faces


@pytest.mark.parametrize("mesh_name", ["disc", "ico1"])
def test_cgal3_loop_equals_cgal35_and_loop_equals_cgal55(mesh_name, request):
    """CGAL 3.5's Loop_subdivision is rule cgal3; Debian's CGAL 5.5 (Loop's weights since 4.5,
    same border rule) is pymeshlab's rule loop, here also on the border."""
    mesh = request.getfixturevalue(mesh_name)
    for rule, ref in (("cgal3", "cgal35"), ("loop", "cgal55")):
        out = apply_attack("subdivide_loop", mesh, rule=rule)
        _assert_same_as_reference(out, DATA / f"{mesh_name}_loop_{ref}.off", mesh.n_vertices)
    # the two CGAL versions differ at every vertex of valence != 6 and at no edge point
    a, _ = read_off(DATA / f"{mesh_name}_loop_cgal35.off")
    b, _ = read_off(DATA / f"{mesh_name}_loop_cgal55.off")
    moved = np.abs(a[: mesh.n_vertices] - b[: mesh.n_vertices]).max(axis=1) > 1e-12
    nb, border_nb, _ = _rings(mesh)
    expect = np.array([len(nb[i]) != 6 and not border_nb[i] for i in range(mesh.n_vertices)])
    np.testing.assert_array_equal(moved, expect)


def _assert_same_as_reference(out: Mesh, path: Path, n_old: int, tol: float = 1e-12) -> None:
    rv, rf = read_off(path)
    assert (len(rv), len(rf)) == (out.n_vertices, out.n_faces)
    # old vertices keep their order in CGAL; new ones are matched by position, one to one
    np.testing.assert_allclose(out.vertices[:n_old], rv[:n_old], rtol=0, atol=tol)
    dist, idx = cKDTree(rv).query(out.vertices[n_old:])
    assert dist.max() < tol and len(set(idx)) == len(idx) and idx.min() >= n_old
    perm = np.r_[np.arange(n_old), idx]

    def cyclic(f):
        k = int(np.argmin(f))
        return tuple(np.roll(f, -k))

    assert {cyclic(perm[f]) for f in out.faces} == {cyclic(f) for f in rf}  # same oriented faces


def test_loop_default_is_unchanged(disc, ico1):
    for mesh in (disc, ico1):
        default = apply_attack("subdivide_loop", mesh)
        # the call the attack made before the rule existed
        import pymeshlab

        before = run_filter(mesh, "meshing_surface_subdivision_loop", loopweight="Loop", iterations=1,
                            threshold=pymeshlab.PercentageValue(0))
        np.testing.assert_array_equal(default.vertices, before.vertices)
        np.testing.assert_array_equal(default.faces, before.faces)
        explicit = apply_attack("subdivide_loop", mesh, rule="loop")
        np.testing.assert_array_equal(default.vertices, explicit.vertices)


def test_cgal3_loop_two_iterations_and_refusals(ico1):
    out = apply_attack("subdivide_loop", ico1, rule="cgal3", iterations=2)
    assert out.n_faces == 16 * ico1.n_faces
    once = apply_attack("subdivide_loop", ico1, rule="cgal3")
    twice = apply_attack("subdivide_loop", once, rule="cgal3")
    np.testing.assert_array_equal(out.vertices, twice.vertices)
    # a non-manifold edge (three faces on 0-1) and a flipped face: CGAL's Polyhedron cannot hold them
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]])
    with pytest.raises(MeshError, match="cgal3"):
        apply_attack("subdivide_loop", Mesh(v, [[0, 1, 2], [1, 0, 3], [0, 1, 4]]), rule="cgal3")
    with pytest.raises(MeshError, match="cgal3"):
        apply_attack("subdivide_loop", Mesh(v, [[0, 1, 2], [0, 1, 3]]), rule="cgal3")
    bowtie = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]])
    with pytest.raises(MeshError, match="two border loops"):
        apply_attack("subdivide_loop", Mesh(bowtie, [[0, 1, 2], [0, 3, 4]]), rule="cgal3")


# -- sqrt3, CGAL 3.x in-place relaxation ---------------------------------------------------------
def _sequential_sqrt3_by_hand(mesh: Mesh) -> np.ndarray:
    """Old vertices relaxed one after the other, each from its neighbours' current positions."""
    nb, _, _ = _rings(mesh)
    x = [p.copy() for p in mesh.vertices]
    for i in range(mesh.n_vertices):
        n = len(nb[i])
        a = (4 - 2 * math.cos(2 * math.pi / n)) / 9
        x[i] = (1 - a) * x[i] + a / n * sum(x[j] for j in sorted(nb[i]))
    return np.array(x)


@pytest.mark.parametrize("mesh_name", ["disc", "ico1"])
def test_sqrt3_in_place_by_hand(mesh_name, request):
    mesh = request.getfixturevalue(mesh_name)
    out = apply_attack("subdivide_sqrt3", mesh, relax="in_place")
    np.testing.assert_allclose(out.vertices[: mesh.n_vertices], _sequential_sqrt3_by_hand(mesh), rtol=0, atol=1e-15)
    np.testing.assert_allclose(out.vertices[mesh.n_vertices:], mesh.vertices[mesh.faces].mean(axis=1), atol=1e-15)


@pytest.mark.parametrize("mesh_name", ["disc", "ico1"])
def test_sqrt3_in_place_equals_cgal35_and_simultaneous_equals_cgal55(mesh_name, request):
    mesh = request.getfixturevalue(mesh_name)
    for relax, ref in (("in_place", "cgal35"), ("simultaneous", "cgal55")):
        out = apply_attack("subdivide_sqrt3", mesh, relax=relax)
        _assert_same_as_reference(out, DATA / f"{mesh_name}_sqrt3_{ref}.off", mesh.n_vertices)


def test_sqrt3_in_place_differs_only_where_it_should(disc):
    sim = apply_attack("subdivide_sqrt3", disc)
    np.testing.assert_array_equal(sim.vertices, apply_attack("subdivide_sqrt3", disc, relax="simultaneous").vertices)
    inp = apply_attack("subdivide_sqrt3", disc, relax="in_place")
    n = disc.n_vertices
    np.testing.assert_array_equal(sim.faces, inp.faces)  # same connectivity
    np.testing.assert_array_equal(sim.vertices[n:], inp.vertices[n:])  # same face points
    nb, border_nb, _ = _rings(disc)
    for i in range(n):
        same = np.allclose(sim.vertices[i], inp.vertices[i], rtol=0, atol=1e-15)
        if border_nb[i]:  # CGAL 3.x relaxes the border like the interior; simultaneous keeps it
            np.testing.assert_array_equal(sim.vertices[i], disc.vertices[i])
            assert not same
        else:  # an interior vertex moves differently iff a neighbour before it moved first
            assert same == (min(nb[i]) > i)
    assert any(not border_nb[i] and min(nb[i]) > i for i in range(n))  # the invariant was exercised


def test_sqrt3_in_place_two_iterations(ico1):
    out = apply_attack("subdivide_sqrt3", ico1, relax="in_place", iterations=2)
    once = apply_attack("subdivide_sqrt3", ico1, relax="in_place")
    np.testing.assert_array_equal(out.vertices, apply_attack("subdivide_sqrt3", once, relax="in_place").vertices)
    assert out.n_faces == 9 * ico1.n_faces


def test_the_cgal_rules_on_awkward_meshes():
    import sys

    sys.path.insert(0, str(Path(__file__).parent / "data"))
    import make_bad

    from watermark.errors import MeshmarkError

    refused = {}
    for name, (v, f) in make_bad.awkward_meshes(12, 17).items():
        mesh = Mesh(v, f, name)
        for attack, params in (("subdivide_loop", {"rule": "cgal3"}), ("subdivide_sqrt3", {"relax": "in_place"})):
            try:
                out = apply_attack(attack, mesh, 5, **params)
            except MeshmarkError as exc:
                assert "\n" not in str(exc)
                refused[(attack, name)] = str(exc)
                continue
            assert out.n_faces == (4 if attack == "subdivide_loop" else 3) * mesh.n_faces
            assert np.isfinite(out.vertices).all(), name
    # only Loop refuses, and only what a CGAL Polyhedron_3 cannot hold
    assert set(refused) == {("subdivide_loop", m) for m in
                            ("nonmanifold_edge", "duplicate_faces", "repeated_index_faces", "coincident_vertices")}
    assert "repeats a vertex" in refused[("subdivide_loop", "repeated_index_faces")]
