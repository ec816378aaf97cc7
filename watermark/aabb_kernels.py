"""Compiled kernels of ``watermark.aabb``: libigl's AABB tree and its closest-point query (numba;
nopython, no fast-math: IEEE double in source order).

- ``point_triangle_closest``: libigl's ``point_simplex_squared_distance`` for a triangle (Ericson,
  *Real-Time Collision Detection*, 5.1.5): the closest point by Voronoi regions, then
  ``(p - c).squaredNorm()``, the same operations in the same order;
- ``build_tree``: ``igl::AABB::init`` (libigl v2.6, ``AABB.cpp``): the faces' barycentres ranked per
  axis; a node takes the box of its faces' corners, splits along the box's longest axis (the first
  on a tie) at the median rank, ``(n + 1) // 2`` faces to the left child (libigl keeps their order;
  the tree does not depend on it), and a single face makes a leaf;
- ``refit``: the boxes of moved vertices, and whether ``build_tree`` would build the same nodes;
- ``query``: ``igl::AABB::squared_distance`` for every point: the same recursion (a child whose box
  contains the point first, left before right, then the children by exterior distance, the right
  one first unless the left one is strictly nearer, each only while its distance is below the
  best), a face replacing the best only when strictly closer. So the same faces are measured in
  the same order, and on a tie the same face wins.

The barycentres' ranks with ties are ``watermark.std_sort``'s.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, error_model="numpy")  # numpy error model: x / 0 -> inf, as in C++
#: Stack frames: the halves of a node differ by at most one face, so the depth is log2(faces) + 1.
_DEPTH = 256


@njit(inline="always", **_JIT)
def _dot(x0, x1, x2, y0, y1, y2):
    # Eigen's fixed-size dot product of 3-vectors: (x0 y0 + x1 y1) + x2 y2
    return (x0 * y0 + x1 * y1) + x2 * y2


@njit(inline="always", **_JIT)
def point_triangle_closest(px, py, pz, t):
    """Squared distance of p to the triangle ``t`` (9 coordinates a, b, c) and the closest point:
    ``(d2, cx, cy, cz)``, libigl's ``point_simplex_squared_distance`` operation for operation."""
    a0, a1, a2, b0, b1, b2, c0, c1, c2 = t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8]
    ab0, ab1, ab2 = b0 - a0, b1 - a1, b2 - a2
    ac0, ac1, ac2 = c0 - a0, c1 - a1, c2 - a2
    ap0, ap1, ap2 = px - a0, py - a1, pz - a2
    d1 = _dot(ab0, ab1, ab2, ap0, ap1, ap2)
    d2 = _dot(ac0, ac1, ac2, ap0, ap1, ap2)
    if d1 <= 0.0 and d2 <= 0.0:  # vertex region a
        q0, q1, q2 = a0, a1, a2
    else:
        bp0, bp1, bp2 = px - b0, py - b1, pz - b2
        d3 = _dot(ab0, ab1, ab2, bp0, bp1, bp2)
        d4 = _dot(ac0, ac1, ac2, bp0, bp1, bp2)
        vc = d1 * d4 - d3 * d2
        if d3 >= 0.0 and d4 <= d3:  # vertex region b
            q0, q1, q2 = b0, b1, b2
        elif (a0 != b0 or a1 != b1 or a2 != b2) and vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge ab
            v = d1 / (d1 - d3)
            q0, q1, q2 = a0 + v * ab0, a1 + v * ab1, a2 + v * ab2
        else:
            cp0, cp1, cp2 = px - c0, py - c1, pz - c2
            d5 = _dot(ab0, ab1, ab2, cp0, cp1, cp2)
            d6 = _dot(ac0, ac1, ac2, cp0, cp1, cp2)
            vb = d5 * d2 - d1 * d6
            va = d3 * d6 - d5 * d4
            if d6 >= 0.0 and d5 <= d6:  # vertex region c
                q0, q1, q2 = c0, c1, c2
            elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge ac
                w = d2 / (d2 - d6)
                q0, q1, q2 = a0 + w * ac0, a1 + w * ac1, a2 + w * ac2
            elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # edge bc
                w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
                q0, q1, q2 = b0 + w * (c0 - b0), b1 + w * (c1 - b1), b2 + w * (c2 - b2)
            else:  # interior
                denom = 1.0 / (va + vb + vc)
                v = vb * denom
                w = vc * denom
                q0 = (a0 + ab0 * v) + ac0 * w
                q1 = (a1 + ab1 * v) + ac1 * w
                q2 = (a2 + ab2 * v) + ac2 * w
    e0, e1, e2 = px - q0, py - q1, pz - q2
    return _dot(e0, e1, e2, e0, e1, e2), q0, q1, q2


