"""Subdivision attacks: midpoint and Loop (pymeshlab), Kobbelt's √3 (numpy), and the CGAL 3.x
rules of the Wang 2010 benchmark's tool (numpy; numba for √3's sequential relaxation).

Wang 2010 applies one iteration of each with CGAL: MEPP v1 ``Various_Processing_Component.cpp``
(MEPP-team/MEPP e48ca42) lines 376-397 call ``Subdivision_method_3::Loop_subdivision``,
``Sqrt3_subdivision`` and ``PTQ`` with ``Linear_mask_3``. The CGAL of the benchmark's time (3.x)
defines those rules in ``include/CGAL/Subdivision_mask_3.h`` and ``Subdivision_method_impl_3.h``
(read at tag CGAL-3.5 of CGAL/releases; the same in 3.2-4.4 for Loop, 3.2-4.10 for √3).
"""
from __future__ import annotations

import numpy as np

from watermark.errors import MeshError
from watermark.mesh import Mesh
from watermark.mesh_arrays import repeated_corner
from watermark.params import Param

from ._pymeshlab import run_filter
from .registry import attack

_ITERATIONS = Param("iterations", "int", 1, "subdivision steps (benchmark: 1)", unit="count", low=1, high=6)


def _all_edges_split():
    import pymeshlab

    return pymeshlab.PercentageValue(0)


@attack("subdivide_midpoint", params=(_ITERATIONS,), family="subdivision")
def subdivide_midpoint(mesh: Mesh, rng, iterations) -> Mesh:
    """Midpoint subdivision: every edge split at its middle, nothing moves (pymeshlab).

    1 → 4 triangles, a new vertex at the middle of every edge, nothing
    moves), pymeshlab ``meshing_surface_subdivision_midpoint`` with ``threshold=PercentageValue(0)``
    so that every edge is split (pymeshlab's default leaves edges shorter than 1 % of the diagonal
    whole). Same surface as the input; the input's vertices come first, unchanged. Wang 2010
    (CGAL PTQ with the linear mask) defines the same surface. Reproduces the midpoint1 reference
    pairs bit for bit.
    """
    return run_filter(mesh, "meshing_surface_subdivision_midpoint", iterations=iterations,
                      threshold=_all_edges_split())


#: CGAL 3.x ``Loop_mask_3::vertex_node``: the angle step it divides by n (6.283, not 2π).
CGAL3_TWO_PI = 6.283


def cgal3_loop_weight(valence: np.ndarray) -> np.ndarray:
    """CGAL 3.x's weight of the neighbours' mean, C_n = 5/8 − √(3 + 2 cos(6.283/n)) / 64.

    Loop's own weight (CGAL ≥ 4.5) squares the bracket: 5/8 − (3 + 2 cos(2π/n))² / 64. CGAL 3.x
    takes its square root, so C_n ≈ 0.59-0.60 for every n (Loop: 0.56 at n = 3, 0.42 at 5,
    0.32 at 8); valence 6 has its own branch (3/8, Loop's value) in both.
    """
    n = np.maximum(valence, 1).astype(np.float64)
    return 5.0 / 8.0 - np.sqrt(3.0 + 2.0 * np.cos(CGAL3_TWO_PI / n)) / 64.0


