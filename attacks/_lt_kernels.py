"""Compiled kernels of the Lindstrom-Turk edge collapse (``attacks/lindstrom_turk.py``).

The half-edge mesh (arrays built by ``lindstrom_turk.build_halfedges``):
``T[h, TO]`` target vertex, ``T[h, NX]``/``T[h, PV]`` next/previous half-edge of the same face (or of
the same hole: border half-edges have ``T[h, FC] == -1`` and are linked along their hole), ``T[h, TW]``
the opposite half-edge, ``T[h, EO]`` its edge, ``eh[e]`` the edge's primary half-edge, ``vh[v]`` one
half-edge leaving ``v``.

The cost and the placement follow CGAL 5.5's ``internal::LindstromTurkCore`` and the profile of
``Edge_profile::extract_triangles_and_link`` / ``extract_borders`` operation for operation (same
traversal orders, same sums in the same order, same 1-degree alpha-compatibility test): on the
same mesh they give the same doubles. The queue, the topological and geometric checks and the
collapse follow ``internal::EdgeCollapse`` (``Edge_collapse.h``). Comments give the CGAL names.
Written for this project from a reading of those files (facts, not code, carried over).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, error_model="numpy")  # x / 0 -> inf, as in C++
#: 1 degree, CGAL's alpha of the constraint compatibility test and of the fold test
_ALPHA = 1.0 * math.pi / 180.0
_SQ_COS = math.cos(_ALPHA) * math.cos(_ALPHA)
_SQ_SIN = math.sin(_ALPHA) * math.sin(_ALPHA)
_MAX_AREA_RATIO = 1e8
#: columns of the half-edge table
TO, NX, PV, TW, FC, EO = 0, 1, 2, 3, 4, 5


@njit(inline="always", **_JIT)
def _dot(a0, a1, a2, b0, b1, b2):
    return a0 * b0 + a1 * b1 + a2 * b2


@njit(inline="always", **_JIT)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(inline="always", **_JIT)
def _finite3(a0, a1, a2):
    return np.isfinite(a0) and np.isfinite(a1) and np.isfinite(a2)


@njit(**_JIT)
def _add_alpha(A, b, n, a0, a1, a2, bi):
    """``add_constraint_if_alpha_compatible``: append the row a/|a| (and bi/|a|) to ``A x = b``
    unless it is within 1 degree of the span of the rows already there. Returns the new count."""
    slai = _dot(a0, a1, a2, a0, a1, a2)
    if not np.isfinite(slai):
        return n
    length = math.sqrt(slai)
    if length == 0.0:
        return n
    if n == 1:
        d01 = _dot(A[0, 0], A[0, 1], A[0, 2], a0, a1, a2)
        sla0 = _dot(A[0, 0], A[0, 1], A[0, 2], A[0, 0], A[0, 1], A[0, 2])
        if d01 * d01 > sla0 * slai * _SQ_COS:
            return n
    elif n == 2:
        c0, c1, c2 = _cross(A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2])
        dc = _dot(c0, c1, c2, a0, a1, a2)
        if dc * dc <= _dot(c0, c1, c2, c0, c1, c2) * slai * _SQ_SIN:
            return n
    A[n, 0] = a0 / length
    A[n, 1] = a1 / length
    A[n, 2] = a2 / length
    b[n] = bi / length
    return n + 1


@njit(**_JIT)
def _add_gradient(A, b, n, H, c0, c1, c2):
    """``add_constraint_from_gradient``: the minimiser of x'Hx + 2c'x restricted to the subspace
    left free by the constraints so far, as 3 - n new constraints."""
    if n == 0:
        n = _add_alpha(A, b, n, H[0, 0], H[0, 1], H[0, 2], -c0)
        n = _add_alpha(A, b, n, H[1, 0], H[1, 1], H[1, 2], -c1)
        n = _add_alpha(A, b, n, H[2, 0], H[2, 1], H[2, 2], -c2)
    elif n == 1:
        x, y, z = A[0, 0], A[0, 1], A[0, 2]
        ax, ay, az = abs(x), abs(y), abs(z)
        i, m = 0, ax  # index_of_max_component: the first of the largest
        if m < ay:
            i, m = 1, ay
        if m < az:
            i = 2
        if i == 0:
            q0, q1, q2 = -z / x, 0.0, 1.0
        elif i == 1:
            q0, q1, q2 = 0.0, -z / y, 1.0
        else:
            q0, q1, q2 = 1.0, 0.0, -x / z
        r0, r1, r2 = _cross(x, y, z, q0, q1, q2)
        a1 = (_dot(H[0, 0], H[0, 1], H[0, 2], q0, q1, q2), _dot(H[1, 0], H[1, 1], H[1, 2], q0, q1, q2),
              _dot(H[2, 0], H[2, 1], H[2, 2], q0, q1, q2))
        a2 = (_dot(H[0, 0], H[0, 1], H[0, 2], r0, r1, r2), _dot(H[1, 0], H[1, 1], H[1, 2], r0, r1, r2),
              _dot(H[2, 0], H[2, 1], H[2, 2], r0, r1, r2))
        b1 = -_dot(q0, q1, q2, c0, c1, c2)
        b2 = -_dot(r0, r1, r2, c0, c1, c2)
        n = _add_alpha(A, b, n, a1[0], a1[1], a1[2], b1)
        n = _add_alpha(A, b, n, a2[0], a2[1], a2[2], b2)
    elif n == 2:
        q0, q1, q2 = _cross(A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2])
        n = _add_alpha(A, b, n, _dot(H[0, 0], H[0, 1], H[0, 2], q0, q1, q2),
                       _dot(H[1, 0], H[1, 1], H[1, 2], q0, q1, q2),
                       _dot(H[2, 0], H[2, 1], H[2, 2], q0, q1, q2), -_dot(q0, q1, q2, c0, c1, c2))
    return n


@njit(inline="always", **_JIT)
def _lt_product(H, u0, u1, u2, scale, accumulate):
    """H (+)= scale * (u x)(x u): the matrix of |u x v|^2 (CGAL's ``LT_product``)."""
    m00 = u1 * u1 + u2 * u2
    m01 = -u0 * u1
    m02 = -u0 * u2
    m11 = u0 * u0 + u2 * u2
    m12 = -u1 * u2
    m22 = u0 * u0 + u1 * u1
    if not accumulate:
        H[0, 0], H[0, 1], H[0, 2] = m00, m01, m02
        H[1, 0], H[1, 1], H[1, 2] = m01, m11, m12
        H[2, 0], H[2, 1], H[2, 2] = m02, m12, m22
    else:
        H[0, 0] += m00 * scale
        H[0, 1] += m01 * scale
        H[0, 2] += m02 * scale
        H[1, 0] += m01 * scale
        H[1, 1] += m11 * scale
        H[1, 2] += m12 * scale
        H[2, 0] += m02 * scale
        H[2, 1] += m12 * scale
        H[2, 2] += m22 * scale


@njit(**_JIT)
def profile(h, P, T, has_border, tri, link, bnd):
    """The edge profile of half-edge h = v0 -> v1 (``Edge_profile``): the triangles of the two
    vertex stars (normal N = (p1 - p0) x (p2 - p0) and L = (p0 x p1) . p2 in ``tri[:, :4]``), the
    link (cycle of vertices around the edge) and the border edges touching v0 or v1 (``bnd``:
    source, target, target - source, target x source of the face's half-edge). Returns
    (n_triangles, n_link, n_border), or (-1, -1, -1) when a scratch array is too small."""
    cap = tri.shape[0]
    o = T[h, TW]
    v0 = T[o, TO]
    v1 = T[h, TO]
    nt = 0
    nl = 0
    nb = 0
    if T[h, FC] >= 0:
        _tri(tri, nt, P, v0, v1, T[T[h, NX], TO])
        nt += 1
    if T[o, FC] >= 0:
        _tri(tri, nt, P, v1, v0, T[T[o, NX], TO])
        nt += 1
    nt, nl, v = _fan(T[T[h, PV], TW], T[o, NX], v0, P, T, tri, link, nt, nl)  # counterclockwise around v0
    if nt < 0:
        return -1, -1, -1
    e = T[T[o, PV], TW]
    if T[e, TO] != v:
        link[nl] = v
        nl += 1
    nt, nl, v = _fan(e, T[h, NX], v1, P, T, tri, link, nt, nl)  # counterclockwise around v1
    if nt < 0:
        return -1, -1, -1
    if nl == 0 or T[T[T[h, PV], TW], TO] != v:
        if nl >= cap:
            return -1, -1, -1
        link[nl] = v
        nl += 1
    if has_border:  # extract_borders: the edges around v0, then around v1, v0v1 first
        e = h
        while nb >= 0:
            nb = _border(e, P, T, bnd, nb)
            e = T[T[e, TW], NX]
            if e == h:
                break
        e = T[T[e, NX], TW]
        while e != h and nb >= 0:
            nb = _border(e, P, T, bnd, nb)
            e = T[T[e, NX], TW]
        if nb < 0:
            return -1, -1, -1
    return nt, nl, nb


@njit(inline="always", **_JIT)
def _fan(e, end, centre, P, T, tri, link, nt, nl):
    """One vertex of the profile: from half-edge e (leaving ``centre``) counterclockwise up to
    ``end``, each target joins the link and each face the triangles, as (next, centre, this).
    Returns (nt, nl, last target), nt = -1 when the scratch arrays are full."""
    cap = tri.shape[0]
    v = T[e, TO]
    v2 = v
    while e != end:
        if nl >= cap - 1 or nt >= cap:
            return -1, nl, v
        link[nl] = v2
        nl += 1
        is_b = T[e, FC] < 0
        e = T[T[e, PV], TW]
        v = T[e, TO]
        if not is_b:
            _tri(tri, nt, P, v, centre, v2)
            nt += 1
        v2 = v
    return nt, nl, v


@njit(inline="always", **_JIT)
def _border(e, P, T, bnd, nb):
    """Append edge e to the border data when one of its sides is a hole; -1 when full."""
    if T[e, FC] >= 0 and T[T[e, TW], FC] >= 0:
        return nb
    if nb >= bnd.shape[0]:
        return -1
    _bnd(bnd, nb, P, e if T[e, FC] < 0 else T[e, TW], T)
    return nb + 1


@njit(inline="always", **_JIT)
def _tri(tri, i, P, a, b, c):
    p0x, p0y, p0z = P[a, 0], P[a, 1], P[a, 2]
    p1x, p1y, p1z = P[b, 0], P[b, 1], P[b, 2]
    p2x, p2y, p2z = P[c, 0], P[c, 1], P[c, 2]
    n0, n1, n2 = _cross(p1x - p0x, p1y - p0y, p1z - p0z, p2x - p0x, p2y - p0y, p2z - p0z)
    k0, k1, k2 = _cross(p0x, p0y, p0z, p1x, p1y, p1z)
    tri[i, 0], tri[i, 1], tri[i, 2] = n0, n1, n2
    tri[i, 3] = _dot(k0, k1, k2, p2x, p2y, p2z)


@njit(inline="always", **_JIT)
def _bnd(bnd, i, P, border_h, T):
    face_h = T[border_h, TW]
    s = T[border_h, TO]  # source of the face's half-edge
    t = T[face_h, TO]
    sx, sy, sz = P[s, 0], P[s, 1], P[s, 2]
    tx, ty, tz = P[t, 0], P[t, 1], P[t, 2]
    bnd[i, 0], bnd[i, 1], bnd[i, 2] = tx, ty, tz
    bnd[i, 3], bnd[i, 4], bnd[i, 5] = tx - sx, ty - sy, tz - sz
    n0, n1, n2 = _cross(tx, ty, tz, sx, sy, sz)
    bnd[i, 6], bnd[i, 7], bnd[i, 8] = n0, n1, n2


@njit(**_JIT)
def placement_cost(p0, p1, P, nt, nl, nb, tri, link, bnd, wv, wb, ws, A, b, H):
    """``LindstromTurk_placement`` then ``LindstromTurk_cost`` of a profile. Returns
    (ok, x, y, z, cost); ok is False when the placement or the cost is undefined (too few
    alpha-compatible constraints, a singular system, an overflow)."""
    n = 0
    if nb > 0:  # boundary preservation
        e10 = e11 = e12 = e20 = e21 = e22 = 0.0
        for i in range(nb):
            e10 += bnd[i, 3]
            e11 += bnd[i, 4]
            e12 += bnd[i, 5]
            e20 += bnd[i, 6]
            e21 += bnd[i, 7]
            e22 += bnd[i, 8]
        _lt_product(H, e10, e11, e12, 1.0, False)
        c0, c1, c2 = _cross(e10, e11, e12, e20, e21, e22)
        n = _add_gradient(A, b, n, H, c0, c1, c2)
    if n < 3:  # volume preservation
        s0 = s1 = s2 = sl = 0.0
        for i in range(nt):
            s0 += tri[i, 0]
            s1 += tri[i, 1]
            s2 += tri[i, 2]
            sl += tri[i, 3]
        n = _add_alpha(A, b, n, s0, s1, s2, sl)
    sq_len = (P[p0, 0] - P[p1, 0]) ** 2 + (P[p0, 1] - P[p1, 1]) ** 2 + (P[p0, 2] - P[p1, 2]) ** 2
    if n < 3:  # boundary and volume optimisation
        H[:, :] = 0.0
        c0 = c1 = c2 = 0.0
        for i in range(nt):
            x, y, z, L = tri[i, 0], tri[i, 1], tri[i, 2], tri[i, 3]
            H[0, 0] += x * x
            H[0, 1] += y * x
            H[0, 2] += z * x
            H[1, 0] += x * y
            H[1, 1] += y * y
            H[1, 2] += z * y
            H[2, 0] += x * z
            H[2, 1] += y * z
            H[2, 2] += z * z
            c0 = c0 - L * x
            c1 = c1 - L * y
            c2 = c2 - L * z
        if nb > 0:
            hb = np.zeros((3, 3))
            cb0 = cb1 = cb2 = 0.0
            for i in range(nb):
                _lt_product(hb, bnd[i, 3], bnd[i, 4], bnd[i, 5], 1.0, True)
                k0, k1, k2 = _cross(bnd[i, 3], bnd[i, 4], bnd[i, 5], bnd[i, 6], bnd[i, 7], bnd[i, 8])
                cb0 += k0
                cb1 += k1
                cb2 += k2
            sbw = 9.0 * wb * sq_len
            for r in range(3):
                for k in range(3):
                    H[r, k] = H[r, k] * wv
            c0, c1, c2 = c0 * wv, c1 * wv, c2 * wv
            for r in range(3):
                for k in range(3):
                    H[r, k] += hb[r, k] * sbw
            c0, c1, c2 = c0 + sbw * cb0, c1 + sbw * cb1, c2 + sbw * cb2
        n = _add_gradient(A, b, n, H, c0, c1, c2)
    if n < 3:  # shape optimisation
        s = float(nl)
        H[:, :] = 0.0
        H[0, 0] = H[1, 1] = H[2, 2] = s
        c0 = c1 = c2 = 0.0
        for i in range(nl):
            c0 = c0 + (0.0 - P[link[i], 0])
            c1 = c1 + (0.0 - P[link[i], 1])
            c2 = c2 + (0.0 - P[link[i], 2])
        n = _add_gradient(A, b, n, H, c0, c1, c2)
    if n < 3:
        return False, 0.0, 0.0, 0.0, 0.0
    # CGAL's determinant and inverse_matrix (MatrixC33.h), then x = inverse(A) b
    m01 = A[0, 0] * A[1, 1] - A[1, 0] * A[0, 1]
    m02 = A[0, 0] * A[2, 1] - A[2, 0] * A[0, 1]
    m12 = A[1, 0] * A[2, 1] - A[2, 0] * A[1, 1]
    det = m01 * A[2, 2] - m02 * A[1, 2] + m12 * A[0, 2]
    if det == 0.0:
        return False, 0.0, 0.0, 0.0, 0.0
    i00 = (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) / det
    i01 = (A[2, 1] * A[0, 2] - A[0, 1] * A[2, 2]) / det
    i02 = (A[0, 1] * A[1, 2] - A[1, 1] * A[0, 2]) / det
    i10 = (A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]) / det
    i11 = (A[0, 0] * A[2, 2] - A[2, 0] * A[0, 2]) / det
    i12 = (A[1, 0] * A[0, 2] - A[0, 0] * A[1, 2]) / det
    i20 = (A[1, 0] * A[2, 1] - A[2, 0] * A[1, 1]) / det
    i21 = (A[2, 0] * A[0, 1] - A[0, 0] * A[2, 1]) / det
    i22 = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) / det
    x = _dot(b[0], b[1], b[2], i00, i01, i02)
    y = _dot(b[0], b[1], b[2], i10, i11, i12)
    z = _dot(b[0], b[1], b[2], i20, i21, i22)
    if not _finite3(x, y, z):
        return False, 0.0, 0.0, 0.0, 0.0
    # cost at (x, y, z)
    bc = 0.0
    for i in range(nb):
        k0, k1, k2 = _cross(bnd[i, 3], bnd[i, 4], bnd[i, 5], bnd[i, 0] - x, bnd[i, 1] - y, bnd[i, 2] - z)
        bc += _dot(k0, k1, k2, k0, k1, k2)
    bc = bc / 4.0
    vc = 0.0
    for i in range(nt):
        f = _dot(tri[i, 0], tri[i, 1], tri[i, 2], x, y, z) - tri[i, 3]
        vc += f * f
    vc = vc / 36.0
    sc = 0.0
    for i in range(nl):
        k = link[i]
        sc += (x - P[k, 0]) ** 2 + (y - P[k, 1]) ** 2 + (z - P[k, 2]) ** 2
    total = wv * vc + wb * bc * sq_len + ws * sc * sq_len * sq_len
    if not np.isfinite(total):
        return False, 0.0, 0.0, 0.0, 0.0
    return True, x, y, z, total