@njit(**_JIT)
def select_by_key(perm, key, axis, s, e, k):
    """Reorder ``perm[s:e]`` so that ``perm[k]`` holds the element of rank ``k - s`` by
    ``key[:, axis]``, smaller-or-equal ones before it and greater-or-equal ones after (Hoare's
    quickselect, middle pivot: deterministic). Also ``bench.metrics.closest_point``'s tree build."""
    lo, hi = s, e - 1
    while hi > lo:
        pivot = key[perm[(lo + hi) // 2], axis]
        i, j = lo, hi
        while i <= j:
            while key[perm[i], axis] < pivot:
                i += 1
            while key[perm[j], axis] > pivot:
                j -= 1
            if i <= j:
                perm[i], perm[j] = perm[j], perm[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return


@njit(inline="always", **_JIT)
def _face_box(v, faces, f, out, row):
    """``out[row]``: face f's box (lower corner, upper corner), the min and max of its corners."""
    for d in range(3):
        x0, x1, x2 = v[faces[f, 0], d], v[faces[f, 1], d], v[faces[f, 2], d]
        out[row, d] = min(x0, x1, x2)
        out[row, 3 + d] = max(x0, x1, x2)


@njit(inline="always", **_JIT)
def _longest_axis(box, nd):
    """Eigen's ``maxCoeff`` of the box's extents: the first largest."""
    axis = 0
    for d in range(1, 3):
        if box[nd, 3 + d] - box[nd, d] > box[nd, 3 + axis] - box[nd, axis]:
            axis = d
    return axis


@njit(**_JIT)
def build_tree(v, faces, rank):
    """The nodes of ``igl::AABB::init``: ``box`` (nodes, 6: lower, upper corner), ``node`` (nodes, 2):
    the first child (the second follows it) and -1, or -1 and the face of a leaf; and ``axis``, the
    axis each inner node split along. Node 0 is the root; 2 m - 1 nodes for m faces.

    A node's faces are a run of ``elements``; their boxes (``fbox``) move with them, so a node's box
    is a sequential scan. The split partitions the run in place by rank (libigl keeps the faces'
    order on each side; the tree does not depend on it: a node's box, longest axis and median
    rank are functions of its set of faces), so no buffer of half the faces is needed."""
    m = faces.shape[0]
    n_nodes = 2 * m - 1
    box = np.empty((n_nodes, 6))
    node = np.full((n_nodes, 2), -1, np.int32)
    axis_of = np.full(n_nodes, -1, np.int8)
    elements = np.arange(m).astype(np.int32)
    fbox = np.empty((m, 6))
    for f in range(m):
        _face_box(v, faces, f, fbox, f)
    sel = np.empty(m, np.int32)
    stack = np.empty((_DEPTH, 3), np.int64)  # node, first element, end (the tree is balanced)
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, m
    sp, used = 1, 1
    while sp > 0:
        sp -= 1
        nd, s, e = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        for d in range(3):
            lo, hi = fbox[s, d], fbox[s, 3 + d]
            for k in range(s + 1, e):
                lo = min(lo, fbox[k, d])
                hi = max(hi, fbox[k, 3 + d])
            box[nd, d], box[nd, 3 + d] = lo, hi
        if e - s == 1:
            node[nd, 1] = elements[s]
            continue
        axis = _longest_axis(box, nd)
        axis_of[nd] = axis
        n = e - s
        sel[:n] = elements[s:e]
        select_by_key(sel, rank, axis, 0, n, (n - 1) // 2)
        med = rank[sel[(n - 1) // 2], axis]  # ranks are distinct: one median
        i, j = s, e - 1
        while True:  # ranks <= med to the front, the others to the back, each face's box with it
            while i <= j and rank[elements[i], axis] <= med:
                i += 1
            while i <= j and rank[elements[j], axis] > med:
                j -= 1
            if i >= j:
                break
            elements[i], elements[j] = elements[j], elements[i]
            for c in range(6):
                fbox[i, c], fbox[j, c] = fbox[j, c], fbox[i, c]
            i += 1
            j -= 1
        nl = i - s
        node[nd, 0] = used
        used += 2
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = used - 1, s + nl, e
        stack[sp + 1, 0], stack[sp + 1, 1], stack[sp + 1, 2] = used - 2, s, s + nl
        sp += 2
    return box, node, axis_of


@njit(**_JIT)
def refit(v, faces, rank, box, node, axis_of):
    """Recompute ``box`` for moved vertices whose barycentre ranks are ``rank``, bottom-up (a child's
    index is above its parent's): the minima and maxima the build's scans give. True when
    ``build_tree`` would build these very nodes: at every inner node the longest axis is the one it
    split along, and along it every face of the left child ranks below every face of the right one
    (the same faces on each side: the tree is a function of those sets). False leaves ``box`` stale."""
    n_nodes = box.shape[0]
    lo_rank = np.empty((n_nodes, 3), np.int32)
    hi_rank = np.empty((n_nodes, 3), np.int32)
    for nd in range(n_nodes - 1, -1, -1):
        a = node[nd, 0]
        if a < 0:
            f = node[nd, 1]
            _face_box(v, faces, f, box, nd)
            for d in range(3):
                lo_rank[nd, d] = hi_rank[nd, d] = rank[f, d]
            continue
        for d in range(3):
            box[nd, d] = min(box[a, d], box[a + 1, d])
            box[nd, 3 + d] = max(box[a, 3 + d], box[a + 1, 3 + d])
            lo_rank[nd, d] = min(lo_rank[a, d], lo_rank[a + 1, d])
            hi_rank[nd, d] = max(hi_rank[a, d], hi_rank[a + 1, d])
        axis = axis_of[nd]
        if _longest_axis(box, nd) != axis or not hi_rank[a, axis] < lo_rank[a + 1, axis]:
            return False
    return True


@njit(inline="always", **_JIT)
def _contains(box, nd, px, py, pz):
    return (box[nd, 0] <= px and box[nd, 1] <= py and box[nd, 2] <= pz
            and px <= box[nd, 3] and py <= box[nd, 4] and pz <= box[nd, 5])


@njit(inline="always", **_JIT)
def _exterior_sqr(box, nd, px, py, pz):
    """Eigen's ``AlignedBox::squaredExteriorDistance``, its order of operations."""
    dist2 = 0.0
    for d in range(3):
        x = px if d == 0 else (py if d == 1 else pz)
        if box[nd, d] > x:
            aux = box[nd, d] - x
            dist2 += aux * aux
        elif x > box[nd, 3 + d]:
            aux = x - box[nd, 3 + d]
            dist2 += aux * aux
    return dist2


@njit(inline="always", **_JIT)
def _wanted(is_left, seen, dl, dr, best):
    """A child not looked at yet whose box is nearer than the best so far."""
    if is_left:
        return not seen & 1 and dl < best
    return not seen & 2 and dr < best


@njit(**_JIT)
def query(points, v, faces, box, node, sqr_d, face, closest, i0, i1):
    """``igl::AABB::squared_distance`` of the points [i0, i1): the recursion run on an explicit
    stack whose frames remember which step of a node comes next."""
    st_node = np.empty(_DEPTH, np.int64)
    st_step = np.empty(_DEPTH, np.int64)
    st_dl = np.empty(_DEPTH)
    st_dr = np.empty(_DEPTH)
    st_seen = np.empty(_DEPTH, np.int64)  # bit 1: left child looked at, bit 2: right child
    t = np.empty(9)
    for i in range(i0, i1):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        best = np.inf
        bi = -1
        cx = cy = cz = 0.0
        st_node[0], st_step[0], st_seen[0] = 0, 0, 0
        sp = 1
        while sp > 0:
            top = sp - 1
            nd = st_node[top]
            a = node[nd, 0]
            if a < 0:  # a leaf
                f = node[nd, 1]
                for c in range(3):
                    for d in range(3):
                        t[3 * c + d] = v[faces[f, c], d]
                dd, qx, qy, qz = point_triangle_closest(px, py, pz, t)
                if dd < best:
                    best, bi, cx, cy, cz = dd, f, qx, qy, qz
                sp -= 1
                continue
            b = a + 1
            step = st_step[top]
            push = -1
            if step == 0:  # a child whose box holds the point must be looked at: left, then right
                step = 1
                if _contains(box, a, px, py, pz):
                    push = a
            if push < 0 and step == 1:
                step = 2
                if _contains(box, b, px, py, pz):
                    push = b
            if push < 0 and step == 2:
                st_dl[top] = _exterior_sqr(box, a, px, py, pz)
                st_dr[top] = _exterior_sqr(box, b, px, py, pz)
                step = 3
            for at in (3, 4):  # the nearer child first (the right one unless the left is nearer), then the other
                if push < 0 and step == at:
                    step = at + 1
                    c = a if (st_dl[top] < st_dr[top]) == (at == 3) else b
                    if _wanted(c == a, st_seen[top], st_dl[top], st_dr[top], best):
                        push = c
            st_step[top] = step
            if push < 0:
                sp -= 1
                continue
            st_seen[top] |= 1 if push == a else 2
            st_node[sp], st_step[sp], st_seen[sp] = push, 0, 0
            sp += 1
        sqr_d[i] = best
        face[i] = bi
        closest[i, 0], closest[i, 1], closest[i, 2] = cx, cy, cz
