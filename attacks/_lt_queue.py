"""The collapse loop of the Lindstrom-Turk simplification (compiled): CGAL 5.5's
``internal::EdgeCollapse`` (``Surface_mesh_simplification/internal/Edge_collapse.h``) on the
half-edge arrays of ``attacks/_lt_kernels.py``.

- ``collect``: every edge gets its placement and cost; zero-length edges are collapsed at once
  (placement: the source point), without updating their neighbours' costs, as CGAL does.
- ``loop``: pop the cheapest edge; an edge whose cost is undefined is dropped (CGAL orders an
  absent cost first and discards it when popped); stop when the popped edge has a cost and fewer
  than ``target`` edges remain (``Count_stop_predicate``); otherwise collapse it when it passes
  the link condition and the other topological tests and its placement does not fold a triangle
  (``is_collapse_geometrically_valid``). A popped edge that fails leaves the queue until a
  neighbouring collapse puts it back.
- ``update_neighbors``: every edge incident to a vertex adjacent to the kept vertex gets a new
  cost and is (re)queued.

Queue: an indexed binary heap of the edges (each edge knows its slot, so a new cost moves it in
place and a removed edge leaves at once, as in CGAL's mutable queue); ties are broken by the
smaller edge id, where CGAL's queue breaks them by heap position. The collapse keeps v1 (the
target of the edge's primary half-edge) and removes the edges v0-vL and vR-v1, as
``Euler::collapse_edge`` does.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._lt_kernels import EO, FC, NX, PV, TO, TW, _JIT, _MAX_AREA_RATIO, _SQ_COS, _cross, _dot, placement_cost, profile


@njit(inline="always", **_JIT)
def _before(hk, he, i, j):
    """Heap slot i goes before slot j: smaller cost, then smaller edge id (a total order)."""
    return hk[i] < hk[j] or (hk[i] == hk[j] and he[i] < he[j])


@njit(inline="always", **_JIT)
def _swap(hk, he, pos, i, j):
    hk[i], hk[j] = hk[j], hk[i]
    he[i], he[j] = he[j], he[i]
    pos[he[i]] = i
    pos[he[j]] = j


@njit(**_JIT)
def _sift(hk, he, pos, n, i):
    """Restore the heap order around slot i (up, then down)."""
    while i > 0:
        p = (i - 1) >> 1
        if not _before(hk, he, i, p):
            break
        _swap(hk, he, pos, i, p)
        i = p
    while True:
        m = 2 * i + 1
        if m >= n:
            break
        if m + 1 < n and _before(hk, he, m + 1, m):
            m += 1
        if not _before(hk, he, m, i):
            break
        _swap(hk, he, pos, i, m)
        i = m


@njit(**_JIT)
def _queue(hk, he, pos, n, e, c):
    """Put edge e in the queue with cost c, or move it there; returns the new size."""
    if pos[e] < 0:
        he[n] = e
        pos[e] = n
        n += 1
    hk[pos[e]] = c
    _sift(hk, he, pos, n, pos[e])
    return n


@njit(**_JIT)
def _dequeue(hk, he, pos, n, e):
    """Take edge e out of the queue (when it is there); returns the new size."""
    i = pos[e]
    if i < 0:
        return n
    n -= 1
    if i != n:
        _swap(hk, he, pos, i, n)
        pos[e] = -1
        _sift(hk, he, pos, n, i)
    else:
        pos[e] = -1
    return n


@njit(**_JIT)
def _is_border_vertex(v, vh, T):
    start = vh[v]
    x = start
    while True:
        if T[x, FC] < 0:
            return True
        x = T[T[x, PV], TW]
        if x == start:
            return False


@njit(**_JIT)
def _find(a, b, vh, T):
    """``find_connection``: the half-edge a -> b, or -1."""
    start = vh[a]
    x = start
    while True:
        if T[x, TO] == b:
            return x
        x = T[T[x, PV], TW]
        if x == start:
            return -1


@njit(**_JIT)
def _is_tetrahedron(h1, T):
    """``CGAL::is_tetrahedron``: the component of h1 is a tetrahedron."""
    if T[h1, FC] < 0:
        return False
    h2 = T[h1, NX]
    h3 = T[h2, NX]
    h4 = T[T[h1, TW], NX]
    h5 = T[T[h2, TW], NX]
    h6 = T[T[h3, TW], NX]
    if h4 == T[h3, TW] or h5 == T[h1, TW] or h6 == T[h2, TW]:
        return False
    if T[T[h4, TW], NX] != T[h3, TW] or T[T[h5, TW], NX] != T[h1, TW] or T[T[h6, TW], NX] != T[h2, TW]:
        return False
    if T[T[h4, NX], TW] != h5 or T[T[h5, NX], TW] != h6 or T[T[h6, NX], TW] != h4:
        return False
    for x in (np.int64(h1), np.int64(h4), np.int64(h5), np.int64(h6)):
        if T[T[T[x, NX], NX], NX] != x or T[x, FC] < 0:
            return False
    return True


@njit(**_JIT)
def _is_open_triangle(h1, T):
    h2 = T[h1, NX]
    h3 = T[h2, NX]
    return T[h3, NX] == h1 and T[h2, FC] < 0 and T[h3, FC] < 0


@njit(**_JIT)
def topologically_valid(h, T, vh):
    """``is_collapse_topologically_valid``: no pinching, the link condition, no open triangle,
    no interior edge joining two border vertices, no tetrahedron, no two-triangle pillow."""
    o = T[h, TW]
    v0, v1 = T[o, TO], T[h, TO]
    left, right = T[h, FC] >= 0, T[o, FC] >= 0
    vl = T[T[h, NX], TO] if left else -1
    vr = T[T[o, NX], TO] if right else -1
    if left:
        if T[T[T[h, NX], TW], FC] < 0 and T[T[T[h, PV], TW], FC] < 0:
            return False
        if right and T[T[T[o, PV], TW], FC] < 0 and T[T[T[o, NX], TW], FC] < 0:
            return False
    elif right:
        if T[T[T[o, PV], TW], FC] < 0 and T[T[T[o, NX], TW], FC] < 0:
            return False
    else:
        return False
    start = vh[v0]
    x = start
    while True:  # link condition
        if x != h:
            k = T[x, TO]
            start2 = vh[k]
            y = start2
            while True:
                if T[y, TO] == v1 and not ((k == vl and left) or (k == vr and right)):
                    return False
                y = T[T[y, PV], TW]
                if y == start2:
                    break
        x = T[T[x, PV], TW]
        if x == start:
            break
    if not left:
        return not _is_open_triangle(h, T)
    if not right:
        return not _is_open_triangle(o, T)
    if _is_border_vertex(v0, vh, T) and _is_border_vertex(v1, vh, T):
        return False
    if _is_tetrahedron(h, T):
        return False
    if T[h, NX] == T[T[o, PV], TW] and T[h, PV] == T[T[o, NX], TW]:
        return False
    return True


@njit(**_JIT)
def _shared_ok(p0x, p0y, p0z, p1x, p1y, p1z, p2x, p2y, p2z, p3x, p3y, p3z):
    """``are_shared_triangles_valid`` of (p0, p1, p2) and (p0, p2, p3): area ratio below 1e8 and
    normals not within 1 degree of opposite."""
    e10, e11, e12 = p1x - p0x, p1y - p0y, p1z - p0z
    e20, e21, e22 = p2x - p0x, p2y - p0y, p2z - p0z
    e30, e31, e32 = p3x - p0x, p3y - p0y, p3z - p0z
    n0, n1, n2 = _cross(e10, e11, e12, e20, e21, e22)
    m0, m1, m2 = _cross(e20, e21, e22, e30, e31, e32)
    l012 = _dot(n0, n1, n2, n0, n1, n2)
    l023 = _dot(m0, m1, m2, m0, m1, m2)
    larger, smaller = max(l012, l023), min(l012, l023)
    if not larger < _MAX_AREA_RATIO * smaller:
        return False
    l0123 = _dot(n0, n1, n2, m0, m1, m2)
    return l0123 > 0.0 or l0123 * l0123 <= _SQ_COS * (l012 * l023)


@njit(**_JIT)
def _exterior_third(e, v0, v1, T):
    """``find_exterior_link_triangle_3rd_vertex``: the apex of the triangle on e not holding
    v0 or v1, or -1."""
    if e < 0:
        return -1
    for x in (np.int64(e), np.int64(T[e, TW])):
        ra = T[T[x, NX], TO]
        rb = T[T[T[x, PV], TW], TO]
        if ra == rb and ra != v0 and ra != v1:
            return ra
    return -1


@njit(**_JIT)
def geometrically_valid(v0, v1, x, y, z, P, link, nl, T, vh):
    """``is_collapse_geometrically_valid``: around the link, the new triangles (k0, k1, k2),
    (k0, k2, k3) and their neighbours across k1-k2 and k2-k3 pass ``_shared_ok``."""
    for i in range(nl):
        k1 = link[i - 1] if i > 0 else link[nl - 1]
        k2 = link[i]
        k3 = link[i + 1] if i + 1 < nl else link[0]
        e12 = _find(k1, k2, vh, T)
        e23 = _find(k2, k3, vh, T) if k3 != k1 else -1
        if e12 >= 0 and e23 >= 0:
            if not _shared_ok(x, y, z, P[k1, 0], P[k1, 1], P[k1, 2], P[k2, 0], P[k2, 1], P[k2, 2],
                              P[k3, 0], P[k3, 1], P[k3, 2]):
                return False
        k4 = _exterior_third(e12, v0, v1, T)
        if k4 >= 0 and not _shared_ok(P[k1, 0], P[k1, 1], P[k1, 2], P[k4, 0], P[k4, 1], P[k4, 2],
                                      P[k2, 0], P[k2, 1], P[k2, 2], x, y, z):
            return False
        k5 = _exterior_third(e23, v0, v1, T)
        if k5 >= 0 and not _shared_ok(P[k2, 0], P[k2, 1], P[k2, 2], P[k5, 0], P[k5, 1], P[k5, 2],
                                      P[k3, 0], P[k3, 1], P[k3, 2], x, y, z):
            return False
    return True


@njit(**_JIT)
def _evaluate(h, P, T, has_border, scratch, wv, wb, ws):
    """Profile, placement and cost of the edge of primary half-edge h; grows the scratch arrays
    when the edge's star does not fit. Returns (ok, x, y, z, cost, n_link, scratch)."""
    tri, link, bnd, A, b, H = scratch
    while True:
        nt, nl, nb = profile(h, P, T, has_border, tri, link, bnd)
        if nt >= 0:
            break
        m = 2 * tri.shape[0]
        tri, link, bnd = np.empty((m, 4)), np.empty(m, np.int64), np.empty((m, 9))
        scratch = (tri, link, bnd, A, b, H)
    ok, x, y, z, cost = placement_cost(T[T[h, TW], TO], T[h, TO], P, nt, nl, nb, tri, link, bnd, wv, wb, ws, A, b, H)
    return ok, x, y, z, cost, nl, scratch


