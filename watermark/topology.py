"""Ring neighbourhoods and per-vertex local geometry with scipy.sparse (Sec. 2.2, 2.3).

Definitions (``docs/method.md``):
- k-ring of v_i: the vertices at most k edges from v_i (Eq. 3), v_i included.
- 1-ring faces of v_i: the faces that have v_i as a corner (white patch of Fig. 1).
- 2-ring faces of v_i: the faces that have a corner in the closed 1-ring (white and grey patches of
  Fig. 1); all their corners lie in the 2-ring.

Speed (``docs/performance.md``): the neighbourhood matrices are boolean products (scipy's bool
sparse product ORs, so no count can overflow and no ``astype`` pass is needed) whose column
indices are put in order by a transpose (``tocsc``, a linear counting pass) instead of a per-row
sort. They are cached on the :class:`Mesh` (``ring_matrix`` by ``k``, ``two_ring_faces`` once):
the region search and the exclusion of Sec. 2.2 both use the 2-ring, and every embedding on the
same original (keys, method settings) reuses them, and so do the per-vertex sums over the 2-ring
faces that ``local_area`` and ``normal_deviation`` share (one product for both). The returned
matrices are shared: read them, never modify them in place (their arrays are read-only);
``clear_cache`` frees them. Every result is bit for bit the one of the plain formulas (same
entries, same order of summation), except that the old int8 products could wrap around to 0 and
drop an entry at a vertex of valence 255 or more.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .mesh import Mesh

from .mesh_arrays import cross_rows, unit_rows

#: key of the per-mesh cache in the Mesh's ``__dict__`` (where ``functools.cached_property`` keeps its values)
_CACHE = "_topology_cache"


def cached(mesh: Mesh, key, build, freeze=None):
    """``build()`` once per ``mesh`` and ``key``, kept on the mesh (dropped with it, and not pickled:
    ``Mesh.__reduce__``); ``freeze`` marks the value read-only (default: a canonical CSR matrix)."""
    cache = mesh.__dict__.setdefault(_CACHE, {})
    if key not in cache:
        cache[key] = (freeze or _frozen)(build())
    return cache[key]


def clear_cache(mesh: Mesh, keys=None) -> None:
    """Drop what is ``cached`` on ``mesh``: everything (the neighbourhood matrices, about 0.3 GB per
    million vertices; the Metro samples and search structures of ``bench.metrics.distance``), or
    only the entries whose key ``keys(key)`` holds for."""
    if keys is None:
        mesh.__dict__.pop(_CACHE, None)
        return
    cache = mesh.__dict__.get(_CACHE, {})
    for key in [k for k in cache if keys(k)]:
        del cache[key]


def _frozen(m: sp.csr_matrix) -> sp.csr_matrix:
    """Mark a canonical CSR as such (no later O(nnz) check) and make its arrays read-only."""
    m.has_sorted_indices = True
    m.has_canonical_format = True
    for a in (m.data, m.indices, m.indptr):
        a.setflags(write=False)
    return m


def _sorted_symmetric(c: sp.csr_matrix) -> sp.csr_matrix:
    """``c`` (structurally symmetric, unsorted columns) with sorted columns, by one transpose.

    ``c.tocsc()`` lists every column's rows in increasing order; for a symmetric matrix its
    arrays are the CSR of ``c`` itself.
    """
    t = c.tocsc()
    return sp.csr_matrix((t.data, t.indices, t.indptr), shape=c.shape, copy=False)


def ring_matrix(mesh: Mesh, k: int) -> sp.csr_matrix:
    """(n, n) boolean CSR: entry (i, j) set when j is at most k edges from i (diagonal included).

    Sorted column indices; cached on the mesh by ``k``.
    """
    k = max(int(k), 0)
    return cached(mesh, ("ring", k), lambda: _ring_matrix(mesh, k))


def _ring_matrix(mesh: Mesh, k: int) -> sp.csr_matrix:
    n = mesh.n_vertices
    eye = sp.identity(n, dtype=bool, format="csr")
    if k == 0:
        return eye
    if k == 1:
        r = (mesh.vertex_adjacency.astype(bool) + eye).tocsr()  # sum of canonical CSRs: sorted
        r.sort_indices()
        return r
    # (k-1)-ring times closed 1-ring, as an OR product; every power of A + I is symmetric
    return _sorted_symmetric(ring_matrix(mesh, k - 1) @ ring_matrix(mesh, 1))


def two_ring_faces(mesh: Mesh) -> sp.csr_matrix:
    """(n, m) boolean CSR: the 2-ring faces of each vertex (faces with a corner in the closed 1-ring).

    Sorted face indices; cached on the mesh.
    """
    return cached(mesh, "two_ring_faces", lambda: _two_ring_faces(mesh))


def _two_ring_faces(mesh: Mesh) -> sp.csr_matrix:
    # (m, n) = incidence^T @ closed 1-ring: row f holds the vertices whose 1-ring touches face f;
    # its CSC arrays are the (n, m) CSR of the 2-ring faces with each row's faces in order
    face_vertex = mesh.vertex_face_incidence.T.tocsr().astype(bool)
    t = (face_vertex @ ring_matrix(mesh, 1)).tocsc()
    return sp.csr_matrix((t.data, t.indices, t.indptr), shape=(mesh.n_vertices, mesh.n_faces), copy=False)


def _as_float(m: sp.spmatrix) -> sp.csr_matrix:
    """``m.astype(float64)`` as CSR: the same stored entries in the same order (so every product
    sums in the same order, bit for bit), sharing the index arrays instead of copying them."""
    m = m.tocsr()
    if not m.has_canonical_format:  # what astype does first (scipy sums duplicates in place)
        m = m.copy()
        m.sum_duplicates()
    out = sp.csr_matrix((m.data.astype(np.float64), m.indices, m.indptr), shape=m.shape, copy=False)
    out.has_sorted_indices = True
    out.has_canonical_format = True
    return out


def _row_counts(f: sp.csr_matrix) -> np.ndarray:
    """``f.sum(axis=1)`` as a flat float array; the stored-entry count when every entry is 1 (exact)."""
    if (f.data == 1.0).all():
        return np.diff(f.indptr).astype(np.float64)
    return np.asarray(f.sum(axis=1)).ravel()


def mean_normal(face_sets: sp.csr_matrix, face_normals: np.ndarray) -> np.ndarray:
    """Unit mean of the unit face normals over each row's face set (zero vector when it vanishes)."""
    return unit_rows(_as_float(face_sets) @ face_normals)


