"""MSDM2 (Lavoué 2011), the multiscale mesh structural distortion measure, in numpy.

This follows MEPP2's reference implementation (``FEVV/Filters/CGAL/Surface_mesh/msdm2.h`` and the
normal-cycle curvature of ``FEVV/Filters/Generic/Manifold/Curvature/curvature.hpp``) step by step,
vectorised over all vertices at once. ``msdm2_directed(vx, fx, vy, fy)`` is MEPP2's
``process_msdm2_multires(degraded=X, original=Y)``: it iterates over the vertices of X and projects
them onto Y.

What MEPP2 does, and therefore what this module does (see ``docs/msdm2.md``):

* ``maxdim`` is the largest side of the axis-aligned bounding box of **X** (the iterated mesh); it
  sets the radii of both meshes' curvature and scales both curvature fields.
* Three scales: curvature radius ``r = rc * maxdim`` with ``rc = 0.002, 0.003, 0.004`` (accumulated
  as ``0.002 + 0.001 + 0.001`` like MEPP2), neighbourhood radius ``h = rc * 5 * maxdim``.
* Neighbourhoods (curvature and statistics alike) are not Euclidean balls but MEPP2's "geodesic"
  traversal: starting at the centre vertex ``o``, a vertex ``w`` is entered from an already
  entered vertex ``a`` if ``w`` lies in the ball and either ``a`` is the centre or the edge points
  outwards, ``(w - a) . (a - o) > 0``. Every such outward edge of an entered vertex is integrated;
  an edge leaving the ball is clipped at the sphere.
* Curvature tensor: ``sum beta_e * |clipped e| * e e^T / |e|^2`` over those edges, divided by
  ``pi r^2``; ``beta_e = asin((n1 x n2) . e / |e|)`` (clamped, so folds beyond 90 degrees fold
  back), border edges contribute nothing. Eigenvalues sorted by decreasing absolute value; per
  vertex ``C = (|l0| + |l1|) / 2 * maxdim``.
* Curvature on Y at the projection of a vertex ``v`` of X onto face ``(x1, x2, x3)``: weights are
  Heron areas of the triangles ``(v, x2, x3)``, ``(x1, v, x3)``, ``(x1, x2, v)`` built with the
  *unprojected* vertex ``v`` (MEPP2's choice, not exact barycentric coordinates).
* Statistics over the neighbourhood of X (centre, every entered vertex once, every clipped edge
  end with linearly interpolated curvature) and its image on Y (the same samples, at the
  projections of the entered vertices, clipped samples interpolated along the projected edge).
  Gaussian weights ``exp(-d^2 / (2 sigma^2))``, ``sigma = h / 2``, with ``d`` measured from the
  centre on X and from the centre's projection on Y. The covariance uses the Y weights and is
  divided by the sum of the X weights, as in MEPP2.
* Per scale ``(L + C + 0.5 S) / 2.5``; per vertex the mean over the scales; global
  ``(mean local^3)^(1/3)``.

Degenerate input, as MEPP2 treats it (issue 18, ``docs/msdm2.md`` "Degenerate meshes"):

* The arrays are measured as given (load files with ``watermark.mesh.load_mesh_as_given``), then
  turned into the mesh MEPP2's reader builds (``mepp2_surface``): where CGAL's ``Euler::add_face``
  refuses a face (non-manifold edge or vertex, a directed edge used twice, a repeated corner) the
  reader gives its faulty corners new copies; the copies are iterated over too and count in the
  global value. ``local_x`` / ``local_y`` hold the values of the given vertices only.
* A zero-area face has a NaN unit normal in MEPP2, a zero-length edge a 0/0 sine: a curvature
  neighbourhood that integrates such an interior edge has a NaN tensor, Eigen's solver fails and
  the vertex's curvature is 0. We give those vertices 0 (without computing NaN).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["msdm2", "msdm2_directed", "mepp2_surface"]

_NB_LEVELS = 3
_RC0, _RC_STEP = 0.002, 0.001
_NEIGH_FACTOR = 5.0
_C3 = 0.5  # weight of the structure term
#: Upper bound on the number of (centre, vertex) slots a traversal chunk may address densely
#: (one byte each): bounds the memory of the neighbourhood searches.
_DENSE_SLOTS = 1 << 24


def _scales():
    """MEPP2's radius_curvature values, accumulated in floating point like the C++ loop."""
    out, rc = [], _RC0
    for _ in range(_NB_LEVELS):
        out.append(rc)
        rc += _RC_STEP
    return out


