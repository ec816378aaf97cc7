"""Exact closest-point queries of points against a triangle mesh, in libigl's floats.

The squared distance of a point to a surface is the smallest point-triangle distance over all
faces. Every candidate's distance here is computed by the arithmetic of libigl's
``point_simplex_squared_distance`` (Ericson, *Real-Time Collision Detection*, 5.1.5), operation
for operation and in libigl's float order, and no face that could hold the minimum is skipped,
so the result is libigl's ``AABB.squared_distance`` bit for bit (``tests/test_distance_bounded.py``).
Two search structures, both starting every query with a known upper bound (the distance to the
face that was closest to the previous query; queries are visited in an order that keeps
consecutive ones close together) and skipping every face whose bounding box is farther than
the bound (inflated by ``_REL_SLACK`` and an absolute slack of 1e-10 of the coordinates' scale,
far beyond rounding):

- :class:`CellGrid`: faces listed per cell of a uniform grid. Fastest for points near the
  surface (the attacked copy of a mesh against its original); gives up (NaN) on a point whose
  bound spans more than ``GRID_MAX_SPAN`` cells per axis.
- :class:`FaceTree`: a bounding-volume hierarchy (median splits along the longest axis of the
  face centroids, at most ``TREE_LEAF`` faces per leaf), for the points the grid gives up on
  (a translated, rotated or scaled copy: every sample far from the other surface). It replaces
  libigl's AABB search there, which takes no starting bound: about 4 us per query on a
  translated Bunny against about 0.3 us here (``docs/performance.md``).

Hand-written (numba) because no maintained package offers exact float64 point-triangle queries
with a per-query upper bound: libigl's Python binding takes no bound, and BVH libraries answer
in float32 or with their own arithmetic (not libigl's floats).
"""
from __future__ import annotations

import numpy as np

from watermark.threads import run_in_ranges

from .closest_point_kernels import build_tree, cell_order, fill_cells, grid_search, njit, tree_search  # noqa: F401 (njit: None without numba)

#: Grid cell edge, in mean face-bounding-box extents (measured: 0.5-2 are within 10 %).
GRID_CELL = 1.0
#: A point whose grid search block would exceed this many cells per axis is left to the tree.
GRID_MAX_SPAN = 5
#: At most this many cells per face (and 32 listings per face): ``h`` grows until both hold.
CELLS_PER_FACE = 8
#: Faces per leaf of :class:`FaceTree` (at most).
TREE_LEAF = 4
#: Bounds are inflated by this relative amount (and an absolute ``1e-10 x`` the coordinates'
#: scale) before pruning: a face is skipped only when it is provably farther, far beyond rounding.
_REL_SLACK = 1e-9
#: Queries below this count run on one thread.
_THREADED_FROM = 50_000


class CellGrid:
    """Faces of one mesh listed per cell of a uniform grid, for exact closest-point queries.

    Cells are cubes of edge ``h`` (``GRID_CELL`` x the mean face bounding-box extent, enlarged
    until the grid has at most ``8 x faces`` cells and ``32 x faces`` listings) over the faces'
    bounding box; a face is listed in every cell its bounding box overlaps (with a margin of
    1e-6 cells against rounding). With ``inline`` each listing carries its face's bounding box
    and corners (a cell's candidates are read from contiguous memory: faster queries, about 3 x
    the memory and a longer build; used for the cached reference), else listings are face ids.
    Cell starts and listings are 32-bit integers below 67 M faces."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, inline: bool = False):
        tri, flo, fhi = _face_boxes(vertices, faces)
        self.origin = flo.min(axis=0)
        extent = fhi.max(axis=0) - self.origin
        m = len(faces)
        h = GRID_CELL * float(np.mean((fhi - flo).max(axis=1)))
        if not h > 0:
            h = float(extent.max()) or 1.0
        while True:
            dims = np.floor(extent / h).astype(np.int64) + 1
            index = np.int32 if dims.max() < 2**31 else np.int64  # cell indices per axis: half the memory
            lo = np.clip(np.floor((flo - self.origin) / h - 1e-6), 0, dims - 1).astype(index)
            hi = np.clip(np.floor((fhi - self.origin) / h + 1e-6), 0, dims - 1).astype(index)
            listings = int(np.prod((hi - lo + 1).astype(np.int64), axis=1).sum())
            if np.prod(dims.astype(np.float64)) <= max(CELLS_PER_FACE * m, 4096) and listings <= 32 * m + 4096:
                break
            h *= 1.5
        self.h, self.dims = h, dims
        # 32-bit listings (half the memory) while the listings, at most 32 m + 4096, fit
        entry_type = np.int32 if 32 * m + 4096 < 2**31 else np.int64
        self.start, entry_face = fill_cells(lo, hi, dims, np.zeros(int(np.prod(dims)) + 1, entry_type))
        del lo, hi
        if inline:  # each listing carries its face's box and corners: a cell's candidates are contiguous
            self.ids = np.arange(len(entry_face), dtype=entry_type)
            self.lo, self.hi, self.tri = flo[entry_face], fhi[entry_face], tri[entry_face]
        else:
            self.ids, self.lo, self.hi, self.tri = entry_face, flo, fhi, tri
        self.slack = _slack(flo, fhi)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.start, self.ids, self.lo, self.hi, self.tri))

    def order(self, points: np.ndarray) -> np.ndarray:
        """A permutation of ``points`` that visits them cell by cell (``cell_order``)."""
        return cell_order(_read_only_view(points), self.origin, self.h, self.dims)

    def squared_distances(self, points: np.ndarray, order: np.ndarray | None = None,
                          threads: int | None = None) -> np.ndarray:
        """Squared distance of every point to the mesh: NaN where the search gave up (the point's
        bound spans more than ``GRID_MAX_SPAN`` cells per axis); libigl's floats elsewhere."""
        points = _read_only_view(points)
        order = self.order(points) if order is None else _read_only_view(order, np.int64)
        out = np.empty(len(points))
        args = (points, order, self.origin, self.h, self.dims, self.start, self.ids, self.lo, self.hi, self.tri,
                self.slack, _REL_SLACK, GRID_MAX_SPAN, out)
        run_in_ranges(grid_search, args, len(points), threads, _THREADED_FROM)  # a range starts without a warm bound
        return out


