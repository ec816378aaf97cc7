"""simplify_lindstrom_turk: the benchmark tool's CGAL edge collapse (attacks/lindstrom_turk.py).

Hand-checkable properties of Lindstrom-Turk (a plane stays a plane, the volume constraint keeps
the volume, the boundary term keeps a straight border), CGAL's stop rule on the edge count, the
topology of the result, and the comparison with CGAL 5.5's own ``edge_collapse`` stored in
``tests/data/cgal_lindstrom_turk/`` (README there: how those files were made).
"""
from __future__ import annotations

import csv
import gzip
from pathlib import Path

import numpy as np
import pytest
import trimesh

from attacks.lindstrom_turk import build_halfedges, collapse_to_edge_count
from attacks.registry import apply_attack
from bench.metrics.distance import surface_distance
from watermark.errors import MeshError
from watermark.mesh import Mesh, load_mesh_as_given

from conftest import shared_path

DATA = Path(__file__).parent / "data" / "cgal_lindstrom_turk"


def _lt(mesh: Mesh, share: float) -> Mesh:
    return apply_attack("simplify_lindstrom_turk", mesh, seed=0, edges_removed=share)


def _n_edges(mesh: Mesh) -> int:
    return len(mesh.edges_unique)


def _grid(n: int) -> Mesh:
    """The unit square in the plane z = 0, n x n vertices, each cell cut along alternating diagonals."""
    x, y = np.meshgrid(np.linspace(0.0, 1.0, n), np.linspace(0.0, 1.0, n), indexing="ij")
    v = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
            faces += [(a, b, c), (a, c, d)] if (i + j) % 2 == 0 else [(a, b, d), (b, c, d)]
    return Mesh(v, np.array(faces), "grid")


def _volume(mesh: Mesh) -> float:
    v, f = mesh.vertices, mesh.faces
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