def _max_bb_size(v: np.ndarray) -> float:
    ext = v.max(axis=0) - v.min(axis=0)
    return float(max(ext[0], ext[1], ext[2]))


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of two (k, 3) arrays."""
    return np.einsum("ij,ij->i", a, b)


def _safe_asin(s: np.ndarray) -> np.ndarray:
    return np.arcsin(np.clip(s, -1.0, 1.0))


def _problem_vertices(f: np.ndarray, n: int) -> np.ndarray:
    """Vertices where MEPP2's reader may not take the faces as they are (boolean, shape (n,)).

    Those are the corners of a face with a repeated corner, the ends of a directed edge that two
    faces use (a non-manifold or inconsistently oriented edge) and the vertices whose faces form
    more than one fan. Everywhere else CGAL's incremental ``Euler::add_face`` accepts the faces in
    any order and builds exactly the given connectivity.
    """
    bad = np.zeros(n, dtype=bool)
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    bad[f[rep].ravel()] = True
    hs, hd = f.ravel(), f[:, [1, 2, 0]].ravel()
    key = hs * n + hd
    order = np.argsort(key, kind="stable")
    ks = key[order]
    dup = np.zeros(len(key), dtype=bool)
    same = ks[1:] == ks[:-1]
    dup[order[1:][same]] = True
    dup[order[:-1][same]] = True
    bad[hs[dup]] = True
    bad[hd[dup]] = True
    # fans: the corner at a of the face holding a -> b is joined to the corner at a of the face
    # holding b -> a (halfedge 3t + k goes from corner (t, k) to corner (t, k + 1))
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    okh = ~dup & ~np.repeat(rep, 3)
    rkey = hd * n + hs
    j = np.searchsorted(ks, rkey)
    j = np.minimum(j, len(ks) - 1)
    has = okh & (ks[j] == rkey)
    h = np.flatnonzero(has)
    g = order[j[h]]  # the halfedge b -> a of halfedge h (a -> b)
    tail_corner = h  # corner (t, k): the source a of h
    tgt_corner = 3 * (g // 3) + (g % 3 + 1) % 3  # corner of a (the target of g) in g's face
    m3 = 3 * len(f)
    graph = csr_matrix((np.ones(len(h), dtype=np.int8), (tail_corner, tgt_corner)), shape=(m3, m3))
    n_lab, label = connected_components(graph, directed=False)
    fan = np.unique(hs * np.int64(n_lab) + label)  # one entry per (vertex, fan)
    bad |= np.bincount(fan // n_lab, minlength=n) > 1
    return bad


def mepp2_surface(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh MEPP2 measures when it reads the vertices ``v`` and triangles ``f`` of a file.

    MEPP2's reader (``mesh_from_vector_representation``) adds the faces one by one, in file order,
    with CGAL's ``Euler::add_face``. When a face is refused (a repeated corner, a corner that is
    already an interior vertex, a directed edge that already has a face, or a patch that cannot
    be relinked around a vertex), it gives new copies to the "faulty" corners (a non-isolated,
    non-border vertex, or the start of an edge that already has a face; all three corners when
    none is faulty) and adds the face again; a face refused a second time is left out. The copies
    are new vertices at the same position, numbered after the file's vertices, and MSDM2 iterates
    over them too.

    Returns ``(vertices, faces, copied_from)``: the vertices (the given ones, then the copies),
    the faces MEPP2 keeps (the given ones, renumbered where a corner was copied) and, for each
    copy, the vertex it copies. A mesh without any problem vertex (``_problem_vertices``) comes
    back as it is, without the face-by-face construction. Otherwise only the faces touching a
    problem vertex are replayed, in file order, through a halfedge structure that follows
    ``Euler::add_face`` step by step: elsewhere every face is accepted whatever the order.
    """
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64)
    n = len(v)
    bad = _problem_vertices(f, n)
    if not bad.any():
        return v, f, np.zeros(0, dtype=np.int64)
    replay = np.flatnonzero(bad[f].any(axis=1))
    out = f.copy()
    keep = np.ones(len(f), dtype=bool)
    copies = _replay_add_face(n, f, replay, out, keep)
    src = np.asarray(copies, dtype=np.int64)
    return np.concatenate([v, v[src]]), out[keep], src


