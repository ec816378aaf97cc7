"""The compiled kernels of ``bench.metrics.closest_point`` (numba; nopython, no fast-math: IEEE
double in source order).

- ``point_triangle_sqr``: libigl's ``point_simplex_squared_distance`` (Ericson, *Real-Time
  Collision Detection*, 5.1.5), operation for operation in libigl's float order (the kernel of
  ``watermark.aabb_kernels``);
- ``fill_cells``, ``cell_order``, ``grid_search``: the uniform grid's listing, visiting order and
  bounded search (``CellGrid``);
- ``build_tree``, ``tree_search``: the bounding-volume hierarchy's build (deterministic
  quickselect median splits) and bounded depth-first search (``FaceTree``).

Every kernel is ``None`` without numba (callers then use libigl: the same floats).
"""
from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency
    njit = None

point_triangle_sqr = fill_cells = cell_order = grid_search = build_tree = tree_search = None


if njit is not None:
    from watermark.aabb_kernels import point_triangle_closest, select_by_key

    _JIT = dict(cache=True, nogil=True, error_model="numpy")  # numpy error model: x / 0 -> inf, as in C++

    @njit(inline="always", **_JIT)
    def point_triangle_sqr(px, py, pz, t):
        """Squared distance of p to the triangle ``t`` (9 coordinates a, b, c): libigl's
        ``point_simplex_squared_distance``, the same operations in the same order
        (``watermark.aabb_kernels.point_triangle_closest``, whose closest point is not needed here)."""
        return point_triangle_closest(px, py, pz, t)[0]

    @njit(**_JIT)
    def fill_cells(lo, hi, dims, start):
        """CSR of cells -> faces: ``start`` (cells + 1, zeros on entry; its integer type is the
        listing's) and the face of every listing, faces in increasing order within a cell. One
        array of cells + 1: the counts, summed in place into the cells' ends, then moved down to
        their starts as the faces are placed from the last."""
        ny, nz = dims[1], dims[2]
        n_cells = dims[0] * ny * nz
        for f in range(lo.shape[0]):
            for x in range(lo[f, 0], hi[f, 0] + 1):
                for y in range(lo[f, 1], hi[f, 1] + 1):
                    for z in range(lo[f, 2], hi[f, 2] + 1):
                        start[(x * ny + y) * nz + z] += 1
        total = 0
        for c in range(n_cells + 1):  # start[c]: the end of cell c; start[n_cells]: every listing
            total += start[c]
            start[c] = total
        entry = np.empty(total, start.dtype)
        for f in range(lo.shape[0] - 1, -1, -1):
            for x in range(lo[f, 0], hi[f, 0] + 1):
                for y in range(lo[f, 1], hi[f, 1] + 1):
                    for z in range(lo[f, 2], hi[f, 2] + 1):
                        c = (x * ny + y) * nz + z
                        start[c] -= 1
                        entry[start[c]] = f
        return start, entry

    @njit(inline="always", **_JIT)
    def _cell_of(x, o, h, n):
        return min(max(int(math.floor((x - o) / h)), 0), n - 1)

    @njit(**_JIT)
    def cell_order(points, origin, h, dims):
        """The points by cell, each cell's in index order: a counting sort over the cells, or,
        when the grid has more than 4 cells a point, a stable sort of the cell keys (the same
        permutation without two arrays of cells + 1: 1 GB for the grid of an 8 M-face mesh)."""
        ny, nz = dims[1], dims[2]
        n = points.shape[0]
        n_cells = dims[0] * ny * nz
        key = np.empty(n, np.int64)
        for i in range(n):
            key[i] = ((_cell_of(points[i, 0], origin[0], h, dims[0]) * ny + _cell_of(points[i, 1], origin[1], h, ny))
                      * nz + _cell_of(points[i, 2], origin[2], h, nz))
        if n_cells > 4 * n:
            return np.argsort(key, kind="mergesort")
        counts = np.zeros(n_cells + 1, np.int64)
        for i in range(n):
            counts[key[i] + 1] += 1
        pos = np.cumsum(counts)
        order = np.empty(n, np.int64)
        for i in range(n):
            order[pos[key[i]]] = i
            pos[key[i]] += 1
        return order

    @njit(inline="always", **_JIT)
    def _scan_cell(px, py, pz, c, start, ids, lo, hi, tri, best, bj, thr, slack, rel, done):
        for k in range(start[c], start[c + 1]):
            j = ids[k]
            if j == done:  # the warm start's face (listing), already measured
                continue
            bx = max(lo[j, 0] - px, px - hi[j, 0], 0.0)
            by = max(lo[j, 1] - py, py - hi[j, 1], 0.0)
            bz = max(lo[j, 2] - pz, pz - hi[j, 2], 0.0)
            if bx * bx + by * by + bz * bz > thr:  # the face's box is beyond the bound
                continue
            d = point_triangle_sqr(px, py, pz, tri[j])
            if d < best:
                best = d
                bj = j
                thr = min(thr, d * (1.0 + rel) + slack)
        return best, bj, thr

    @njit(inline="always", **_JIT)
    def _wall(px, py, pz, x0, x1, y0, y1, z0, z1, ox, oy, oz, h, nx, ny, nz):
        """Distance from p to the walls of the block of cells [x0, x1] x [y0, y1] x [z0, z1] that
        have cells behind them (inf when none has): every point nearer than that is in the block."""
        wall = np.inf
        if x0 > 0:
            wall = min(wall, px - (ox + x0 * h))
        if x1 < nx - 1:
            wall = min(wall, ox + (x1 + 1) * h - px)
        if y0 > 0:
            wall = min(wall, py - (oy + y0 * h))
        if y1 < ny - 1:
            wall = min(wall, oy + (y1 + 1) * h - py)
        if z0 > 0:
            wall = min(wall, pz - (oz + z0 * h))
        if z1 < nz - 1:
            wall = min(wall, oz + (z1 + 1) * h - pz)
        return wall

    @njit(**_JIT)
    def grid_search(points, order, origin, h, dims, start, ids, lo, hi, tri, slack, rel, max_span, out, i0, i1):
        """``out[order[i]]`` for i in [i0, i1): the smallest squared point-triangle distance.

        Bound: the distance to the previous query's closest face (an upper bound on the minimum),
        inflated by ``rel`` and ``slack``; a face is skipped when its bounding box is farther.
        First the query's own cell; if the bound reaches beyond that cell's walls, every cell
        overlapping the bound's box (all faces within the bound have a box overlapping one). When
        there is no bound yet, or that box would be wider than ``max_span`` cells, the block of
        ``max_span`` cells around the query is searched instead, and the answer kept if the bound
        found there lies inside the block (it is exact then), else NaN (left to the tree); after
        such a NaN, the next queries that find no bound of that width are NaN at once, until one
        is answered (a run of queries far from the surface costs one block search)."""
        nx, ny, nz = dims[0], dims[1], dims[2]
        ox, oy, oz = origin[0], origin[1], origin[2]
        bj = -1
        gave_up = False
        for i in range(i0, i1):
            q = order[i]
            px, py, pz = points[q, 0], points[q, 1], points[q, 2]
            best = np.inf
            thr = np.inf
            if bj >= 0:  # warm start from the previous (nearby) query's closest face
                best = point_triangle_sqr(px, py, pz, tri[bj])
                thr = best * (1.0 + rel) + slack
            cx, cy, cz = _cell_of(px, ox, h, nx), _cell_of(py, oy, h, ny), _cell_of(pz, oz, h, nz)
            c0 = (cx * ny + cy) * nz + cz
            warm = bj
            best, bj, thr = _scan_cell(px, py, pz, c0, start, ids, lo, hi, tri, best, bj, thr, slack, rel, warm)
            rho = _wall(px, py, pz, cx, cx, cy, cy, cz, cz, ox, oy, oz, h, nx, ny, nz)
            if rho > 0.0 and thr <= rho * rho:
                out[q] = best
                gave_up = False
                continue
            r = math.sqrt(thr)
            reach = max_span * h * 0.5
            clamped = not r <= reach  # no bound yet, or one wider than max_span cells
            if clamped:
                if gave_up:  # the previous query was far from the surface: so is this one, likely
                    out[q] = np.nan
                    continue
                r = reach
            x0, x1 = _cell_of(px - r, ox, h, nx), _cell_of(px + r, ox, h, nx)
            y0, y1 = _cell_of(py - r, oy, h, ny), _cell_of(py + r, oy, h, ny)
            z0, z1 = _cell_of(pz - r, oz, h, nz), _cell_of(pz + r, oz, h, nz)
            for x in range(x0, x1 + 1):
                dx = max(ox + x * h - px, px - (ox + (x + 1) * h), 0.0)
                for y in range(y0, y1 + 1):
                    dy = max(oy + y * h - py, py - (oy + (y + 1) * h), 0.0)
                    for z in range(z0, z1 + 1):
                        c = (x * ny + y) * nz + z
                        if c == c0:
                            continue
                        dz = max(oz + z * h - pz, pz - (oz + (z + 1) * h), 0.0)
                        if dx * dx + dy * dy + dz * dz > thr:
                            continue
                        best, bj, thr = _scan_cell(px, py, pz, c, start, ids, lo, hi, tri, best, bj, thr, slack, rel,
                                                   warm)
            if clamped:  # exact only if the bound found fits inside the block searched
                wall = _wall(px, py, pz, x0, x1, y0, y1, z0, z1, ox, oy, oz, h, nx, ny, nz)
                if not (best < np.inf and wall > 0.0 and thr <= wall * wall):
                    out[q] = np.nan
                    gave_up = True
                    continue
            gave_up = False
            out[q] = best if best < np.inf else np.nan

    @njit(inline="always", **_JIT)
    def _box_sqr(px, py, pz, lo, hi, j):
        bx = max(lo[j, 0] - px, px - hi[j, 0], 0.0)
        by = max(lo[j, 1] - py, py - hi[j, 1], 0.0)
        bz = max(lo[j, 2] - pz, pz - hi[j, 2], 0.0)
        return bx * bx + by * by + bz * bz

    @njit(**_JIT)
    def build_tree(flo, fhi, centroid, leaf):
        """Nodes of the median-split hierarchy: boxes, first child (-1 for a leaf; the second
        child follows it), and each leaf's range in ``perm`` (faces in tree order)."""
        m = flo.shape[0]
        cap = max(2 * m, 1)
        node_lo = np.empty((cap, 3))
        node_hi = np.empty((cap, 3))
        left = np.full(cap, -1, np.int64)
        first = np.zeros(cap, np.int64)
        count = np.zeros(cap, np.int64)
        perm = np.arange(m)
        stack = np.empty((128, 3), np.int64)
        stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, m
        sp, n_nodes = 1, 1
        while sp > 0:
            sp -= 1
            node, s, e = stack[sp, 0], stack[sp, 1], stack[sp, 2]
            blo = np.full(3, np.inf)
            bhi = np.full(3, -np.inf)
            clo = np.full(3, np.inf)
            chi = np.full(3, -np.inf)
            for i in range(s, e):
                f = perm[i]
                for d in range(3):
                    blo[d] = min(blo[d], flo[f, d])
                    bhi[d] = max(bhi[d], fhi[f, d])
                    clo[d] = min(clo[d], centroid[f, d])
                    chi[d] = max(chi[d], centroid[f, d])
            node_lo[node], node_hi[node] = blo, bhi
            if e - s <= leaf:
                first[node], count[node] = s, e - s
                continue
            axis = 0
            for d in range(1, 3):
                if chi[d] - clo[d] > chi[axis] - clo[axis]:
                    axis = d
            mid = (s + e) // 2
            select_by_key(perm, centroid, axis, s, e, mid)
            child = n_nodes
            n_nodes += 2
            left[node] = child
            stack[sp, 0], stack[sp, 1], stack[sp, 2] = child + 1, mid, e
            stack[sp + 1, 0], stack[sp + 1, 1], stack[sp + 1, 2] = child, s, mid
            sp += 2
        return (node_lo[:n_nodes].copy(), node_hi[:n_nodes].copy(), left[:n_nodes].copy(),
                first[:n_nodes].copy(), count[:n_nodes].copy(), perm)

    @njit(**_JIT)
    def tree_search(points, order, node_lo, node_hi, left, first, count, lo, hi, tri, slack, rel, out, i0, i1):
        """``out[order[i]]`` for i in [i0, i1): the smallest squared point-triangle distance.

        Bound: the distance to the previous query's closest face, inflated by ``rel`` and
        ``slack``; a node or face whose box is farther is skipped, the nearer child is visited
        first (depth first, a stack of nodes with their box distances)."""
        stack = np.empty(256, np.int64)
        stack_d = np.empty(256)
        bj = -1
        for i in range(i0, i1):
            q = order[i]
            px, py, pz = points[q, 0], points[q, 1], points[q, 2]
            best = np.inf
            thr = np.inf
            if bj >= 0:
                best = point_triangle_sqr(px, py, pz, tri[bj])
                thr = best * (1.0 + rel) + slack
            warm = bj
            stack[0] = 0
            stack_d[0] = _box_sqr(px, py, pz, node_lo, node_hi, 0)
            sp = 1
            while sp > 0:
                sp -= 1
                if stack_d[sp] > thr:
                    continue
                node = stack[sp]
                child = left[node]
                if child < 0:
                    for j in range(first[node], first[node] + count[node]):
                        if j == warm or _box_sqr(px, py, pz, lo, hi, j) > thr:
                            continue
                        d = point_triangle_sqr(px, py, pz, tri[j])
                        if d < best:
                            best = d
                            bj = j
                            thr = min(thr, d * (1.0 + rel) + slack)
                    continue
                dl = _box_sqr(px, py, pz, node_lo, node_hi, child)
                dr = _box_sqr(px, py, pz, node_lo, node_hi, child + 1)
                if dl <= dr:  # push the farther child first: the nearer one is searched first
                    near, far, dn, df = child, child + 1, dl, dr
                else:
                    near, far, dn, df = child + 1, child, dr, dl
                if df <= thr:
                    stack[sp], stack_d[sp] = far, df
                    sp += 1
                if dn <= thr:
                    stack[sp], stack_d[sp] = near, dn
                    sp += 1
            out[q] = best if best < np.inf else np.nan