def _two_ring_sums(mesh: Mesh) -> dict:
    """Per vertex, over its 2-ring faces: sum of the unit normals, sum of the areas, face count.

    One product of the float 2-ring face matrix with the (m, 4) block [normals | areas]: each
    column is summed in the row's face order, exactly as the separate products of ``mean_normal``
    and ``local_area`` (the entries are 1.0, so every step is the same rounded addition).
    Cached on the mesh: ``local_area`` and ``normal_deviation`` share it.
    """
    def build():
        f = _as_float(two_ring_faces(mesh))
        x = np.empty((mesh.n_faces, 4))
        x[:, :3] = mesh.face_normals
        x[:, 3] = mesh.face_areas
        s = f @ x
        sums = {"normal": np.ascontiguousarray(s[:, :3]), "area": np.ascontiguousarray(s[:, 3]),
                "count": _row_counts(f)}
        for a in sums.values():
            a.setflags(write=False)
        return sums

    return cached(mesh, "two_ring_sums", build, freeze=lambda d: d)


def local_area(mesh: Mesh) -> np.ndarray:
    """S_i of Eq. 4: mean area of the 2-ring faces of v_i (Eq. 5 read as the triangle area)."""
    sums = _two_ring_sums(mesh)
    total, count = sums["area"], sums["count"]
    return np.divide(total, count, out=np.zeros_like(total), where=count > 0)


def normal_deviation(mesh: Mesh) -> np.ndarray:
    """sin(beta_i) of Sec. 2.3: sine of the angle between N1 (1-ring faces) and N2 (2-ring faces).

    N1 and N2 are means of unit face normals. Where either mean vanishes the value is 0.
    """
    n1 = mean_normal(mesh.vertex_face_incidence, mesh.face_normals)
    n2 = unit_rows(_two_ring_sums(mesh)["normal"])
    s = np.linalg.norm(cross_rows(n1, n2), axis=1)
    return np.clip(s, 0.0, 1.0)


def ring_mean(mesh: Mesh, k: int, values: np.ndarray) -> np.ndarray:
    """Mean of ``values`` over each vertex's k-ring: ``(R @ values) / R.sum(axis=1)`` with
    ``R = ring_matrix(mesh, k).astype(float)``, bit for bit, without copying R's index arrays."""
    r = _as_float(ring_matrix(mesh, k))
    return (r @ values) / _row_counts(r)