def loop_cgal3_step(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One CGAL 3.x Loop step (``PTQ_1step`` with ``Loop_mask_3``) on arrays.

    Returns (n + e) vertices (the old ones moved, then one edge point per undirected edge in the
    order of :attr:`Mesh.edges_unique`) and 4m faces (per old face (a, b, c) with edge points
    ab, bc, ca: (a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)). See :func:`subdivide_loop`.
    """
    n, m = len(vertices), len(faces)
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    c = faces[:, [2, 0, 1]].ravel()  # the corner opposite half-edge a -> b in its face
    if repeated_corner(faces).any():
        raise MeshError("subdivide_loop rule cgal3: a face repeats a vertex; CGAL's Polyhedron_3 cannot hold this mesh")
    if np.unique(a * n + b).size < 3 * m:
        raise MeshError("subdivide_loop rule cgal3: a directed edge is used twice (inconsistent "
                        "orientation or a non-manifold edge); CGAL's Polyhedron_3 cannot hold this mesh")
    ukey, inv, count = np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_inverse=True, return_counts=True)
    inv = inv.ravel()
    e0, e1 = ukey // n, ukey % n
    on_border = count == 1  # per undirected edge; count 2 = interior (count > 2 was caught above)

    # edge rule (Loop_mask_3::edge_node): (3 (p1 + p2) + f1 + f2) / 8; border: the midpoint
    opp = np.stack([np.bincount(inv, weights=vertices[c, k], minlength=len(ukey)) for k in range(3)], axis=1)
    ends = vertices[e0] + vertices[e1]
    edge_pts = np.where(on_border[:, None], ends / 2, (3 * ends + opp) / 8)

    # vertex rule (vertex_node): n = 6: (10 S + R) / 16, else (Sw S + R) / W, Sw = n (1 − C_n) / C_n,
    # W = n / C_n, i.e. (1 − C_n) S + C_n · mean(R); R = sum of the n neighbours
    valence = np.bincount(np.r_[e0, e1], minlength=n)
    nb = np.r_[e1, e0]
    r = np.stack([np.bincount(np.r_[e0, e1], weights=vertices[nb, k], minlength=n) for k in range(3)], axis=1)
    nv = np.maximum(valence, 1).astype(np.float64)[:, None]
    cn = cgal3_loop_weight(valence)[:, None]
    general = (nv * (1 - cn) / cn * vertices + r) / (nv / cn)
    new_v = np.where((valence == 6)[:, None], (10 * vertices + r) / 16, general)
    new_v[valence == 0] = vertices[valence == 0]

    # border rule (border_node, on every border edge's face half-edge a -> b): b moves to
    # (x + 6 b + a) / 8, x its other border neighbour (b -> x the next border half-edge)
    bh = on_border[inv]
    ba, bb = a[bh], b[bh]
    if len(bb) and np.bincount(bb, minlength=n).max() > 1:
        raise MeshError("subdivide_loop rule cgal3: a vertex lies on two border loops (non-manifold vertex); "
                        "CGAL's Polyhedron_3 cannot hold this mesh")
    nxt = np.full(n, -1, dtype=np.int64)
    nxt[ba] = bb
    new_v[bb] = (vertices[nxt[bb]] + 6 * vertices[bb] + vertices[ba]) / 8

    mid = (n + inv).reshape(m, 3)  # edge points of (v0 v1), (v1 v2), (v2 v0) of every face
    f0, f1, f2 = faces[:, 0], faces[:, 1], faces[:, 2]
    m01, m12, m20 = mid[:, 0], mid[:, 1], mid[:, 2]
    new_f = np.stack([np.c_[f0, m01, m20], np.c_[f1, m12, m01], np.c_[f2, m20, m12], np.c_[m01, m12, m20]], axis=1)
    return np.vstack([new_v, edge_pts]), new_f.reshape(4 * m, 3)


@attack(
    "subdivide_loop",
    params=(
        _ITERATIONS,
        Param("rule", "str", "loop", "loop: Loop's weights (pymeshlab); cgal3: CGAL 3.x Loop_mask_3, the "
              "Wang 2010 tool's", choices=("loop", "cgal3")),
    ),
    family="subdivision",
)
def subdivide_loop(mesh: Mesh, rng, iterations, rule) -> Mesh:
    """Loop subdivision, every edge split: Loop's weights (pymeshlab) or CGAL 3.x's mask (numpy).

    ``rule: loop`` (default): pymeshlab ``meshing_surface_subdivision_loop`` with Loop's original
    weights (``loopweight='Loop'``: an old vertex of valence n moves to (1 − nβ)v + β Σ neighbours,
    β = (5/8 − (3/8 + cos(2π/n)/4)²)/n; an edge point is 3/8 (a + b) + 1/8 (c + d)) and
    ``threshold=PercentageValue(0)`` so that every edge is split. Boundary rules are vcg's.

    ``rule: cgal3``: the benchmark's tool (MEPP v1 ``Various_Processing_Component.cpp`` 376-379,
    ``Loop_subdivision(*pMesh, depth)``) on the CGAL of its time: CGAL 3.5
    ``Subdivision_mask_3.h`` ``Loop_mask_3`` (lines 195-264; C_n at 242) inside
    ``Subdivision_method_impl_3.h`` ``PTQ_1step`` (169-272; the points buffered at 220-231).
    Interior vertex: valence 6 → (10 S + Σ R)/16; otherwise (1 − C_n) S + C_n · mean(R) with
    C_n = 5/8 − √(3 + 2 cos(6.283/n))/64 (the same in CGAL 3.2-4.4; 4.5 changed it to Loop's
    squared bracket and 2π). Interior edge: (3 (a + b) + c + d)/8. Border edge: its
    midpoint; border vertex (PTQ_1step lets ``border_node`` replace ``vertex_node``): (x + 6 v + y)/8,
    x, y its two border neighbours. Old positions throughout (buffered, as CGAL does). Needs an
    oriented 2-manifold (CGAL's Polyhedron_3 cannot hold anything else): other input is a MeshError.
    Output: old vertices, then the edge points in :attr:`Mesh.edges_unique` order (CGAL's vertex
    order differs; the positions are the same up to rounding, checked against CGAL 3.5 in the tests).
    """
    if rule == "cgal3":
        v, f = mesh.vertices, mesh.faces
        for _ in range(iterations):
            v, f = loop_cgal3_step(v, f)
        return Mesh(v, f, mesh.name)
    return run_filter(mesh, "meshing_surface_subdivision_loop", loopweight="Loop", iterations=iterations,
                      threshold=_all_edges_split())


def kobbelt_alpha(valence: np.ndarray) -> np.ndarray:
    """Kobbelt's √3 relaxation weight α_n = (4 − 2 cos(2π/n)) / 9."""
    n = np.maximum(valence, 1)
    return (4.0 - 2.0 * np.cos(2.0 * np.pi / n)) / 9.0


try:  # the sequential relaxation of relax: in_place; numba is a dependency
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None


def _relax_in_place_py(x, indptr, indices, two_pi):
    # Gauss-Seidel order of CGAL 3.x Sqrt3_1step: vertex i reads its neighbours' current positions
    # (those before i in storage order have already moved), then is overwritten; Sqrt3_mask_3's
    # arithmetic: (1 − a) S, plus (a / n) p for each neighbour p in turn
    for i in range(x.shape[0]):
        lo, hi = indptr[i], indptr[i + 1]
        n = hi - lo
        if n == 0:
            continue
        a = (4.0 - 2.0 * np.cos(two_pi / n)) / 9.0
        w = a / n
        c0, c1, c2 = (1.0 - a) * x[i, 0], (1.0 - a) * x[i, 1], (1.0 - a) * x[i, 2]
        for k in range(lo, hi):
            j = indices[k]
            c0 += w * x[j, 0]
            c1 += w * x[j, 1]
            c2 += w * x[j, 2]
        x[i, 0], x[i, 1], x[i, 2] = c0, c1, c2


_relax_in_place = _relax_in_place_py if njit is None else njit(cache=True, nogil=True)(_relax_in_place_py)


def relax_in_place(vertices: np.ndarray, e0: np.ndarray, e1: np.ndarray) -> np.ndarray:
    """Kobbelt's √3 relaxation of every vertex in storage order, in place (CGAL 3.x): a new array.

    ``e0``, ``e1``: the undirected edges. Neighbours are walked in ascending index order (CGAL walks
    its circulator; the sum differs by rounding only).
    """
    n = len(vertices)
    ends, others = np.r_[e0, e1], np.r_[e1, e0]
    order = np.lexsort((others, ends))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ends, minlength=n), out=indptr[1:])
    x = np.array(vertices, dtype=np.float64, order="C", copy=True)
    _relax_in_place(x, indptr, np.ascontiguousarray(others[order], dtype=np.int64), 2.0 * np.pi)
    return x