def _replay_add_face(n0: int, f: np.ndarray, replay: np.ndarray, out: np.ndarray,
                     keep: np.ndarray) -> list:
    """Replay CGAL ``Euler::add_face`` and MEPP2's vertex copies for the faces ``replay``.

    A sequential loop on purpose: each face's outcome depends on the faces added before it. It
    runs only over the faces touching a problem vertex (a few hundred on the reference pairs).
    Halfedges ``2e`` and ``2e + 1`` are the two sides of edge ``e``; ``vh[x]`` is a halfedge
    with target ``x`` (a border one when there is one), as in CGAL's ``Surface_mesh``.
    """
    vh: dict[int, int] = {}
    tgt: list[int] = []
    nxt: list[int] = []
    prv: list[int] = []
    fac: list[int] = []
    copies: list[int] = []

    def around(x):  # CGAL halfedges_around_target: h, opposite(next(h)), ...
        h = vh.get(x, -1)
        if h < 0:
            return
        hh = h
        while True:
            yield h
            h = nxt[h] ^ 1
            if h == hh:
                return

    def is_border_v(x):
        return any(fac[h] < 0 for h in around(x))

    def find(a, b):  # Surface_mesh::halfedge(source a, target b): a search around b
        for h in around(b):
            if tgt[h ^ 1] == a:
                return h
        return -1

    def add_edge(a, b):
        h = len(tgt)
        tgt.extend((b, a))
        nxt.extend((-1, -1))
        prv.extend((-1, -1))
        fac.extend((-1, -1))
        return h

    def add_face(vs, fi):
        k = len(vs)
        if len(set(vs)) < k:
            return False
        hs = [-1] * k
        new = [False] * k
        for i in range(k):
            x = vs[i]
            if vh.get(x, -1) >= 0 and not is_border_v(x):
                return False
            h = find(x, vs[(i + 1) % k])
            hs[i], new[i] = h, h < 0
            if h >= 0 and fac[h] >= 0:
                return False
        cache = []
        for i in range(k):
            ii = (i + 1) % k
            if not new[i] and not new[ii]:
                ip, inx = hs[i], hs[ii]
                if nxt[ip] != inx:  # relink a patch: look for a free gap around vs[ii]
                    bp = inx ^ 1
                    while True:
                        bp = nxt[bp] ^ 1
                        if fac[bp] < 0 and bp != ip:
                            break
                    bn = nxt[bp]
                    if bn == inx:
                        return False
                    cache += [(bp, nxt[ip]), (prv[inx], bn), (ip, inx)]
        for i in range(k):
            if new[i]:
                hs[i] = add_edge(vs[i], vs[(i + 1) % k])
        for i in range(k):
            ii = (i + 1) % k
            x = vs[ii]
            ip, inx = hs[i], hs[ii]
            code = (1 if new[i] else 0) | (2 if new[ii] else 0)
            if code:
                op, on = inx ^ 1, ip ^ 1
                if code == 1:
                    cache.append((prv[inx], on))
                    vh[x] = prv[inx]
                elif code == 2:
                    cache.append((op, nxt[ip]))
                    vh[x] = op
                else:
                    hv = vh.get(x, -1)
                    if hv >= 0 and fac[hv] >= 0:
                        hv = next((h for h in around(x) if fac[h] < 0), -1)
                    if hv < 0:
                        vh[x] = op
                        cache.append((op, on))
                    else:
                        cache += [(hv, on), (op, nxt[hv])]
                cache.append((ip, inx))
            fac[hs[i]] = fi
        for a, b in cache:
            nxt[a] = b
            prv[b] = a
        for x in vs:  # CGAL internal::adjust_incoming_halfedge
            h = vh.get(x, -1)
            if h >= 0:
                if tgt[h] != x:
                    vh[x] = h = h ^ 1
                for g in around(x):
                    if fac[g] < 0:
                        vh[x] = g
                        break
        return True

    for fi in replay.tolist():
        vs = f[fi].tolist()
        if add_face(vs, fi):
            continue
        k, copied = len(vs), False
        for i in range(k):
            x = vs[i]
            h = find(x, vs[(i + 1) % k])
            if (vh.get(x, -1) >= 0 and not is_border_v(x)) or (h >= 0 and fac[h] >= 0):
                copies.append(x)
                vs[i] = n0 + len(copies) - 1
                copied = True
        if not copied:
            for i in range(k):
                copies.append(vs[i])
                vs[i] = n0 + len(copies) - 1
        if add_face(vs, fi):
            out[fi] = vs
        else:
            keep[fi] = False  # MEPP2: "failed to create one face"; its copies stay, isolated
    return copies