@njit(**_JIT)
def _drop_face(h, T, vh, f_alive):
    """Remove the face of h (a, b, c with h = a -> b) and the edge c-a: b -> c takes the place of
    a -> c in the face or hole beyond c-a. Returns b -> c."""
    h1, h2 = T[h, NX], T[h, PV]
    a = T[h2, TW]
    f_alive[T[h, FC]] = False
    pa, na = T[a, PV], T[a, NX]
    T[pa, NX], T[h1, PV], T[h1, NX], T[na, PV], T[h1, FC] = h1, pa, na, h1, T[a, FC]
    c = T[h1, TO]
    if vh[c] == h2:
        vh[c] = T[h1, TW]
    return h1


@njit(**_JIT)
def _collapse(h, x, y, z, P, F, T, vh, v_alive, f_alive):
    """``Euler::collapse_edge`` of h = p -> q keeping q at (x, y, z): the faces on h are removed
    with the edges p-vL and vR-q; q-vL and p-vR (now q-vR) take their places."""
    o = T[h, TW]
    p, q = T[o, TO], T[h, TO]
    start = vh[p]
    s = start
    while True:  # every half-edge into p now goes into q
        T[T[s, TW], TO] = q
        if T[s, FC] >= 0:
            for k in range(3):
                if F[T[s, FC], k] == p:
                    F[T[s, FC], k] = q
        s = T[T[s, PV], TW]
        if s == start:
            break
    keep = -1
    if T[o, FC] >= 0:  # bottom face q, p, b: p -> b (now q -> b) takes the place of q -> b
        keep = _drop_face(o, T, vh, f_alive)
    if T[h, FC] >= 0:  # top face p, q, t: q -> t takes the place of p -> t
        keep = _drop_face(h, T, vh, f_alive)
    for e in (np.int64(h), np.int64(o)):  # a border half-edge leaves its hole
        if T[e, FC] < 0:
            T[T[e, PV], NX] = T[e, NX]
            T[T[e, NX], PV] = T[e, PV]
    vh[q] = keep
    v_alive[p] = False
    P[q, 0], P[q, 1], P[q, 2] = x, y, z