def sqrt3_step(vertices: np.ndarray, faces: np.ndarray, relax: str = "simultaneous") -> tuple[np.ndarray, np.ndarray]:
    """One √3 step on arrays: (n + m) vertices, 3m faces. See :func:`subdivide_sqrt3`."""
    n, m = len(vertices), len(faces)
    # half-edges a -> b of face f, in corner order (0->1, 1->2, 2->0) of every face
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    he_face = np.repeat(np.arange(m), 3)
    key = a * n + b
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    uniq, counts = np.unique(sorted_key, return_counts=True)
    own_count = counts[np.searchsorted(uniq, key)]
    rkey = b * n + a
    pos = np.minimum(np.searchsorted(uniq, rkey), len(uniq) - 1)
    twin_count = np.where(uniq[pos] == rkey, counts[pos], 0)
    # an edge is flipped when it has exactly two faces with opposite orientations
    interior = (own_count == 1) & (twin_count == 1)
    twin_face = np.full(3 * m, -1, dtype=np.int64)
    twin_face[interior] = he_face[order[np.searchsorted(sorted_key, rkey[interior])]]

    # relax the old vertices (Kobbelt); vertices on an unflipped edge stay where they are
    # unique edges as 1-D keys lo * n + hi (the order of Mesh.edges_unique, no row-wise unique)
    ekey = np.unique(np.minimum(a, b) * n + np.maximum(a, b))
    e0, e1 = ekey // n, ekey % n
    if relax == "in_place":
        return _sqrt3_connect(relax_in_place(vertices, e0, e1), vertices, faces, a, b, interior, he_face, twin_face)
    valence = np.bincount(np.r_[e0, e1], minlength=n)
    ends, others = np.r_[e0, e1], np.r_[e1, e0]  # summed in np.add.at's order: the same floats
    nb_sum = np.stack([np.bincount(ends, weights=vertices[others, k], minlength=n) for k in range(3)], axis=1)
    alpha = kobbelt_alpha(valence)[:, None]
    relaxed = (1.0 - alpha) * vertices + alpha * nb_sum / np.maximum(valence, 1)[:, None]
    fixed = np.zeros(n, dtype=bool)
    fixed[a[~interior]] = True
    fixed[b[~interior]] = True
    fixed |= valence == 0
    relaxed[fixed] = vertices[fixed]
    return _sqrt3_connect(relaxed, vertices, faces, a, b, interior, he_face, twin_face)


