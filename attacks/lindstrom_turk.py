"""Lindstrom-Turk edge-collapse simplification, as the Wang et al. 2010 benchmark's tool runs it.

The tool (MEPP v1, ``src/components/Tools/Various_Processing/src/Various_Processing_Component.cpp``
lines 404-432, by the benchmark's first author) calls CGAL's
``Surface_mesh_simplification::edge_collapse(surface, Count_stop_predicate(targetEdgeNum), ...)``
with no cost or placement policy, so CGAL's defaults apply: ``LindstromTurk_cost`` and
``LindstromTurk_placement`` with ``LindstromTurk_params`` (volume weight 1/2, boundary weight 1/2,
shape weight 0). The target is the dialog's "Target edge number" (an absolute count,
``dialSettings_Various_Processing_Simplification.ui``); the collapse stops at the first popped
edge when fewer than that many edges remain.

Algorithm (Lindstrom & Turk 1998, "Fast and memory efficient polygonal simplification"; 1999,
"Evaluation of memoryless simplification"), as CGAL 5.5 implements it:

- Placement: the new point x solves three linear constraints taken in order while each is more
  than 1 degree from the span of those before (alpha-compatibility): boundary preservation
  (when the edge's vertices touch the border), volume preservation (sum of the star's triangle
  normals: the volume swept stays zero), then the minimiser of the boundary and volume
  optimisation energy (volume weight x sum of squared swept tetrahedron volumes + 9 x boundary
  weight x |e|^2 x swept border areas), then triangle-shape optimisation (sum of squared
  distances to the link). Fewer than three constraints or a singular system: no placement, the
  edge is not collapsed.
- Cost: volume weight x sum (N.x - L)^2 / 36 + boundary weight x |e|^2 x sum |v x (t - x)|^2 / 4
  (+ shape weight x |e|^4 x sum |x - k|^2, weight 0 in the tool).
- Collapse order: cheapest first; costs of every edge around the kept vertex's neighbours are
  recomputed after each collapse ("memoryless": from the current mesh, not from quadrics).
- A collapse is refused when it breaks the link condition or the other topological tests, or
  folds a triangle (two neighbouring triangles of the result within 1 degree of back to back,
  or an area ratio above 1e8). Details in ``attacks/_lt_queue.py`` and ``_lt_kernels.py``.

Deviations (``docs/attacks.md``): exact cost ties are broken by the smaller edge id, CGAL's by
heap position; a target that cannot be reached (no edge left that passes the tests) is an
error here, while CGAL returns the mesh as far as it got; the input must be an oriented
2-manifold (CGAL's precondition), checked here with a one-line error.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from watermark.errors import MeshError

from ._lt_kernels import EO, FC, NX, PV, TO, TW, _JIT
from ._lt_queue import simplify_loop

#: CGAL's ``LindstromTurk_params()`` (``internal/LindstromTurk_params.h``): volume, boundary, shape.
CGAL_WEIGHTS = (0.5, 0.5, 0.0)


@njit(**_JIT)
def _first_pinched_vertex(vh, T, out_degree):
    """The first vertex whose outgoing half-edges do not form one cycle (a pinched fan), or -1."""
    for v in range(vh.shape[0]):
        start = vh[v]
        if start < 0:
            continue
        x = start
        k = 0
        while True:
            k += 1
            x = T[T[x, PV], TW]
            if x == start or k > out_degree[v]:
                break
        if k != out_degree[v]:
            return v
    return -1


def build_halfedges(faces: np.ndarray, n_vertices: int, where: str = "mesh") -> dict:
    """Half-edge arrays of a triangle mesh (oriented 2-manifold with or without border).

    Half-edge 3f + k runs from ``faces[f, k]`` to ``faces[f, (k + 1) % 3]``; border half-edges
    follow, one per border edge (face -1, linked along their hole). Edges are numbered in the
    order they first appear in the face list, and an edge's primary half-edge (v0 -> v1, v1 kept
    by its collapse) is the one of its first face; with this numbering the results equal those
    of CGAL's ``Polyhedron_3`` read from the same OFF (``tests/data/cgal_lindstrom_turk``).
    """
    F = np.ascontiguousarray(faces, dtype=np.int64)
    n_f = F.shape[0]
    if n_f == 0:
        raise MeshError(f"{where}: no faces to simplify")
    if (F[:, 0] == F[:, 1]).any() or (F[:, 1] == F[:, 2]).any() or (F[:, 2] == F[:, 0]).any():
        raise MeshError(f"{where}: a face repeats a vertex; the edge collapse needs proper triangles")
    src = F.ravel()
    dst = F[:, [1, 2, 0]].ravel()
    n_i = 3 * n_f
    ids = np.arange(n_i, dtype=np.int64)
    lo, hi = np.minimum(src, dst), np.maximum(src, dst)
    key = lo * n_vertices + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    sizes = np.diff(np.r_[starts, n_i])
    if (sizes > 2).any():
        g = starts[np.argmax(sizes > 2)]
        a = order[g]
        raise MeshError(f"{where}: edge {src[a]}-{dst[a]} has more than two faces (not a 2-manifold)")
    pairs = starts[sizes == 2]
    a, b = order[pairs], order[pairs + 1]
    same = src[a] == src[b]
    if same.any():
        k = a[np.argmax(same)]
        raise MeshError(f"{where}: the faces on edge {src[k]}-{dst[k]} are oriented inconsistently")
    single = order[starts[sizes == 1]]
    single.sort()
    n_b = single.shape[0]
    n_h = n_i + n_b
    border = np.arange(n_i, n_h, dtype=np.int64)
    tw = np.empty(n_h, np.int64)
    tw[a], tw[b] = b, a
    tw[single], tw[border] = border, single
    to = np.empty(n_h, np.int64)
    to[:n_i] = dst
    to[border] = src[single]
    fc = np.full(n_h, -1, np.int64)
    fc[:n_i] = ids // 3
    nxt = np.empty(n_h, np.int64)
    prv = np.empty(n_h, np.int64)
    nxt[:n_i] = 3 * (ids // 3) + (ids + 1) % 3
    prv[:n_i] = 3 * (ids // 3) + (ids + 2) % 3
    if n_b:
        b_src = dst[single]  # a border half-edge runs against its face's half-edge
        if np.bincount(b_src, minlength=n_vertices).max() > 1:
            v = int(np.flatnonzero(np.bincount(b_src, minlength=n_vertices) > 1)[0])
            raise MeshError(f"{where}: vertex {v} joins two separate border fans (not a 2-manifold)")
        border_out = np.full(n_vertices, -1, np.int64)
        border_out[b_src] = border
        nxt[border] = border_out[to[border]]
        prv[nxt[border]] = border
    primary = np.sort(np.r_[a, single])  # the earlier half-edge of each edge, in face order
    eo = np.empty(n_h, np.int64)
    eo[primary] = np.arange(primary.shape[0])
    eo[tw[primary]] = eo[primary]
    vh = np.full(n_vertices, -1, np.int64)
    first_v, first_h = np.unique(src, return_index=True)
    vh[first_v] = first_h  # the first half-edge leaving each vertex
    out_degree = np.bincount(src, minlength=n_vertices) + (np.bincount(dst[single], minlength=n_vertices) if n_b else 0)
    T = np.empty((n_h, 6), np.int32)
    T[:, TO], T[:, NX], T[:, PV], T[:, TW], T[:, FC], T[:, EO] = to, nxt, prv, tw, fc, eo
    v = _first_pinched_vertex(vh, T, out_degree)
    if v >= 0:
        raise MeshError(f"{where}: vertex {v} joins separate fans of faces (not a 2-manifold)")
    return dict(T=T, eh=primary.astype(np.int64), vh=vh, n_border=int(n_b))


def collapse_to_edge_count(vertices: np.ndarray, faces: np.ndarray, target: int,
                           weights: tuple[float, float, float] = CGAL_WEIGHTS, where: str = "mesh"):
    """Collapse edges (Lindstrom-Turk) until fewer than ``target`` edges remain.

    Returns (vertices, faces, edges_left): survivors in their input order, faces in input order
    with their corners renamed (orientation kept). Raises MeshError when no collapsible edge is
    left before the target.
    """
    he = build_halfedges(faces, vertices.shape[0], where)
    P = np.array(vertices, dtype=np.float64, order="C")
    F = np.array(faces, dtype=np.int64, order="C")
    n_e = he["eh"].shape[0]
    wv, wb, ws = (float(w) for w in weights)
    count, v_alive, f_alive, reached = simplify_loop(
        P, F, he["T"], he["eh"], he["vh"],
        int(target), he["n_border"] > 0, wv, wb, ws)
    if not reached:
        raise MeshError(
            f"{where}: cannot simplify below {target} edges: {n_e - count} of {n_e} edges removed, then no edge "
            "passes the link condition, the topological tests and the fold test (a minimal mesh such as a "
            "tetrahedron cannot be collapsed)")
    used = np.zeros_like(v_alive)
    F = F[f_alive]
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    return P[used], remap[F], int(count)