class _Prep:
    """Connectivity and per-edge quantities of one mesh (what MEPP2's halfedge structure gives)."""

    def __init__(self, v, f):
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
        # the mesh MEPP2 would build from these arrays: copies of the vertices its reader
        # duplicates are appended (and iterated over); local values are returned for the given ones
        self.n_given = len(v)
        v, f, self.copied_from = mepp2_surface(v, f)
        self.v = v
        self.f = f
        n = len(v)
        self.n = n
        self.maxdim = _max_bb_size(v)

        # unit face normals (CGAL::unit_normal); a degenerate face gets 0 instead of NaN
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cr = np.cross(p1 - p0, p2 - p0)
        nrm = np.linalg.norm(cr, axis=1, keepdims=True)
        fn = np.divide(cr, nrm, out=np.zeros_like(cr), where=nrm > 0)

        # halfedges i->j of face k
        hs = f.ravel()
        hd = f[:, [1, 2, 0]].ravel()
        hf = np.repeat(np.arange(len(f)), 3)
        lo, hi = np.minimum(hs, hd), np.maximum(hs, hd)
        ukey = lo * n + hi
        ekey, inv, cnt = np.unique(ukey, return_inverse=True, return_counts=True)
        ne = len(ekey)
        eu, ev = ekey // n, ekey % n  # eu < ev
        # face on the side of halfedge eu->ev (fa) and of ev->eu (fb); -1 if absent
        fwd = hs < hd
        fa = np.full(ne, -1, dtype=np.int64)
        fb = np.full(ne, -1, dtype=np.int64)
        fa[inv[fwd]] = hf[fwd]
        fb[inv[~fwd]] = hf[~fwd]
        nfwd = np.bincount(inv[fwd], minlength=ne)
        # an edge is interior (carries a dihedral angle) iff it has exactly one halfedge each way;
        # borders, and the non-manifold or inconsistently oriented edges a halfedge structure
        # could not hold, contribute nothing
        interior = (cnt == 2) & (nfwd == 1)
        d = v[eu] - v[ev]
        elen = np.linalg.norm(d, axis=1)
        beta = np.zeros(ne)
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

        # vertex -> (neighbour, edge) adjacency, CSR
        rows = np.concatenate([eu, ev])
        cols = np.concatenate([ev, eu])
        eids = np.concatenate([np.arange(ne), np.arange(ne)])
        order = np.argsort(rows, kind="stable")
        self.nbr = cols[order].astype(np.int64)
        self.nbr_edge = eids[order].astype(np.int64)
        self.indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=self.indptr[1:])
        # b - a for every adjacency slot a -> b
        self.slot_vec = v[self.nbr] - v[rows[order]]
        self._curv_cache: dict[float, np.ndarray] = {}
        self._aabb = None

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
                bh = _dot(e, po)
                keep = np.flatnonzero(bh > 0.0)
                pos, owner, bh = pos.take(keep), owner.take(keep), bh.take(keep)
                e, po = e.take(keep, axis=0), po.take(keep, axis=0)
            first = False
            pb = po + e
            db2 = _dot(pb, pb)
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
        size = max(1, min(self.n, _DENSE_SLOTS // self.n))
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
            acc = np.zeros((len(todo), 6, n))
            nan = np.zeros((len(todo), n), dtype=bool)
            rmax = max(todo)
            chunks, size = self.chunks()

            def work(c0, c1, visited):
                _, _, _, E = self.traverse_chunk(c0, c1, rmax, visited)
                acc[:, :, c0:c1], nan[:, c0:c1] = _curv_tensor_chunk(self, E, c0, c1 - c0, todo)

            _run_chunks(work, chunks, size * n)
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


def _run_chunks(work, chunks, scratch_size):
    """Run ``work(c0, c1, visited)`` over the chunks with one shared scratch array.

    Single-threaded on purpose: with a thread pool over the chunks the run got slower, not
    faster (the many mid-sized numpy calls here mostly hold the GIL).
    """
    visited = np.zeros(scratch_size, dtype=bool)
    for c0, c1 in chunks:
        work(c0, c1, visited)


def _curv_tensor_chunk(prep: _Prep, E: dict, c0: int, m: int, radii):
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


def _match(px: np.ndarray, py: _Prep):
    """Closest points on Y and MEPP2's interpolation weights for every vertex ``px`` of X.

    The closest face comes from libigl's AABB tree (``py.aabb()``: the tree and query that
    ``igl.point_mesh_squared_distance`` builds on every call); where two faces are equally close
    (the vertex projects onto an edge or a vertex of Y) it may pick another face than CGAL's tree.
    """
    _, fid, near = py.aabb().squared_distance(py.v, py.f, px)
    fid = np.asarray(fid, dtype=np.int64).ravel()
    near = np.ascontiguousarray(near, dtype=np.float64)
    tri = py.f[fid]
    x1, x2, x3 = py.v[tri[:, 0]], py.v[tri[:, 1]], py.v[tri[:, 2]]
    nr = lambda d: np.sqrt(np.einsum("ij,ij->i", d, d))  # noqa: E731
    l1, l2, l3 = nr(x3 - x2), nr(x1 - x3), nr(x1 - x2)
    t1, t2, t3 = nr(x1 - px), nr(x2 - px), nr(x3 - px)
    p1 = (l1 + t2 + t3) / 2
    p2 = (t1 + l2 + t3) / 2
    p3 = (t1 + t2 + l3) / 2
    a1 = p1 * (p1 - l1) * (p1 - t3) * (p1 - t2)
    a2 = p2 * (p2 - l2) * (p2 - t3) * (p2 - t1)
    a3 = p3 * (p3 - l3) * (p3 - t1) * (p3 - t2)
    a = np.stack([a1, a2, a3], axis=1)
    a = np.where(a > 0, np.sqrt(np.where(a > 0, a, 0.0)), 0.0)
    s = a.sum(axis=1)
    w = np.where(s[:, None] > 0, a / np.where(s > 0, s, 1.0)[:, None], 1.0 / 3.0)
    return near, tri, w


def _local_value(cc, m, d1, d2, w1, w2):
    """MEPP2's compute_statistics for m centres at once (samples grouped by centre cc)."""
    sw1 = np.bincount(cc, weights=w1, minlength=m)
    sw2 = np.bincount(cc, weights=w2, minlength=m)
    z = np.zeros(m)
    ok1, ok2 = sw1 > 0, sw2 > 0
    mu1 = np.divide(np.bincount(cc, weights=w1 * d1, minlength=m), sw1, out=z.copy(), where=ok1)
    mu2 = np.divide(np.bincount(cc, weights=w2 * d2, minlength=m), sw2, out=z.copy(), where=ok2)
    r1 = d1 - mu1.take(cc)
    r2 = d2 - mu2.take(cc)
    var1 = np.divide(np.bincount(cc, weights=w1 * r1 * r1, minlength=m), sw1, out=z.copy(), where=ok1)
    var2 = np.divide(np.bincount(cc, weights=w2 * r2 * r2, minlength=m), sw2, out=z.copy(), where=ok2)
    # MEPP2 weights the covariance with the Y weights but divides by the sum of the X weights
    cov = np.divide(np.bincount(cc, weights=w2 * r1 * r2, minlength=m), sw1, out=z.copy(), where=ok1)
    s1, s2 = np.sqrt(var1), np.sqrt(var2)
    f1 = np.abs(mu1 - mu2) / (np.maximum(mu1, mu2) + 1)
    f2 = np.abs(s1 - s2) / (np.maximum(s1, s2) + 1)
    f3 = np.abs(s1 * s2 - cov) / (s1 * s2 + 1)
    return (f1 + f2 + _C3 * f3) / (2.0 + _C3)


def _directed(px: _Prep, py: _Prep):
    n = px.n
    maxdim = px.maxdim
    rcs = _scales()
    near, tri, wbar = _match(px.v, py)
    curv_r = [maxdim * rc for rc in rcs]
    kx = px.curvatures(curv_r, maxdim)
    ky = py.curvatures(curv_r, maxdim)
    k1 = [kx[r] for r in curv_r]
    k2 = [np.einsum("ij,ij->i", ky[r][tri], wbar) for r in curv_r]
    hs = [rc * _NEIGH_FACTOR * maxdim for rc in rcs]
    local = np.zeros(n)
    chunks, size = px.chunks()

    def work(c0, c1, visited):
        pc, pa, pd2, E = px.traverse_chunk(c0, c1, max(hs), visited,
                                          crossing=[h * h for h in hs])
        local[c0:c1] = _stats_chunk(pc, pa, pd2, E, c0, c1 - c0, near, k1, k2, hs)

    _run_chunks(work, chunks, size * n)
    local /= _NB_LEVELS
    return float(np.mean(local ** 3) ** (1.0 / 3.0)), local


def _stats_chunk(pc, pa, pd2, E, c0, m, near, k1, k2, hs):
    """Sum over the scales of the local values of centres c0..c0+m."""
    # the image on Y of the neighbourhood: projections of the entered vertices
    q = near.take(pa, axis=0) - near.take(pc, axis=0)
    qd2 = _dot(q, q)
    pl = pc - c0
    ec, ea, eb = E["c"], E["a"], E["b"]
    da2, db2, bh, ao, ab = E["da2"], E["db2"], E["bh"], E["ao"], E["ab"]
    A = _dot(ab, ab)
    na = near.take(ea, axis=0)
    nao = na - near.take(ec, axis=0)
    nab = near.take(eb, axis=0) - na
    total = np.zeros(m)
    for lvl, h in enumerate(hs):
        h2 = h * h
        K1, K2 = k1[lvl], k2[lvl]
        sv = np.flatnonzero(pd2 <= h2)
        se = np.flatnonzero((da2 <= h2) & (db2 > h2))
        a_, b_ = ea.take(se), eb.take(se)
        # sphere_clip_vector_msdm2(o, h, p = a, v = b - a): |v| = 0, a negative discriminant
        # or t < 0 leave v whole; t < 1e-16 becomes 0.01
        Ae, Be = A.take(se), bh.take(se)
        disc = Be * Be - Ae * (da2.take(se) - h2)
        t = np.ones(len(se))
        good = np.flatnonzero((Ae != 0) & (disc >= 0))
        t[good] = (-Be.take(good) + np.sqrt(disc.take(good))) / Ae.take(good)
        t[(t < 0) | (t >= 1)] = 1.0
        t[t < 1e-16] = 0.01
        # samples: the centre and the entered vertices, then the clipped edge ends
        va = pa.take(sv)
        cc = np.concatenate([pl.take(sv), ec.take(se) - c0])
        ka, kb = K1.take(a_), K1.take(b_)
        d1 = np.concatenate([K1.take(va), ka + t * (kb - ka)])
        ka, kb = K2.take(a_), K2.take(b_)
        d2 = np.concatenate([K2.take(va), ka + t * (kb - ka)])
        tc = t[:, None]
        e1 = ao.take(se, axis=0) + tc * ab.take(se, axis=0)
        e2 = nao.take(se, axis=0) + tc * nab.take(se, axis=0)
        g1 = np.concatenate([pd2.take(sv), _dot(e1, e1)])
        g2 = np.concatenate([qd2.take(sv), _dot(e2, e2)])
        sig = h / 2
        w1 = np.exp(g1 * (-1.0 / (2 * sig * sig)))
        w2 = np.exp(g2 * (-1.0 / (2 * sig * sig)))
        total += _local_value(cc, m, d1, d2, w1, w2)
    return total


def msdm2_directed(vx, fx, vy, fy) -> tuple[float, np.ndarray]:
    """MSDM2 of X against Y: vertices of X projected on the surface of Y.

    This is MEPP2's ``process_msdm2_multires`` with X the "degraded" mesh (iterated over, its
    bounding box gives ``maxdim``) and Y the "original". Returns the global value and the
    per-vertex local values of X, shape ``(n_x,)``.
    """
    px = _Prep(vx, fx)
    g, local = _directed(px, _Prep(vy, fy))
    return g, local[:px.n_given]


def prepare(v, f) -> _Prep:
    """The per-mesh part of MSDM2 (connectivity, edge terms, then curvatures and the AABB tree
    as they are needed), to pass as ``prep_y`` to every :func:`msdm2` call against the same Y
    (``bench.metrics.measure`` keeps it with the reference mesh). The values are the same bit for
    bit: a curvature radius is computed from a traversal at the largest radius asked for at the
    time, and a neighbourhood of a smaller radius is that traversal filtered by distance, in the
    same order (``_Prep.traverse_chunk``); ``tests/test_msdm2.py`` compares."""
    return _Prep(v, f)


def msdm2(vx, fx, vy, fy, symmetric: bool = True, prep_y: _Prep | None = None) -> dict:
    """MSDM2 between X and Y (``prep_y``: ``prepare(vy, fy)`` kept from an earlier call, or None).

    ``x_to_y`` iterates over X (projected on Y), ``y_to_x`` the reverse; ``msdm2`` is their mean
    when ``symmetric`` (MEPP2's symmetric value), else ``x_to_y``. ``local_x`` / ``local_y`` are
    the per-vertex local values of each direction (``local_y`` is None when not symmetric), for
    the given vertices; ``local_x_copies`` / ``local_y_copies`` those of the vertex copies MEPP2's
    reader adds (``mepp2_surface``; usually empty): a global value is the cube mean of both.
    """
    px, py = _Prep(vx, fx), (prep_y if prep_y is not None else _Prep(vy, fy))
    if symmetric:
        # both directions need each mesh's curvature at the radii of both maxdims: one traversal
        radii = [md * rc for md in (px.maxdim, py.maxdim) for rc in _scales()]
        px.curvatures(radii)
        py.curvatures(radii)
    gx, lx = _directed(px, py)
    out = {"msdm2": gx, "x_to_y": gx, "y_to_x": None, "local_x": lx[:px.n_given], "local_y": None,
           "local_x_copies": lx[px.n_given:], "local_y_copies": None}
    if not symmetric:
        return out
    gy, ly = _directed(py, px)
    out.update(msdm2=0.5 * (gx + gy), y_to_x=gy, local_y=ly[:py.n_given], local_y_copies=ly[py.n_given:])
    return out