def _sqrt3_connect(relaxed, vertices, faces, a, b, interior, he_face, twin_face):
    # face points from the old positions (CGAL computes them before relaxing), then the 1 -> 3
    # split with every interior edge flipped
    n = len(vertices)
    centroids = vertices[faces].mean(axis=1)
    mid_f = n + he_face
    mid_twin = n + twin_face
    new_faces = np.where(
        interior[:, None],
        np.c_[a, mid_twin, mid_f],  # the flipped edge: (a, centroid of the twin face, own centroid)
        np.c_[a, b, mid_f],  # an unflipped edge keeps its triangle with its own face's centroid
    )
    return np.vstack([relaxed, centroids]), new_faces


@attack(
    "subdivide_sqrt3",
    params=(
        _ITERATIONS,
        Param("relax", "str", "simultaneous", "simultaneous: Kobbelt's update from the old positions, border "
              "fixed; in_place: CGAL 3.x Sqrt3_1step (storage order, neighbours already moved, border "
              "relaxed too), the Wang 2010 tool's", choices=("simultaneous", "in_place")),
    ),
    family="subdivision",
)
def subdivide_sqrt3(mesh: Mesh, rng, iterations, relax) -> Mesh:
    """Kobbelt's √3 subdivision (numpy): face centroids, relaxed vertices, flipped edges.

    Kobbelt, SIGGRAPH 2000; no installed library has it. Per step,
    a new vertex at the centroid of every face (1 → 3 split, from the old positions); every old
    vertex of valence n moves to (1 − α_n) v + α_n · (mean of its neighbours),
    α_n = (4 − 2cos(2π/n))/9; every old edge shared by exactly two consistently oriented faces is
    flipped, so that it joins the two centroids. A closed mesh with V vertices and F faces becomes
    V + F vertices and 3F faces, consistently oriented. Output order: old vertices, then one
    centroid per face in face order.

    ``relax: simultaneous`` (default): every vertex from the old positions. Boundaries (and
    non-manifold or inconsistently oriented edges) deviate from Kobbelt, whose boundary rule splits
    boundary edges in three every other step: such an edge is not flipped (its face keeps the
    triangle edge + centroid) and its two endpoints are not relaxed. This is also Debian's CGAL
    5.5 ``Sqrt3_subdivision`` on a single step (its border refinement runs on odd steps only).

    ``relax: in_place``: the benchmark's tool (MEPP v1 ``Various_Processing_Component.cpp``
    386-389, ``Sqrt3_subdivision(*pMesh, depth)``) on CGAL 3.5: ``Subdivision_method_impl_3.h``
    ``Sqrt3_1step`` (490-563) computes the face points first (532), then calls
    ``Sqrt3_mask_3::vertex_node`` (``Subdivision_mask_3.h`` 359-372) on each vertex in storage order
    writing straight into the vertex (538): a vertex uses the neighbours before it already moved
    (Gauss-Seidel, numba loop). That mask has no border rule and the loop no border test, so border
    vertices are relaxed like the others, over all their neighbours; border edges are not flipped
    (554). With ``iterations`` > 2 CGAL's storage order of the new vertices (its face order after a
    step) is not reproduced.
    """
    v, f = mesh.vertices, mesh.faces
    for _ in range(iterations):
        v, f = sqrt3_step(v, f, relax)
    return Mesh(v, f, mesh.name)