def _face_boxes(v: np.ndarray, faces: np.ndarray):
    """Every face's corners ((m, 9): a, b, c) and bounding box (lower, upper corners)."""
    tri = v[faces].reshape(len(faces), 9)
    c0, c1, c2 = tri[:, 0:3], tri[:, 3:6], tri[:, 6:9]
    return tri, np.minimum(np.minimum(c0, c1), c2), np.maximum(np.maximum(c0, c1), c2)


def _slack(flo: np.ndarray, fhi: np.ndarray) -> float:
    """Absolute slack on squared distances: (1e-10 x the coordinates' scale)^2."""
    scale = max(float(np.abs(flo).max()), float(np.abs(fhi).max())) + float((fhi.max(axis=0) - flo.min(axis=0)).max())
    return (1e-10 * scale) ** 2


class FaceTree:
    """Bounding-volume hierarchy over the faces of one mesh, for exact closest-point queries.

    Built top-down: a node's faces are split at the median of their centroids along the longest
    axis of the centroids' box (a deterministic quickselect), down to at most ``TREE_LEAF``
    faces per leaf; the leaves' faces are stored in tree order with their boxes and corners. A
    query visits the nodes whose box is within its bound, the nearer child first."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        tri, flo, fhi = _face_boxes(np.ascontiguousarray(vertices, dtype=np.float64), faces)
        centroid = (flo + fhi) * 0.5
        self.node_lo, self.node_hi, self.left, self.first, self.count, perm = build_tree(flo, fhi, centroid, TREE_LEAF)
        self.lo, self.hi = flo[perm], fhi[perm]
        self.tri = tri[perm]  # (m, 9): a, b, c, in tree order
        self.slack = _slack(flo, fhi)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.node_lo, self.node_hi, self.left, self.first, self.count,
                                      self.lo, self.hi, self.tri))

    def squared_distances(self, points: np.ndarray, order: np.ndarray | None = None,
                          threads: int | None = None) -> np.ndarray:
        """Squared distance to the mesh (libigl's floats) of the points ``order`` names, in that
        visiting order (default all; any order gives the same floats, nearby consecutive points
        are faster). Entries of points ``order`` does not name are left undefined."""
        points = _read_only_view(points)
        order = np.arange(len(points)) if order is None else np.ascontiguousarray(order, dtype=np.int64)
        out = np.empty(len(points))
        args = (points, order, self.node_lo, self.node_hi, self.left, self.first, self.count, self.lo, self.hi,
                self.tri, self.slack, _REL_SLACK, out)
        run_in_ranges(tree_search, args, len(order), threads, _THREADED_FROM)
        return out


def _read_only_view(a: np.ndarray, dtype=np.float64) -> np.ndarray:
    """A read-only C-contiguous view (numba compiles one signature per array type: the cached
    samples and their order are read-only, so every query array is made so)."""
    view = np.ascontiguousarray(a, dtype=dtype).view()
    view.setflags(write=False)
    return view
