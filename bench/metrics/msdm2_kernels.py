"""The compiled kernels of MSDM2 (numba; nopython, no fast-math: IEEE double in source order).

``bench.metrics.curvature`` (``PreparedMesh.curvatures``) and ``bench.metrics.msdm2``
(``_directed``) call these instead of their numpy passes over chunks of centres (issue 27: the
numpy version spent most of a call in fancy indexing and ``bincount`` over arrays of millions of
(centre, vertex) and (centre, edge) entries). Here every centre's neighbourhood is traversed
alone and used at once, so memory stays flat (one stamp per vertex and buffers of one
neighbourhood) and nothing is materialised.

The floats are those of the numpy version, bit for bit (``tests/test_msdm2.py`` compares both
on attacked pairs), because every step is the same operation in the same order:

- MEPP2's traversal (``PreparedMesh.traverse_chunk`` documents it): the centre, then level by
  level the vertices entered from the previous level, each level in increasing vertex index;
  a vertex's offset from the centre is the sum of the edge vectors along the path of its first
  discovery (frontier in vertex order, adjacency slots in CSR order), as in numpy's
  ``np.unique(..., return_index=True)``; the integrated edges in (frontier, slot) order.
- ``np.bincount`` adds its weights one by one in input order: here the per-centre sums run over
  the same samples in the same order (vertex samples, then edge samples). Adding an exact zero
  (an edge outside a smaller curvature radius) to a sum that started at +0.0 changes nothing, so
  those are skipped.
- ``np.einsum("ij,ij->i")`` of (k, 3) rows sums ``(x0 y0 + x2 y2) + x1 y1`` (measured here on
  millions of rows: another order differs in the last bit on 30 % of them): ``_edot``.
- ``math.exp`` is the same function as ``np.exp`` on this machine's numpy (x86-64 without
  AVX-512: numpy's float64 ``exp`` calls libm); the equality test above would catch a change.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, error_model="numpy")


@njit(inline="always", **_JIT)
def _edot(x0, x1, x2, y0, y1, y2):
    return (x0 * y0 + x2 * y2) + x1 * y1


@njit(**_JIT)
def _grow_int(a, n):
    b = np.empty((max(2 * a.shape[0], n), a.shape[1]), np.int64)
    b[:a.shape[0]] = a
    return b


@njit(**_JIT)
def _grow_float(a, n):
    b = np.empty((max(2 * a.shape[0], n), a.shape[1]))
    b[:a.shape[0]] = a
    return b


@njit(**_JIT)
def _sort_level(pa, po, pd2, s, e):
    """Sort entries s..e-1 of the level by vertex index (insertion sort: levels are short)."""
    for i in range(s + 1, e):
        a, d = pa[i], pd2[i]
        o0, o1, o2 = po[i, 0], po[i, 1], po[i, 2]
        j = i - 1
        while j >= s and pa[j] > a:
            pa[j + 1], pd2[j + 1] = pa[j], pd2[j]
            po[j + 1, 0], po[j + 1, 1], po[j + 1, 2] = po[j, 0], po[j, 1], po[j, 2]
            j -= 1
        pa[j + 1], pd2[j + 1] = a, d
        po[j + 1, 0], po[j + 1, 1], po[j + 1, 2] = o0, o1, o2


@njit(**_JIT)
def _neighbourhood(c, indptr, nbr, svec, r2, crossing, stamp, pa, po, pd2, di, df):
    """MEPP2's neighbourhood of radius ``sqrt(r2)`` around vertex ``c``.

    Fills ``pa`` / ``po`` / ``pd2`` (entered vertex, offset from the centre, squared distance;
    the centre first) and the integrated edges ``di`` (slot, a, b) / ``df`` (da2, db2, bh, ao,
    in columns 0-5), keeping only the edges that cross one of the squared radii ``crossing``
    (all edges when it is empty; ascending). ``stamp[v] == c`` marks the entered vertices. Returns the
    counts and the edge buffers (grown when full)."""
    pa[0] = c
    po[0, 0] = po[0, 1] = po[0, 2] = 0.0
    pd2[0] = 0.0
    stamp[c] = c
    n_cross = crossing.shape[0]
    n_p, n_d = 1, 0
    ls, le = 0, 1
    first = True
    while ls < le:
        for k in range(ls, le):
            a = pa[k]
            o0, o1, o2 = po[k, 0], po[k, 1], po[k, 2]
            da2 = pd2[k]
            for s in range(indptr[a], indptr[a + 1]):
                e0, e1, e2 = svec[s, 0], svec[s, 1], svec[s, 2]
                if first:  # from the centre every edge is integrated
                    bh = 0.0
                else:
                    bh = _edot(e0, e1, e2, o0, o1, o2)
                    if not bh > 0.0:
                        continue
                b0, b1, b2 = o0 + e0, o1 + e1, o2 + e2
                db2 = _edot(b0, b1, b2, b0, b1, b2)
                # crossing one of the (ascending) spheres: the first x2 >= da2 is below db2
                keep = n_cross == 0
                for j in range(n_cross):
                    if da2 <= crossing[j]:
                        keep = db2 > crossing[j]
                        break
                if keep:
                    if n_d == di.shape[0]:
                        di = _grow_int(di, n_d + 1)
                        df = _grow_float(df, n_d + 1)
                    di[n_d, 0], di[n_d, 1], di[n_d, 2] = s, a, nbr[s]
                    df[n_d, 0], df[n_d, 1], df[n_d, 2] = da2, db2, bh
                    df[n_d, 3], df[n_d, 4], df[n_d, 5] = o0, o1, o2
                    n_d += 1
                b = nbr[s]
                if db2 <= r2 and stamp[b] != c:
                    stamp[b] = c
                    pa[n_p] = b
                    po[n_p, 0], po[n_p, 1], po[n_p, 2] = b0, b1, b2
                    pd2[n_p] = db2
                    n_p += 1
        first = False
        _sort_level(pa, po, pd2, le, n_p)
        ls, le = le, n_p
    return n_p, n_d, di, df


def visit_order(v):
    """The vertices in Morton (Z-curve) order of their coordinates, 21 bits an axis: consecutive
    centres are near each other, so their neighbourhoods share cached memory (the statistics'
    traversal, at 5 x the curvature radius: 17 % less CPU on the Bunny; the curvature pass, at a
    small radius, is faster in index order). Each centre's values are computed alone, so the
    order changes no float."""
    lo = v.min(axis=0)
    span = float((v.max(axis=0) - lo).max()) or 1.0
    q = np.minimum(((v - lo) / span * (1 << 21)).astype(np.int64), (1 << 21) - 1)
    key = np.zeros(len(v), np.int64)
    for bit in range(21):
        for axis in range(3):
            key |= ((q[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(key, kind="stable")


def _buffers(n):
    stamp = np.full(n, -1, np.int64)
    pa = np.empty(n, np.int64)
    po = np.empty((n, 3))
    pd2 = np.empty(n)
    return stamp, pa, po, pd2, np.empty((1024, 3), np.int64), np.empty((1024, 6))


@njit(**_JIT)
def _tensors(indptr, nbr, nbr_edge, svec, radii, edge_len, edge_beta, edge_dir, edge_nan, edge_interior,
             order, stamp, pa, po, pd2, di, df):
    n = indptr.shape[0] - 1
    nr = radii.shape[0]
    acc = np.zeros((nr, 6, n))
    nan = np.zeros((nr, n), np.bool_)
    rmax = radii.max()
    eps = np.finfo(np.float64).eps
    none = np.empty(0)
    for c in order:
        n_p, n_d, di, df = _neighbourhood(c, indptr, nbr, svec, rmax * rmax, none, stamp, pa, po, pd2, di, df)
        for k in range(n_d):
            e = nbr_edge[di[k, 0]]
            da2, db2, bh = df[k, 0], df[k, 1], df[k, 2]
            L = edge_len[e]
            A = L * L
            beta = edge_beta[e]
            u0, u1, u2 = edge_dir[e, 0], edge_dir[e, 1], edge_dir[e, 2]
            for i in range(nr):
                r2 = radii[i] * radii[i]
                if not da2 <= r2:
                    continue
                t = 1.0
                if db2 > r2 and A >= eps:  # sphere_clip_vector
                    disc = bh * bh - A * (da2 - r2)
                    tt = 1.0
                    if disc >= 0.0:
                        tt = (-bh + math.sqrt(disc)) / A
                    t = min(tt, 1.0)
                w = beta * t * L
                acc[i, 0, c] += w * (u0 * u0)
                acc[i, 1, c] += w * (u1 * u1)
                acc[i, 2, c] += w * (u2 * u2)
                acc[i, 3, c] += w * (u0 * u1)
                acc[i, 4, c] += w * (u0 * u2)
                acc[i, 5, c] += w * (u1 * u2)
                if edge_nan[e] or (edge_interior[e] and t == 0.0):
                    nan[i, c] = True
    return acc, nan


def curvature_tensors(prep, radii):
    """Unnormalised normal-cycle tensors ``(len(radii), 6, n)`` of every vertex of ``prep`` (a
    ``PreparedMesh``) at each radius, from one traversal at the largest, and which of them MEPP2
    gets as NaN; the floats of ``curvature._curv_tensor_chunk`` over ``traverse_chunk``."""
    return _tensors(prep.indptr, prep.nbr, prep.nbr_edge, prep.slot_vec, np.asarray(radii, np.float64),
                    prep.edge_len, prep.edge_beta, prep.edge_dir, prep.edge_nan, prep.edge_interior,
                    np.arange(prep.n), *_buffers(prep.n))


@njit(**_JIT)
def _local(buf, n_s):
    """MEPP2's compute_statistics over the samples ``buf[:n_s]`` (d1, d2, w1, w2), as
    ``msdm2._local_value`` computes it for one centre."""
    sw1 = sw2 = s1d = s2d = 0.0
    for k in range(n_s):
        sw1 += buf[k, 2]
        sw2 += buf[k, 3]
    for k in range(n_s):
        s1d += buf[k, 2] * buf[k, 0]
        s2d += buf[k, 3] * buf[k, 1]
    mu1 = s1d / sw1 if sw1 > 0 else 0.0
    mu2 = s2d / sw2 if sw2 > 0 else 0.0
    v1 = v2 = cv = 0.0
    for k in range(n_s):
        r1 = buf[k, 0] - mu1
        r2 = buf[k, 1] - mu2
        v1 += buf[k, 2] * r1 * r1
        v2 += buf[k, 3] * r2 * r2
        cv += buf[k, 3] * r1 * r2
    var1 = v1 / sw1 if sw1 > 0 else 0.0
    var2 = v2 / sw2 if sw2 > 0 else 0.0
    cov = cv / sw1 if sw1 > 0 else 0.0
    s1, s2 = math.sqrt(var1), math.sqrt(var2)
    f1 = abs(mu1 - mu2) / (max(mu1, mu2) + 1)
    f2 = abs(s1 - s2) / (max(s1, s2) + 1)
    f3 = abs(s1 * s2 - cov) / (s1 * s2 + 1)
    return (f1 + f2 + 0.5 * f3) / 2.5


@njit(**_JIT)
def _statistics(indptr, nbr, svec, hs, near, k1, k2, order, stamp, pa, po, pd2, di, df):
    n = indptr.shape[0] - 1
    nl = hs.shape[0]
    h2s = np.empty(nl)
    for i in range(nl):
        h2s[i] = hs[i] * hs[i]
    rmax = hs.max()
    total = np.zeros(n)
    buf = np.empty((1024, 4))
    qd2 = np.empty(n)
    for c in order:
        n_p, n_d, di, df = _neighbourhood(c, indptr, nbr, svec, rmax * rmax, h2s, stamp, pa, po, pd2, di, df)
        if n_p + n_d > buf.shape[0]:
            buf = np.empty((2 * (n_p + n_d), 4))
        nc0, nc1, nc2 = near[c, 0], near[c, 1], near[c, 2]
        for k in range(n_p):  # the image on Y of the entered vertices: squared distances to the centre's
            a = pa[k]
            q0, q1, q2 = near[a, 0] - nc0, near[a, 1] - nc1, near[a, 2] - nc2
            qd2[k] = _edot(q0, q1, q2, q0, q1, q2)
        for lvl in range(nl):
            h, h2 = hs[lvl], h2s[lvl]
            sig = h / 2
            coef = -1.0 / (2 * sig * sig)
            K1, K2 = k1[lvl], k2[lvl]
            n_s = 0
            for k in range(n_p):  # the centre and the entered vertices
                if not pd2[k] <= h2:
                    continue
                a = pa[k]
                buf[n_s, 0], buf[n_s, 1] = K1[a], K2[a]
                buf[n_s, 2] = math.exp(pd2[k] * coef)
                buf[n_s, 3] = math.exp(qd2[k] * coef)
                n_s += 1
            for k in range(n_d):  # the edges leaving the sphere, clipped on it
                da2, db2 = df[k, 0], df[k, 1]
                if not (da2 <= h2 and db2 > h2):
                    continue
                s, a, b = di[k, 0], di[k, 1], di[k, 2]
                ab0, ab1, ab2 = svec[s, 0], svec[s, 1], svec[s, 2]
                Ae = _edot(ab0, ab1, ab2, ab0, ab1, ab2)
                Be = df[k, 2]
                disc = Be * Be - Ae * (da2 - h2)
                t = 1.0
                if Ae != 0 and disc >= 0:  # sphere_clip_vector_msdm2
                    t = (-Be + math.sqrt(disc)) / Ae
                if t < 0 or t >= 1:
                    t = 1.0
                if t < 1e-16:
                    t = 0.01
                ka, kb = K1[a], K1[b]
                buf[n_s, 0] = ka + t * (kb - ka)
                ka, kb = K2[a], K2[b]
                buf[n_s, 1] = ka + t * (kb - ka)
                x0, x1, x2 = df[k, 3] + t * ab0, df[k, 4] + t * ab1, df[k, 5] + t * ab2
                buf[n_s, 2] = math.exp(_edot(x0, x1, x2, x0, x1, x2) * coef)
                na0, na1, na2 = near[a, 0], near[a, 1], near[a, 2]
                y0 = (na0 - nc0) + t * (near[b, 0] - na0)
                y1 = (na1 - nc1) + t * (near[b, 1] - na1)
                y2 = (na2 - nc2) + t * (near[b, 2] - na2)
                buf[n_s, 3] = math.exp(_edot(y0, y1, y2, y0, y1, y2) * coef)
                n_s += 1
            total[c] += _local(buf, n_s)
    return total


def statistics(prep, hs, near, k1, k2):
    """Sum over the scales ``hs`` of the local values of every vertex of ``prep`` (X), with
    ``near`` its vertices' closest points on Y and ``k1`` / ``k2`` the curvature of X and of Y at
    those points per scale: the floats of ``msdm2._stats_chunk`` over ``traverse_chunk``."""
    if list(hs) != sorted(hs):
        raise ValueError("the scales must be ascending")
    return _statistics(prep.indptr, prep.nbr, prep.slot_vec, np.asarray(hs, np.float64),
                       np.ascontiguousarray(near, np.float64), np.ascontiguousarray(np.stack(k1)),
                       np.ascontiguousarray(np.stack(k2)), prep.visit_order, *_buffers(prep.n))


@njit(inline="always", **_JIT)
def _norm(x0, x1, x2):
    return math.sqrt(_edot(x0, x1, x2, x0, x1, x2))


@njit(**_JIT)
def _heron(p, v, tri):
    w = np.empty((p.shape[0], 3))
    for i in range(p.shape[0]):
        i1, i2, i3 = tri[i, 0], tri[i, 1], tri[i, 2]
        l1 = _norm(v[i3, 0] - v[i2, 0], v[i3, 1] - v[i2, 1], v[i3, 2] - v[i2, 2])
        l2 = _norm(v[i1, 0] - v[i3, 0], v[i1, 1] - v[i3, 1], v[i1, 2] - v[i3, 2])
        l3 = _norm(v[i1, 0] - v[i2, 0], v[i1, 1] - v[i2, 1], v[i1, 2] - v[i2, 2])
        t1 = _norm(v[i1, 0] - p[i, 0], v[i1, 1] - p[i, 1], v[i1, 2] - p[i, 2])
        t2 = _norm(v[i2, 0] - p[i, 0], v[i2, 1] - p[i, 1], v[i2, 2] - p[i, 2])
        t3 = _norm(v[i3, 0] - p[i, 0], v[i3, 1] - p[i, 1], v[i3, 2] - p[i, 2])
        p1 = (l1 + t2 + t3) / 2
        p2 = (t1 + l2 + t3) / 2
        p3 = (t1 + t2 + l3) / 2
        a1 = p1 * (p1 - l1) * (p1 - t3) * (p1 - t2)
        a2 = p2 * (p2 - l2) * (p2 - t3) * (p2 - t1)
        a3 = p3 * (p3 - l3) * (p3 - t1) * (p3 - t2)
        a1 = math.sqrt(a1) if a1 > 0 else 0.0
        a2 = math.sqrt(a2) if a2 > 0 else 0.0
        a3 = math.sqrt(a3) if a3 > 0 else 0.0
        s = a1 + a2 + a3
        if s > 0:
            w[i, 0], w[i, 1], w[i, 2] = a1 / s, a2 / s, a3 / s
        else:
            w[i, 0] = w[i, 1] = w[i, 2] = 1.0 / 3.0
    return w


def heron_weights(p, v, tri):
    """MEPP2's interpolation weights of the points ``p`` on the faces ``tri`` of ``v``: Heron
    areas of the triangles the unprojected point makes with each edge, normalised (1/3 each when
    all are 0). The floats of the numpy version it replaced (``np.einsum`` norms, Heron's
    products left to right, ``(a0 + a1) + a2`` as numpy sums a row of three): the MSDM2 values
    of ``benchmarks/bench_msdm2.py --compare`` are those of the revision before, bit for bit."""
    return _heron(np.ascontiguousarray(p, np.float64), v, np.ascontiguousarray(tri, np.int64))