@njit(**_JIT)
def simplify_loop(P, F, T, eh, vh, target, has_border, wv, wb, ws):
    """Collapse edges until fewer than ``target`` remain (or no edge can go). Modifies the arrays
    in place; returns (edges left, vertex alive mask, face alive mask, target reached)."""
    n_e = eh.shape[0]
    v_alive = np.ones(P.shape[0], np.bool_)
    f_alive = np.ones(F.shape[0], np.bool_)
    e_alive = np.ones(n_e, np.bool_)
    hk = np.empty(n_e)  # the heap: cost and edge id per slot
    he = np.empty(n_e, np.int64)
    pos = np.full(n_e, -1, np.int64)  # each edge's slot in the heap, -1 when out of the queue
    mark = np.full(n_e, -1, np.int64)
    scratch = (np.empty((64, 4)), np.empty(64, np.int64), np.empty((64, 9)), np.zeros((3, 3)), np.zeros(3),
               np.zeros((3, 3)))
    n_heap = 0
    count = n_e
    zero = np.zeros(n_e, np.bool_)
    for e in range(n_e):  # collect
        h = eh[e]
        a, c = T[T[h, TW], TO], T[h, TO]
        if P[a, 0] == P[c, 0] and P[a, 1] == P[c, 1] and P[a, 2] == P[c, 2]:
            zero[e] = True
            continue
        ok, x, y, z, cost, nl, scratch = _evaluate(h, P, T, has_border, scratch, wv, wb, ws)
        if ok:
            n_heap = _queue(hk, he, pos, n_heap, e, cost)
    for e in range(n_e):  # zero-length edges go first, in place
        if not zero[e] or not e_alive[e]:
            continue
        h = eh[e]
        if not topologically_valid(h, T, vh):
            continue
        o = T[h, TW]
        for side in (np.int64(h), np.int64(o)):
            if T[side, FC] >= 0:
                gone = T[T[side, PV], EO]
                e_alive[gone] = zero[gone] = False
                n_heap = _dequeue(hk, he, pos, n_heap, gone)
                count -= 1
        count -= 1
        e_alive[e] = False
        n_heap = _dequeue(hk, he, pos, n_heap, e)
        a = T[o, TO]
        _collapse(h, P[a, 0], P[a, 1], P[a, 2], P, F, T, vh, v_alive, f_alive)
    upd = np.empty(64, np.int64)
    tick = 0
    reached = False
    while n_heap > 0:  # loop
        e = he[0]
        n_heap = _dequeue(hk, he, pos, n_heap, e)
        if count < target:
            reached = True
            break
        h = eh[e]
        if not topologically_valid(h, T, vh):
            continue
        ok, x, y, z, cost, nl, scratch = _evaluate(h, P, T, has_border, scratch, wv, wb, ws)
        if not ok:
            continue
        o = T[h, TW]
        if not geometrically_valid(T[o, TO], T[h, TO], x, y, z, P, scratch[1], nl, T, vh):
            continue
        count -= 1
        for side in (np.int64(h), np.int64(o)):
            if T[side, FC] >= 0:
                n_heap = _dequeue(hk, he, pos, n_heap, T[T[side, PV], EO])
                count -= 1
        q = T[h, TO]
        _collapse(h, x, y, z, P, F, T, vh, v_alive, f_alive)
        tick += 1  # update_neighbors(q)
        n_upd = 0
        start = vh[q]
        r = start
        while True:
            start2 = vh[T[r, TO]]
            r2 = start2
            while True:
                e2 = T[r2, EO]
                if mark[e2] != tick:
                    mark[e2] = tick
                    if n_upd == upd.shape[0]:
                        bigger = np.empty(2 * n_upd, np.int64)
                        bigger[:n_upd] = upd
                        upd = bigger
                    upd[n_upd] = e2
                    n_upd += 1
                r2 = T[T[r2, PV], TW]
                if r2 == start2:
                    break
            r = T[T[r, PV], TW]
            if r == start:
                break
        for i in range(n_upd):
            e2 = upd[i]
            ok, x, y, z, cost, nl, scratch = _evaluate(eh[e2], P, T, has_border, scratch,
                                                       wv, wb, ws)
            if ok:
                n_heap = _queue(hk, he, pos, n_heap, e2, cost)
            else:
                n_heap = _dequeue(hk, he, pos, n_heap, e2)
    if not reached and count < target:
        reached = True
    return count, v_alive, f_alive, reached