def _closed_edge_count(e0: int, target: int) -> int:
    """CGAL's stop on a closed mesh: collapses of 3 edges while at least ``target`` remain."""
    return e0 - 3 * ((e0 - target) // 3 + 1)


def _read_off(path: Path) -> Mesh:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as fh:
        lines = [ln for ln in fh.read().splitlines() if ln.strip()]
    assert lines[0].strip() == "OFF"
    nv, nf = (int(t) for t in lines[1].split()[:2])
    v = np.array([[float(t) for t in ln.split()[:3]] for ln in lines[2:2 + nv]])
    f = np.array([[int(t) for t in ln.split()[1:4]] for ln in lines[2 + nv:2 + nv + nf]])
    return Mesh(v, f, path.name)


def _cgal_rows() -> list[dict]:
    with open(DATA / "values.tsv", newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


# -- hand-checkable geometry -------------------------------------------------------------------

def test_flat_grid_stays_in_its_plane_and_keeps_its_square_border():
    g = _grid(17)
    out = _lt(g, 0.5)
    # every placement solves z = 0 exactly (volume constraint with L = 0, the boundary constraint
    # of in-plane border edges), so no vertex leaves the plane by even one ulp
    assert np.all(out.vertices[:, 2] == 0.0)
    # straight border edges collapse at zero boundary cost, the corners never at zero cost:
    # the square outline and its area survive
    assert np.allclose(out.bounds, [[0, 0, 0], [1, 1, 0]], atol=1e-12)
    assert abs(out.face_areas.sum() - 1.0) < 1e-12
    assert np.all(out.face_normals[:, 2] > 0.99)  # nothing folded
    assert _n_edges(out) < round(0.5 * _n_edges(g))


def test_closed_convex_shape_keeps_its_volume(sphere):
    out = _lt(sphere, 0.7)
    # the volume-preservation constraint is the first one taken on a closed mesh: each collapse
    # sweeps a zero signed volume, so the total changes only by rounding
    assert abs(_volume(out) - _volume(sphere)) / _volume(sphere) < 1e-10
    assert out.n_vertices < 0.35 * sphere.n_vertices


def test_open_border_is_kept_by_the_boundary_term():
    cap = _read_off(DATA / "cap.off")
    border_before = _border_length(cap)
    out = _lt(cap, 0.5)
    # the boundary weight keeps the border close: its length changes far less than the mesh
    assert abs(_border_length(out) - border_before) / border_before < 0.01
    heavy = apply_attack("simplify_lindstrom_turk", cap, seed=0, edges_removed=0.5, boundary_weight=0.0)
    assert abs(_border_length(heavy) - border_before) > abs(_border_length(out) - border_before)


def _border_length(mesh: Mesh) -> float:
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    e = tm.edges_sorted
    _, idx, counts = np.unique(e, axis=0, return_index=True, return_counts=True)
    b = e[idx[counts == 1]]
    return float(np.linalg.norm(mesh.vertices[b[:, 0]] - mesh.vertices[b[:, 1]], axis=1).sum())


# -- the stop rule, topology, determinism --------------------------------------------------------

@pytest.mark.parametrize("share", [0.1, 0.5, 0.9])
def test_closed_mesh_ends_just_below_the_target(sphere, share):
    e0 = _n_edges(sphere)
    target = int(round((1 - share) * e0))
    out = _lt(sphere, share)
    assert _n_edges(out) == _closed_edge_count(e0, target)
    assert target - 3 <= _n_edges(out) < target


@pytest.mark.parametrize("closed", [True, False])
def test_result_is_a_manifold_of_the_same_topology(sphere, closed):
    mesh = sphere if closed else _read_off(DATA / "cap.off")
    out = _lt(mesh, 0.8)
    build_halfedges(out.faces, out.n_vertices)  # raises on a non-manifold edge or vertex
    tm = trimesh.Trimesh(out.vertices, out.faces, process=False)
    assert tm.is_winding_consistent
    assert tm.is_watertight == closed
    chi = mesh.n_vertices - _n_edges(mesh) + mesh.n_faces
    assert out.n_vertices - _n_edges(out) + out.n_faces == chi  # the link condition keeps it


def test_deterministic_and_order_kept(sphere):
    a, b = _lt(sphere, 0.5), _lt(sphere, 0.5)
    assert a.vertices.tobytes() == b.vertices.tobytes() and a.faces.tobytes() == b.faces.tobytes()
    assert _lt(sphere, 0.0) is sphere


def test_minimal_and_broken_meshes_are_refused():
    tet = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]),
               np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]), "tet")
    with pytest.raises(MeshError, match="cannot simplify below 3 edges"):
        _lt(tet, 0.5)
    octa = trimesh.creation.box()  # 8 vertices, 18 edges; a target of 3 edges is unreachable
    with pytest.raises(MeshError, match="cannot simplify"):
        _lt(Mesh(octa.vertices, octa.faces, "box"), 0.9)
    flipped = tet.faces.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(MeshError, match="oriented inconsistently"):
        _lt(Mesh(tet.vertices, flipped, "flipped"), 0.5)
    fin = np.vstack([tet.faces, [[0, 1, 4]]])  # a third face on edge 0-1
    with pytest.raises(MeshError, match="more than two faces"):
        _lt(Mesh(np.vstack([tet.vertices, [[0.5, -1, 0]]]), fin, "fin"), 0.5)
    bowtie = np.vstack([tet.vertices, -tet.vertices[1:]])  # two tetrahedra sharing vertex 0
    faces = np.vstack([tet.faces, np.array([0, 4, 5, 6])[tet.faces]])
    with pytest.raises(MeshError, match="separate fans"):
        collapse_to_edge_count(bowtie, faces, 3)


# -- CGAL 5.5 edge_collapse with LindstromTurk_cost / LindstromTurk_placement ------------------

def _input(name: str) -> Mesh:
    if name == "cap":
        return _read_off(DATA / "cap.off")
    if name == "pymeshlab_bunny":
        return load_mesh_as_given("pymeshlab:bunny")
    if name == "venus":
        from watermark.mesh import load_mesh

        return load_mesh(shared_path("models", "venus_jigsaw_remesh_14303v_28602f.stl"))
    return load_mesh_as_given(shared_path("models", "bunny_holefilled_34835v_69666f_pmpdata.off"))


@pytest.mark.parametrize("row", _cgal_rows(), ids=lambda r: f"{r['mesh']}-{r['edges_removed']}")
@pytest.mark.slow
def test_same_edge_count_as_cgal(row):
    mesh = _input(row["mesh"])
    assert _n_edges(mesh) == int(row["initial_edges"])
    out = _lt(mesh, float(row["edges_removed"]))
    assert int(round((1 - float(row["edges_removed"])) * _n_edges(mesh))) == int(row["target"])
    assert _n_edges(out) == int(row["cgal_final_edges"])
    stored = DATA / row["cgal_file"] if row["cgal_file"] else None
    if stored is not None:
        cgal = _read_off(stored)
        d = surface_distance(cgal, out)
        assert d["hausdorff"] < 1e-3  # the bound: 0.1 % of the diagonal
        # measured: the same vertices to the last bit and the same triangles
        assert np.array_equal(np.unique(cgal.vertices, axis=0), np.unique(out.vertices, axis=0))
        tri = {tuple(sorted(map(tuple, cgal.vertices[t]))) for t in cgal.faces}
        assert tri == {tuple(sorted(map(tuple, out.vertices[t]))) for t in out.faces}
