"""One mesh prepared for MSDM2: connectivity, per-edge quantities, neighbourhoods, curvature.

``PreparedMesh`` holds what MEPP2's halfedge structure gives (``bench.metrics.msdm2`` documents
the steps): the edges with their lengths, directions and dihedral sines, the "geodesic"
neighbourhood traversal (a vertex is entered from an entered vertex along an outward edge inside
the ball; edges leaving the ball are clipped at the sphere), and the normal-cycle curvature
``C = (|kmax| + |kmin|) / 2`` at any radius, kept per radius.
"""
from __future__ import annotations

import math

import numpy as np

from .mepp2_surface import mepp2_surface
from .msdm2_kernels import curvature_tensors, visit_order

#: The neighbourhood passes run compiled (``bench.metrics.msdm2_kernels``: one centre at a time,
#: flat memory); False runs the numpy passes over chunks of centres below, the same floats
#: (``tests/test_msdm2.py`` compares them).
COMPILED = True


#: Upper bound on the number of (centre, vertex) slots a traversal chunk may address densely
#: (one byte each): bounds the memory of the neighbourhood searches.
DENSE_SLOTS = 1 << 24


def max_bbox_side(v: np.ndarray) -> float:
    ext = v.max(axis=0) - v.min(axis=0)
    return float(max(ext[0], ext[1], ext[2]))


