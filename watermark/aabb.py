"""Closest points on a triangle mesh as libigl's ``igl.point_mesh_squared_distance`` finds them.

The extraction's resynchronisation (``watermark.align``) asks, for every query point, the closest
point of the tested surface and the face it lies on. libigl builds an AABB tree for every call
and searches it point by point; where several faces are equally close (a point whose closest
point is a vertex or an edge shared by several faces) the face it returns is the first its
traversal meets. The refined alignment reads that face's normal, so the face matters, not only
the distance.

:class:`AABB` builds the same tree and runs the same traversal compiled (``watermark.aabb_kernels``),
so it returns libigl's squared distances, faces and closest points bit for bit, ties included
(``tests/test_aabb.py`` compares the three arrays with libigl's). libigl ranks the faces'
barycentres by ``std::sort``; where two share a coordinate (a scan's quantised coordinates) the
rank is the one libstdc++'s introsort gives, reproduced step for step (``watermark.std_sort``).
libigl itself answers on non-finite coordinates and on fewer than four faces.

What it saves (``docs/performance.md``): libigl's tree is a node object per face and per inner
node (about 80 bytes each, 2.2 GB for the 8 M faces of a subdivided million-vertex mesh); here
it is 57 bytes a node in three arrays (box, children or face, split axis), with the triangles
read through the face list. And
:meth:`AABB.move` keeps the nodes of a tree whose vertices moved when libigl would build the same
nodes (the same split axes, and the same faces on either side of every split), refitting only their boxes: the refined
alignment's iterations move the mesh by a small similarity each time.

Hand-written (numba) because libigl's Python binding gives no access to its tree.
"""
from __future__ import annotations

import numpy as np

from .aabb_kernels import build_tree, query, refit
from .std_sort import std_sort_order
from .threads import run_in_ranges

#: Queries below this count run on one thread.
_THREADED_FROM = 10_000


class AABB:
    """libigl's AABB tree over the faces of (vertices, faces), for :meth:`squared_distance`."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, _ranks=None):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.ranks = _ranks if _ranks is not None else _barycentre_ranks(self.vertices, self.faces)
        self.box = self.node = self.axis = None
        if self.ranks is not None:
            self.box, self.node, self.axis = build_tree(self.vertices, self.faces, self.ranks)

    def move(self, vertices: np.ndarray) -> None:
        """Make this the tree of the same faces over ``vertices``: the same nodes with their boxes
        refitted in place when libigl would build these nodes, else a new build."""
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        ranks = _barycentre_ranks(v, self.faces)
        if ranks is None or self.ranks is None or not refit(v, self.faces, ranks, self.box, self.node, self.axis):
            self.__init__(v, self.faces, ranks)  # (a failed refit left the boxes stale)
            return
        self.vertices, self.ranks = v, ranks

    def squared_distance(self, points: np.ndarray, threads: int | None = None):
        """``(sqr_d, face, closest)`` of every point: libigl's ``point_mesh_squared_distance``.
        ``threads``: the queries split over that many threads (default ``threads.default_threads``;
        each answer is the same)."""
        p = np.ascontiguousarray(points, dtype=np.float64)
        if self.ranks is None or not np.isfinite(p).all():
            return _libigl(p, self.vertices, self.faces)
        sqr_d = np.empty(len(p))
        face = np.empty(len(p), dtype=np.int64)
        closest = np.empty((len(p), 3))
        run_in_ranges(query, (p, self.vertices, self.faces, self.box, self.node, sqr_d, face, closest), len(p),
                      threads, _THREADED_FROM)
        return sqr_d, face, closest


def point_mesh_squared_distance(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                                threads: int | None = None):
    """``(sqr_d, face, closest)``: ``igl.point_mesh_squared_distance(points, vertices, faces)``."""
    return AABB(vertices, faces).squared_distance(points, threads)


def _barycentre_ranks(v: np.ndarray, faces: np.ndarray) -> np.ndarray | None:
    """(m, 3) int32: the rank of every face's barycentre along each axis, as libigl's
    ``barycenter`` and ``sort`` give it (``std::sort`` of the indices by value: where two
    barycentres share a coordinate, the order libstdc++'s introsort leaves them in,
    ``watermark.std_sort``); None when libigl must build the tree itself (fewer than four
    faces: libigl sorts 2 and 3 rows its own way; a non-finite coordinate)."""
    if len(faces) < 4 or not np.isfinite(v).all():
        return None
    bc = (v[faces[:, 0]] + v[faces[:, 1]] + v[faces[:, 2]]) / 3.0  # libigl: ((0 + a) + b + c) / 3
    ranks = np.empty(bc.shape, dtype=np.int32)
    rows = np.arange(len(faces), dtype=np.int32)
    for d in range(3):
        column = np.ascontiguousarray(bc[:, d])
        order = np.argsort(column)
        if not (np.diff(column[order]) > 0).all():  # equal keys: their order is std::sort's
            order = std_sort_order(column)
        ranks[order, d] = rows
    return ranks


def _libigl(p: np.ndarray, v: np.ndarray, f: np.ndarray):
    import igl

    sqr_d, face, closest = igl.point_mesh_squared_distance(p, v, f)
    return sqr_d, np.asarray(face, dtype=np.int64), closest