def row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of two (k, 3) arrays."""
    return np.einsum("ij,ij->i", a, b)


def _safe_asin(s: np.ndarray) -> np.ndarray:
    return np.arcsin(np.clip(s, -1.0, 1.0))


class _Topology:
    """What of a ``PreparedMesh`` depends on the faces alone: MEPP2's reader (``mepp2_surface``:
    the faces it keeps, the vertex copies it adds), the unique edges ``eu < ev`` with the face on
    each side (``fa``: of halfedge eu->ev, ``fb``: of ev->eu; -1 if absent), which edges are
    interior, and the vertex -> (neighbour, edge) adjacency (CSR, ``slot_from`` the vertex of
    each slot)."""

    def __init__(self, given_f: np.ndarray, n_given: int):
        self.given_f = given_f
        _, f, self.copied_from = mepp2_surface(np.zeros((n_given, 3)), given_f)
        self.f = f
        n = n_given + len(self.copied_from)
        # halfedges i->j of face k
        hs = f.ravel()
        hd = f[:, [1, 2, 0]].ravel()
        hf = np.repeat(np.arange(len(f)), 3)
        lo, hi = np.minimum(hs, hd), np.maximum(hs, hd)
        ukey = lo * n + hi
        ekey, inv, cnt = np.unique(ukey, return_inverse=True, return_counts=True)
        ne = len(ekey)
        self.eu, self.ev = eu, ev = ekey // n, ekey % n  # eu < ev
        fwd = hs < hd
        self.fa = np.full(ne, -1, dtype=np.int64)
        self.fb = np.full(ne, -1, dtype=np.int64)
        self.fa[inv[fwd]] = hf[fwd]
        self.fb[inv[~fwd]] = hf[~fwd]
        nfwd = np.bincount(inv[fwd], minlength=ne)
        # an edge is interior (carries a dihedral angle) iff it has exactly one halfedge each way;
        # borders, and the non-manifold or inconsistently oriented edges a halfedge structure
        # could not hold, contribute nothing
        self.interior = (cnt == 2) & (nfwd == 1)
        rows = np.concatenate([eu, ev])
        cols = np.concatenate([ev, eu])
        eids = np.concatenate([np.arange(ne), np.arange(ne)])
        order = np.argsort(rows, kind="stable")
        self.nbr = cols[order].astype(np.int64)
        self.nbr_edge = eids[order].astype(np.int64)
        self.slot_from = rows[order]
        self.indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=self.indptr[1:])


class PreparedMesh:
    """Connectivity and per-edge quantities of one mesh (what MEPP2's halfedge structure gives)."""

    def __init__(self, v, f, like: "PreparedMesh | None" = None):
        """``like``: a prepared mesh whose given faces may equal ``f`` (an attacked copy that moved
        only vertices); its connectivity (MEPP2's reader, edges, adjacency) is then reused, the
        same arrays that would be computed from ``f`` again."""
        v = np.ascontiguousarray(v, dtype=np.float64)
        f = np.ascontiguousarray(f, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError("expected vertices (n, 3) and triangle faces (m, 3)")
        if len(f) == 0 or len(v) == 0:
            raise ValueError("empty mesh")
        if f.min() < 0 or f.max() >= len(v):
            raise ValueError("face index out of range")
        if not np.isfinite(v).all():
            raise ValueError("NaN or infinite vertex coordinates")
        self.n_given = len(v)
        if like is not None and like.n_given == len(v) and np.array_equal(like.given_f, f):
            self.topology = like.topology
        else:
            self.topology = _Topology(f, len(v))
        self.given_f = self.topology.given_f
        t = self.topology
        # the mesh MEPP2 would build from these arrays: copies of the vertices its reader
        # duplicates are appended (and iterated over); local values are returned for the given ones
        self.copied_from = t.copied_from
        v = np.concatenate([v, v[t.copied_from]]) if len(t.copied_from) else v
        f = t.f
        self.v = v
        self.f = f
        self.n = len(v)
        self.maxdim = max_bbox_side(v)
        self.indptr, self.nbr, self.nbr_edge = t.indptr, t.nbr, t.nbr_edge
        eu, ev, fa, fb, interior = t.eu, t.ev, t.fa, t.fb, t.interior

        # unit face normals (CGAL::unit_normal); a degenerate face gets 0 instead of NaN
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cr = np.cross(p1 - p0, p2 - p0)
        nrm = np.linalg.norm(cr, axis=1, keepdims=True)
        fn = np.divide(cr, nrm, out=np.zeros_like(cr), where=nrm > 0)

        d = v[eu] - v[ev]
        elen = np.linalg.norm(d, axis=1)
        beta = np.zeros(len(eu))
        ok = interior & (elen > 0)
        # MEPP2, at vertex a = ev with neighbour b = eu: vec = b - a, n1 = face of halfedge b->a,
        # n2 = face of a->b; sine = (n1 x n2) . vec / |vec| (the same from either end)
        cp = np.cross(fn[fa[ok]], fn[fb[ok]])
        beta[ok] = _safe_asin(np.einsum("ij,ij->i", cp, d[ok]) / elen[ok])
        # MEPP2 integrates such an edge with NaN: a zero-area face has a NaN unit normal
        # (CGAL::unit_normal divides 0 by 0), a zero-length edge gives sine = 0 / 0. One NaN edge
        # makes the vertex's whole tensor NaN, Eigen's solver then fails and the curvature is 0.
        flat = nrm[:, 0] == 0.0
        self.edge_nan = interior & (flat[np.maximum(fa, 0)] | flat[np.maximum(fb, 0)] | (elen == 0))
        self.edge_interior = interior
        self.edge_len = elen
        self.edge_beta = beta
        self.edge_dir = np.divide(d, elen[:, None], out=np.zeros_like(d), where=elen[:, None] > 0)
        # b - a for every adjacency slot a -> b
        self.slot_vec = v[self.nbr] - v[t.slot_from]
        self._curv_cache: dict[float, np.ndarray] = {}
        self._aabb = None
        self._order = None

    @property
    def visit_order(self) -> np.ndarray:
        """The order the compiled passes visit the centres in (``msdm2_kernels.visit_order``)."""
        if self._order is None:
            self._order = visit_order(self.v)
        return self._order

    def aabb(self):
        """libigl's AABB tree of this surface, built on first use and kept."""
        if self._aabb is None:
            import igl

            self._aabb = igl.AABB()
            self._aabb.init(self.v, self.f)
        return self._aabb

    # -- MEPP2's sphere-bounded traversal -------------------------------------------------
    def traverse_chunk(self, c0: int, c1: int, radius: float, visited: np.ndarray,
                       crossing: list[float] | None = None):
        """MEPP2's neighbourhoods of radius ``radius`` of the centres ``c0 <= c < c1``.

        A vertex ``b`` is entered from an entered vertex ``a`` when ``|b - o| <= radius`` and
        ``a`` is the centre ``o`` or ``(b - a) . (a - o) > 0``; every edge ``a -> b`` meeting the
        second condition is integrated (clipped at the sphere when ``b`` is outside). Along an
        admissible path the distance to the centre strictly increases, so the neighbourhood of any
        smaller radius is this one filtered by distance.

        Returns ``(pc, pa, pd2)``, the entered (centre, vertex, squared distance) triples, the
        centre itself included, and a dict of the integrated directed edges: centre ``c``, ends
        ``a``, ``b``, edge id ``e``, squared distances ``da2``, ``db2`` of the ends to the centre,
        ``a - o`` as ``ao``, ``b - a`` as ``ab`` and ``bh = (b - a) . (a - o)``. With
        ``crossing`` (squared radii) only the edges that cross one of those spheres,
        ``da2 <= r2 < db2``, are returned (the statistics need no others). ``visited`` is a zeroed bool scratch array of at
        least ``(c1 - c0) * n`` entries; it is zeroed again on return.
        """
        n, indptr, nbr, svec = self.n, self.indptr, self.nbr, self.slot_vec
        r2 = radius * radius
        fc = np.arange(c0, c1, dtype=np.int64)
        fa = fc.copy()
        fo = np.zeros((len(fc), 3))
        fd2 = np.zeros(len(fc))
        flat = (fc - c0) * n + fa
        visited[flat] = True
        touched = [flat]
        P = [(fc, fa, fd2)]
        D = []
        first = True
        while len(fa):
            start = indptr.take(fa)
            cnt = indptr.take(fa + 1) - start
            owner = np.repeat(np.arange(len(fa)), cnt)
            pos = np.arange(int(cnt.sum())) + np.repeat(start - (np.cumsum(cnt) - cnt), cnt)
            if first:  # from the centre every edge is integrated
                e = svec.take(pos, axis=0)
                po = np.zeros_like(e)
                bh = np.zeros(len(pos))
            else:
                po = fo.take(owner, axis=0)
                e = svec.take(pos, axis=0)
                bh = row_dot(e, po)
                keep = np.flatnonzero(bh > 0.0)
                pos, owner, bh = pos.take(keep), owner.take(keep), bh.take(keep)
                e, po = e.take(keep, axis=0), po.take(keep, axis=0)
            first = False
            pb = po + e
            db2 = row_dot(pb, pb)
            c = fc.take(owner)
            b = nbr.take(pos)
            a = fa.take(owner)
            da2 = fd2.take(owner)
            if crossing is None:
                D.append((c, a, b, pos, da2, db2, po, e, bh))
            else:
                cross = np.zeros(len(db2), dtype=bool)
                for x2 in crossing:
                    cross |= (da2 <= x2) & (db2 > x2)
                k = np.flatnonzero(cross)
                D.append((c.take(k), a.take(k), b.take(k), pos.take(k), da2.take(k), db2.take(k),
                          po.take(k, axis=0), e.take(k, axis=0), bh.take(k)))
            ins = np.flatnonzero(db2 <= r2)
            fl = (c.take(ins) - c0) * n + b.take(ins)
            new = np.flatnonzero(~visited.take(fl))
            fl, ins = fl.take(new), ins.take(new)
            fl, firsts = np.unique(fl, return_index=True)
            visited[fl] = True
            touched.append(fl)
            ins = ins.take(firsts)
            fc, fa, fo, fd2 = c.take(ins), b.take(ins), pb.take(ins, axis=0), db2.take(ins)
            P.append((fc, fa, fd2))
        for t in touched:
            visited[t] = False
        pc, pa, pd2 = (np.concatenate(x) for x in zip(*P))
        cols = [np.concatenate(x) for x in zip(*D)]
        edges = dict(zip(("c", "a", "b", "slot", "da2", "db2", "ao", "ab", "bh"), cols))
        edges["e"] = self.nbr_edge.take(edges.pop("slot"))
        return pc, pa, pd2, edges

    def chunks(self):
        size = max(1, min(self.n, DENSE_SLOTS // self.n))
        return [(c0, min(self.n, c0 + size)) for c0 in range(0, self.n, size)], size

    # -- curvature -------------------------------------------------------------------------
    def curvatures(self, radii, coef: float = 1.0) -> dict[float, np.ndarray]:
        """MEPP2's per-vertex ``(|kmax| + |kmin|) / 2 * coef`` for each curvature radius.

        All the radii not yet cached are computed from one traversal at the largest of them.
        """
        radii = [float(r) for r in radii]
        todo = sorted({r for r in radii if r not in self._curv_cache})
        if todo:
            n = self.n
            if COMPILED:
                acc, nan = curvature_tensors(self, todo)
            else:
                acc = np.zeros((len(todo), 6, n))
                nan = np.zeros((len(todo), n), dtype=bool)
                rmax = max(todo)
                chunks, size = self.chunks()

                def work(c0, c1, visited):
                    _, _, _, E = self.traverse_chunk(c0, c1, rmax, visited)
                    acc[:, :, c0:c1], nan[:, c0:c1] = _curv_tensor_chunk(self, E, c0, c1 - c0, todo)

                run_chunks(work, chunks, size * n)
            for i, r in enumerate(todo):
                a = acc[i] / (math.pi * r * r)
                T = np.empty((n, 3, 3))
                T[:, 0, 0], T[:, 1, 1], T[:, 2, 2] = a[0], a[1], a[2]
                T[:, 0, 1] = T[:, 1, 0] = a[3]
                T[:, 0, 2] = T[:, 2, 0] = a[4]
                T[:, 1, 2] = T[:, 2, 1] = a[5]
                lam = np.abs(np.linalg.eigvalsh(T))
                # eigenvalues sorted by decreasing |lambda|: the two largest
                kk = lam.sum(axis=1) - lam.min(axis=1)
                # a NaN tensor in MEPP2: EigenSolver reports failure, kmax = kmin = 0
                kk[nan[i]] = 0.0
                self._curv_cache[r] = kk
        # kmax_kmean: (kmax * coef + |kmin * coef|) / 2
        return {r: (self._curv_cache[r] * coef) / 2.0 for r in radii}


def run_chunks(work, chunks, scratch_size):
    """Run ``work(c0, c1, visited)`` over the chunks with one shared scratch array.

    Single-threaded on purpose: with a thread pool over the chunks the run got slower, not
    faster (the many mid-sized numpy calls here mostly hold the GIL).
    """
    visited = np.zeros(scratch_size, dtype=bool)
    for c0, c1 in chunks:
        work(c0, c1, visited)


def _curv_tensor_chunk(prep: PreparedMesh, E: dict, c0: int, m: int, radii):
    """Unnormalised normal-cycle tensors (6 components) of centres c0..c0+m at each radius, and
    which of those tensors MEPP2 gets as NaN (an integrated interior edge with a NaN term)."""
    eps = np.finfo(np.float64).eps
    L = prep.edge_len[E["e"]]
    beta = prep.edge_beta[E["e"]]
    u = prep.edge_dir[E["e"]]
    uu = (u[:, 0] * u[:, 0], u[:, 1] * u[:, 1], u[:, 2] * u[:, 2],
          u[:, 0] * u[:, 1], u[:, 0] * u[:, 2], u[:, 1] * u[:, 2])
    cl = E["c"] - c0
    da2, db2, bh = E["da2"], E["db2"], E["bh"]
    A = L * L
    out = np.zeros((len(radii), 6, m))
    nan = np.zeros((len(radii), m), dtype=bool)
    enan = prep.edge_nan[E["e"]]
    einterior = prep.edge_interior[E["e"]]
    for i, r in enumerate(radii):
        r2 = r * r
        sel = da2 <= r2
        # FEVV::Operators::Geometry::sphere_clip_vector(o, r, p = a, vec = b - a): below eps
        # (|vec|^2) nothing is clipped; a negative discriminant leaves vec whole; t >= 1 means
        # inside; otherwise vec *= t (t < 0 is not guarded against, and then flips vec)
        clip = np.flatnonzero(sel & (db2 > r2) & (A >= eps))
        t = np.ones(len(cl))
        disc = bh[clip] ** 2 - A[clip] * (da2[clip] - r2)  # delta / 4
        tt = np.ones(len(clip))
        good = disc >= 0.0
        tt[good] = (-bh[clip][good] + np.sqrt(disc[good])) / A[clip][good]
        t[clip] = np.minimum(tt, 1.0)
        # vec vec^T beta(vec) / |vec| with vec = t (b - a): sign(t) beta |t| L u u^T = t beta L u u^T
        w = np.where(sel, beta * t * L, 0.0)
        for k in range(6):
            out[i, k] = np.bincount(cl, weights=w * uu[k], minlength=m)
        # NaN terms: a NaN edge, or an edge clipped to zero length (t = 0: sine = 0 / 0)
        bad = sel & (enan | (einterior & (t == 0.0)))
        nan[i] = np.bincount(cl, weights=bad, minlength=m) > 0
    return out, nan
