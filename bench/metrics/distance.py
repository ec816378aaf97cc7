"""Geometric distortion between two meshes: MRMS and Hausdorff distance, measured like Metro.

Metro (vcglib ``apps/metro``, Cignoni et al. 1998) samples the surface of one mesh and takes,
for every sample, the distance to the closest point of the other surface; RMS, mean and max of
those distances in both directions give MRMS (the larger RMS) and the symmetric Hausdorff
distance (the larger max). This module reproduces Metro's *default* sampling exactly and
measures the exact point-to-surface distance of every sample, in double precision, with no
cut-off (see "Distance queries" below), so its numbers agree with Metro's to the digits Metro
prints (see ``tests/test_distance.py``).

Metro's default sampling, for a budget of ``10 * max(faces of the two meshes)`` samples, is
deterministic (no random numbers are involved):

1. every vertex referenced by a face;
2. the unique edges, sorted by vertex index, each sampled at evenly spaced interior points,
   ``sqrt(budget_left / area)`` samples per unit length, the fractional part carried over to
   the next edge;
3. "similar triangles" face sampling: ``budget_left / area`` samples per unit area, carried
   over from face to face; a face owed ``n`` samples gets the interior nodes of a regular
   triangular grid with ``k = int((sqrt(1 + 8 n) + 5) / 2)`` nodes per side.

Metro computes the face budget by subtracting its running sample count (vertices + edges) from
a budget that already had the vertex samples removed, so the vertex samples are subtracted
twice; that is reproduced on purpose (with the "corrected" budget the RMS comes out up to 0.9 %
below Metro's, because it shifts weight from vertices and edges, where a vertex displacement
shows fully, to face interiors).

Why not pymeshlab's ``get_hausdorff_distance`` sampling: with ``samplevert``/``sampleedge``/
``sampleface`` it takes all vertices plus ``samplenum`` edge samples plus ``samplenum`` Monte Carlo
face samples; the Monte Carlo part draws from a process-wide random generator that has no seed
parameter, so two calls in one process give different numbers, and its vertex/edge/face
proportions differ from Metro's (MRMS 0.6-4.7 % below Metro on the reference pairs). With
``engine="pymeshlab"`` the filter only measures: the samples are handed to it as a point cloud.
It rounds each distance to float32 (relative error <= 6e-8; sums are in double).

Distance queries (issue 15, ``docs/performance.md``). The distance of a sample to a surface is
the smallest point-triangle distance over all faces. Two engines give the *same floats*:

- ``igl``: libigl's AABB tree search (``igl.AABB.squared_distance``) for every sample;
- ``grid`` (default): the bounded searches of ``bench.metrics.closest_point``: a uniform grid
  of cells, each listing the faces whose bounding box overlaps it, for the samples near the
  other surface, and a bounding-volume hierarchy for the samples the grid gives up on (far from
  the other surface: a translated, rotated or scaled copy). A sample starts with a known upper
  bound, its distance to the face that was closest to the previous sample (the samples are
  visited cell by cell, so that face is nearby); faces are skipped when their bounding box is
  farther than the bound. Each candidate's distance is computed by the arithmetic of libigl's
  ``point_simplex_squared_distance`` (Ericson, *Real-Time Collision Detection*, 5.1.5),
  operation for operation and in libigl's float order, so the minimum is libigl's value bit for
  bit (``tests/test_distance_bounded.py`` checks it on every reference pair and on attacked
  pairs). The kernels are compiled by numba (cached on disk).

The pymeshlab filter's uniform-grid search degrades badly when the two meshes lie far apart (a
bunny translated by 0.3 diagonals: 272 s against 2.2 s for libigl), which every similarity
attack causes; this is why it is not the default.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from watermark.mesh import Mesh
from watermark.topology import cached, clear_cache

from .closest_point import CellGrid, FaceTree, njit  # njit is None without numba: ``grid`` is ``igl`` then
from .pairwise_sum import PairwiseSum

#: Metro's default density: the sample budget is this many times the larger face count.
METRO_SAMPLES_PER_FACE = 10.0
#: A direction with more samples than this is sampled, ordered and measured this many at a time
#: (the same floats: a sample's distance does not depend on the others measured with it).
SAMPLE_CHUNK = 2_000_000
#: The reference's grid lists each face's box and corners inline in every cell up to this many
#: faces (faster queries on the Bunny); above, where the grid outgrows the caches anyway, face ids:
#: on the 2 M-face torus 328 MiB against 716 MiB, the same query time (1.9-2.2 s a million samples).
INLINE_GRID_FACES = 500_000
ENGINES = ("grid", "igl", "pymeshlab")


def surface_distance(original: Mesh, other: Mesh, samples_per_face: float = METRO_SAMPLES_PER_FACE,
                     engine: str = "grid") -> dict:
    """Metro-style two-way surface distance of ``other`` from ``original``.

    Returns ``{'mrms', 'hausdorff', 'rms_fwd', 'rms_bwd', 'max_fwd', 'max_bwd', 'mean_fwd',
    'mean_bwd', 'diag'}``; every distance is divided by ``diag``, the bounding-box diagonal of
    ``original``. ``fwd`` samples ``original`` and measures to ``other``, ``bwd`` the reverse;
    ``mrms = max(rms_fwd, rms_bwd)`` and ``hausdorff = max(max_fwd, max_bwd)``. Both directions
    get ``int(samples_per_face * max(original.n_faces, other.n_faces))`` as sample budget, as in
    Metro. There is no distance cut-off. Deterministic: the same inputs give the same floats.
    Identical vertex and face arrays give exactly 0 without sampling.

    ``engine`` measures the sample-to-surface distances: ``grid`` (default) and ``igl`` give
    the same floats (libigl's exact point-triangle distance, double precision; see the module
    docstring), ``pymeshlab`` the filter's float32 distances.
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown distance engine {engine!r} (known: {', '.join(ENGINES)})")
    diag = original.bbox_diagonal
    if not diag > 0:
        raise ValueError(f"{original.name}: bounding-box diagonal is {diag}, distances cannot be made relative")
    if np.array_equal(original.vertices, other.vertices) and np.array_equal(original.faces, other.faces):
        fwd = bwd = {"rms": 0.0, "max": 0.0, "mean": 0.0}
    else:
        n_target = int(samples_per_face * max(original.n_faces, other.n_faces))
        if engine == "grid" and njit is not None:
            fwd, bwd = _two_way_distances_grid(original, other, n_target)
        else:
            measure = _two_way_distances if engine == "pymeshlab" else _two_way_distances_igl
            fwd, bwd = measure(original, other, _reference_samples(original, n_target),
                               metro_sample_points(other, n_target))
    out = {
        "mrms": max(fwd["rms"], bwd["rms"]) / diag,
        "hausdorff": max(fwd["max"], bwd["max"]) / diag,
    }
    for key in ("rms", "max", "mean"):
        out[f"{key}_fwd"] = fwd[key] / diag
        out[f"{key}_bwd"] = bwd[key] / diag
    out["diag"] = diag
    return out


# -- Metro's sampling ------------------------------------------------------------------------


def metro_sample_points(mesh: Mesh, n_target: int) -> np.ndarray:
    """(s, 3) sample points of ``mesh``'s surface: Metro's default sampling for ``n_target``."""
    return MetroSamples(mesh, n_target).points()


class MetroSamples:
    """Metro's default sampling of ``mesh`` for ``n_target`` samples, made on demand.

    The constructor computes only what Metro's carries need for the whole mesh (the samples per
    edge and the grid size per face, 8-16 bytes an edge or face); ``points()`` makes the (s, 3)
    array, ``chunks()`` the same points in the same order as consecutive arrays of about
    ``chunk`` points. Every point is computed on its own, so a chunk holds the very floats of the
    whole array, and a chunked direction needs a chunk of memory, not 24 bytes a sample (1.9 GB
    for the 80 M samples of a subdivided million-vertex mesh)."""

    def __init__(self, mesh: Mesh, n_target: int):
        self.mesh = mesh
        self.referenced = np.flatnonzero(np.bincount(mesh.faces.ravel(), minlength=mesh.n_vertices))  # index order
        n_vert = len(self.referenced)
        self.edge_counts = self.face_nodes = self.face_order = self.face_counts = None
        area = float(mesh.face_areas.sum())
        budget = n_target - n_vert
        total = n_vert
        if budget > 0 and area > 0:
            self.edge_counts = _edge_counts(mesh.vertices, mesh.edges_unique, math.sqrt(budget / area))
            total += int(self.edge_counts.sum())
            # Metro's running count includes the vertex samples again (see the module docstring)
            budget -= n_vert + int(self.edge_counts.sum())
            if budget > 0:
                self.face_nodes, self.face_order = _face_grid(mesh.face_areas * (budget / area))
                k = self.face_nodes[self.face_order]
                self.face_counts = (k - 3) * (k - 2) // 2
                total += int(self.face_counts.sum())
        self.total = total

    def __len__(self) -> int:
        return self.total

    def points(self) -> np.ndarray:
        parts = list(self.chunks(None))
        return np.concatenate(parts) if parts else np.empty((0, 3))

    def chunks(self, chunk: int | None = SAMPLE_CHUNK):
        """The points as consecutive arrays of about ``chunk`` points (an edge's or a face's points
        are never split), all in one array when they are no more than ``chunk``; ``None``: one
        array per kind (vertices, edges, faces)."""
        if chunk is not None and self.total <= chunk:
            yield self.points()
            return
        v, mesh = self.mesh.vertices, self.mesh
        yield from _pieces(lambda a, b: v[self.referenced[a:b]], np.ones(len(self.referenced), np.int64), chunk)
        if self.edge_counts is not None:
            edges, counts = mesh.edges_unique, self.edge_counts
            yield from _pieces(lambda a, b: _edge_samples(v, edges[a:b], counts[a:b]), counts, chunk)
        if self.face_nodes is not None:
            nodes, order = self.face_nodes, self.face_order
            yield from _pieces(lambda a, b: _similar_triangle_samples(v, mesh.faces, nodes, order[a:b]),
                               self.face_counts, chunk)


def _pieces(make, counts: np.ndarray, chunk: int | None):
    """``make(a, b)`` for consecutive ranges [a, b) of items whose ``counts`` add up to about
    ``chunk`` points each (an item is never split; ``chunk=None``: one range)."""
    if len(counts) == 0:
        return
    if chunk is None:
        yield make(0, len(counts))
        return
    ends = np.searchsorted(np.cumsum(counts), np.arange(chunk, int(counts.sum()), chunk), side="left") + 1
    cuts = np.unique(np.r_[0, np.minimum(ends, len(counts)), len(counts)])
    for a, b in zip(cuts[:-1].tolist(), cuts[1:].tolist()):
        if counts[a:b].any():
            yield make(a, b)


def _edge_counts(v: np.ndarray, edges: np.ndarray, per_length: float) -> np.ndarray:
    """Interior samples of each edge at ``per_length`` a unit length, the fraction carried over."""
    owed = np.cumsum(np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1) * per_length)
    return np.diff(np.floor(owed), prepend=0.0).astype(np.int64)  # carry: floor of the running sum


def _edge_samples(v: np.ndarray, edges: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """``counts[e]`` evenly spaced interior points on each edge e."""
    p0, p1 = v[edges[:, 0]], v[edges[:, 1]]
    if njit is None:  # pragma: no cover - numba is a dependency
        owner = np.repeat(np.arange(len(edges)), counts)
        step = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts) + 1  # 1..count
        return p0[owner] + (p1 - p0)[owner] / (counts[owner] + 1)[:, None] * step[:, None]
    return _edge_points(p0, p1, counts)


def _face_grid(owed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Metro's "similar triangles" face sampling, ``owed`` = expected samples per face: the grid
    nodes per side of every face and the order its points come in (by grid size ``k``, ascending,
    then face index). The carry depends on how many points each face really got (a triangular
    number <= owed), so the recurrence runs face by face (compiled)."""
    owed = np.ascontiguousarray(owed, dtype=np.float64)
    nodes = _face_grid_nodes(owed) if njit is not None else _face_grid_nodes_py(owed)
    used = np.flatnonzero(nodes > 0)
    return nodes, used[np.argsort(nodes[used], kind="stable")]


def _similar_triangle_samples(v: np.ndarray, faces: np.ndarray, nodes: np.ndarray, order: np.ndarray) -> np.ndarray:
    """The interior grid nodes of the faces ``order`` (:func:`_face_grid`), face after face, nodes
    ``(i, j)`` row by row, each ``c0 + i (c1 - c0) / (k - 1) + j (c2 - c0) / (k - 1)``."""
    if njit is None:  # pragma: no cover - numba is a dependency
        return _similar_triangle_samples_py(v[faces], nodes, order)
    return _face_points(v, faces, np.ascontiguousarray(order, dtype=np.int64), nodes)


def _face_grid_nodes_py(owed: np.ndarray) -> np.ndarray:
    """The Python version of the compiled ``_face_grid_nodes`` (the path without numba, and the
    reference the compiled one is tested against)."""
    nodes = np.zeros(len(owed), dtype=np.int64)  # grid nodes per side, 0 = no samples
    carry = 0.0
    for i, x in enumerate(owed.tolist()):
        carry += x
        if carry >= 1.0:
            k = int((math.sqrt(1.0 + 8.0 * int(carry)) + 5.0) / 2.0)
            nodes[i] = k
            carry -= (k - 3) * (k - 2) // 2
    return nodes


def _similar_triangle_samples_py(corners: np.ndarray, nodes: np.ndarray, order: np.ndarray) -> np.ndarray:
    """The numpy version of :func:`_similar_triangle_samples` (``corners`` (m, 3, 3)): the path
    without numba, and the reference the compiled one is tested against. ``order`` is sorted by
    grid size, so each run of one size is one vectorised block."""
    parts = []
    ks = nodes[order]
    for k in np.unique(ks).tolist():
        ij = np.array([(i, j) for i in range(1, k - 1) for j in range(1, k - 1 - i)], dtype=np.float64)
        c = corners[order[ks == k]]
        d1 = (c[:, 1] - c[:, 0]) / (k - 1)
        d2 = (c[:, 2] - c[:, 0]) / (k - 1)
        pts = c[:, None, 0] + ij[None, :, 0, None] * d1[:, None] + ij[None, :, 1, None] * d2[:, None]
        parts.append(pts.reshape(-1, 3))
    return np.concatenate(parts) if parts else np.empty((0, 3))


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# -- engine "igl": libigl's AABB search for every sample ---------------------------------------


def _aabb(mesh: Mesh):
    import igl

    tree = igl.AABB()
    tree.init(mesh.vertices, mesh.faces)
    return tree


def _cached_aabb(mesh: Mesh):
    return cached(mesh, "metro_aabb", lambda: _aabb(mesh), freeze=lambda t: t)


def _two_way_distances_igl(a: Mesh, b: Mesh, samples_a: np.ndarray, samples_b: np.ndarray) -> tuple[dict, dict]:
    """As :func:`_two_way_distances`, with libigl's exact point-to-mesh distance (double precision).

    ``a``'s AABB tree is built once and cached (``igl.AABB``; the same tree and query that
    ``igl.point_mesh_squared_distance`` builds on every call, so the same distances, bit for bit)."""
    import igl

    fwd, _, _ = igl.point_mesh_squared_distance(samples_a, b.vertices, b.faces)
    bwd, _, _ = _cached_aabb(a).squared_distance(a.vertices, a.faces, samples_b)
    return _stats([fwd], len(fwd)), _stats([bwd], len(bwd))


def _reference_samples(mesh: Mesh, n_target: int) -> np.ndarray:
    """The reference's samples, kept with it: every cell of a group measures against the same mesh."""
    return cached(mesh, ("metro_samples", n_target), lambda: metro_sample_points(mesh, n_target), freeze=_read_only)


def _stats(d2_chunks, n: int) -> dict:
    """RMS, max and mean distance of ``n`` squared distances given as consecutive arrays (each
    overwritten with its distances): numpy's ``mean`` and ``max`` of the whole array, with its
    pairwise sums streamed over the chunks (``pairwise_sum``), so no chunk needs to be kept."""
    sum_d2, sum_d, top = PairwiseSum(n), PairwiseSum(n), -np.inf
    for d2 in d2_chunks:
        sum_d2.add(d2)
        d = np.sqrt(np.maximum(d2, 0.0, out=d2), out=d2)
        sum_d.add(d)
        top = max(top, float(d.max()))
    return {"rms": float(np.sqrt(sum_d2.total() / n)), "max": top, "mean": sum_d.total() / n}


# -- engine "grid": bounded search over a cell grid, then a tree (bench.metrics.closest_point) ----


def _small(mesh: Mesh) -> bool:
    """A reference of at most ``INLINE_GRID_FACES`` faces: inline grid listings, its face tree kept,
    nothing released (``_grid``, ``_tree``, ``release``)."""
    return mesh.n_faces <= INLINE_GRID_FACES


def _grid(mesh: Mesh) -> CellGrid:
    """The reference's grid, cached with it: with inline listings up to ``INLINE_GRID_FACES``."""
    inline = _small(mesh)
    return cached(mesh, "metro_grid", lambda: CellGrid(mesh.vertices, mesh.faces, inline=inline), freeze=lambda g: g)


def _sample_order(mesh: Mesh, samples: np.ndarray, grid: CellGrid) -> np.ndarray:
    """The cached samples of ``mesh`` in the cell order of its own grid (any order is exact; this
    one keeps consecutive queries close together, also against a slightly moved copy)."""
    return cached(mesh, ("metro_order", len(samples)), lambda: grid.order(samples), freeze=_read_only)


def _tree(mesh: Mesh) -> FaceTree:
    """The reference's face tree: cached with it up to ``INLINE_GRID_FACES`` faces; a larger one
    is built for each call that needs it (about a second a million faces, against the 300 MB a
    million faces that keeping it would cost; only a far copy needs it)."""
    if not _small(mesh):
        return FaceTree(mesh.vertices, mesh.faces)
    return cached(mesh, "metro_tree", lambda: FaceTree(mesh.vertices, mesh.faces), freeze=lambda t: t)


#: The names of what is cached with a reference (a name, or a tuple whose first item is the name).
_CACHED = ("metro_samples", "metro_order", "metro_grid", "metro_tree")


def release(mesh: Mesh) -> None:
    """Drop the samples and search structures kept with a reference of more than
    ``INLINE_GRID_FACES`` faces (0.3 GB a million faces); a smaller one keeps them (tens of
    milliseconds to rebuild, and every method setting and key of a model measures against it)."""
    if not _small(mesh):
        clear_cache(mesh, lambda key: (key[0] if isinstance(key, tuple) else key) in _CACHED)


def _exact_squared_distances(grid: CellGrid, points: np.ndarray, order: np.ndarray, tree) -> np.ndarray:
    """Grid search, then the face tree of the grid's mesh (``tree()``) for the points where the
    grid gave up, in the same visiting order (the same floats either way)."""
    d2 = grid.squared_distances(points, order)
    far = np.isnan(d2)
    if far.any():
        far_order = order[far[order]]  # the given-up points, in the grid's visiting order
        d2[far_order] = tree().squared_distances(points, far_order)[far_order]
    return d2


def _two_way_distances_grid(a: Mesh, b: Mesh, n_target: int) -> tuple[dict, dict]:
    """As :func:`_two_way_distances_igl` (the same floats), by the bounded grid search.

    ``a``'s grid and face tree (built only if some sample needs it; the tree is kept up to
    ``INLINE_GRID_FACES`` faces, ``_tree``) are cached with ``a``, and so
    are its samples and their cell order when the budget is at most ``SAMPLE_CHUNK``; ``b``'s grid
    (and tree, if needed) are built per call. A larger budget (a large or a subdivided mesh) is
    sampled and measured ``SAMPLE_CHUNK`` samples at a time, in both directions, and nothing of it
    is kept: the memory of a call is its grids and a chunk."""
    grid_a = _grid(a)
    grid_b = CellGrid(b.vertices, b.faces)
    tree_b = functools.cache(lambda: FaceTree(b.vertices, b.faces))  # built if a sample needs it
    if n_target <= SAMPLE_CHUNK:
        samples = _reference_samples(a, n_target)
        fwd = _exact_squared_distances(grid_b, samples, _sample_order(a, samples, grid_a), tree_b)
        fwd_stats = _stats([fwd], len(fwd))
    else:
        fwd_stats = _chunked_stats(grid_b, MetroSamples(a, n_target), tree_b)
    del grid_b, tree_b  # the backward direction needs only a's
    return fwd_stats, _chunked_stats(grid_a, MetroSamples(b, n_target), functools.cache(lambda: _tree(a)))


def _chunked_stats(grid: CellGrid, samples: MetroSamples, tree) -> dict:
    """:func:`_stats` of the squared distances of ``samples`` to the mesh of ``grid`` (``tree()``
    for the far ones), measured ``SAMPLE_CHUNK`` at a time, each chunk in its own cell order."""
    chunks = (_exact_squared_distances(grid, points, grid.order(points), tree)
              for points in samples.chunks(SAMPLE_CHUNK))
    return _stats(chunks, len(samples))


# -- engine "pymeshlab" ----------------------------------------------------------------------


def _two_way_distances(a: Mesh, b: Mesh, samples_a: np.ndarray, samples_b: np.ndarray) -> tuple[dict, dict]:
    """RMS, max and mean (absolute) of ``samples_a`` -> surface ``b`` and ``samples_b`` -> ``a``."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    for vertices, faces in ((a.vertices, a.faces), (b.vertices, b.faces), (samples_a, None), (samples_b, None)):
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=vertices) if faces is None
                    else pymeshlab.Mesh(vertex_matrix=vertices, face_matrix=faces))
    # No cut-off: every sample is within the diagonal of the union bounding box of the other mesh.
    lo = np.minimum(a.bounds[0], b.bounds[0])
    hi = np.maximum(a.bounds[1], b.bounds[1])
    upper = pymeshlab.PureValue(2.0 * float(np.linalg.norm(hi - lo)) + 1.0)
    out = []
    for sampled, target, samples in ((2, 1, samples_a), (3, 0, samples_b)):
        r = ms.get_hausdorff_distance(
            sampledmesh=sampled, targetmesh=target, samplevert=True, sampleedge=False,
            samplefauxedge=False, sampleface=False, samplenum=len(samples), maxdist=upper,
        )
        if r["n_samples"] != len(samples):  # a rejected sample would bias every statistic
            raise RuntimeError(f"get_hausdorff_distance measured {r['n_samples']} of {len(samples)} samples")
        out.append({"rms": float(r["RMS"]), "max": float(r["max"]), "mean": float(r["mean"])})
    return out[0], out[1]


# -- compiled Metro sampling (numba; no fast-math: the numpy version's floats) -----------------

if njit is not None:
    _JIT = dict(cache=True, nogil=True, error_model="numpy")

    @njit(**_JIT)
    def _edge_points(p0, p1, counts):
        """``counts[e]`` points on edge e: ``p0 + (p1 - p0) / (count + 1) * step``, step = 1..count."""
        out = np.empty((counts.sum(), 3))
        k = 0
        for e in range(counts.shape[0]):
            c = counts[e]
            div = float(c + 1)
            for s in range(1, c + 1):
                for d in range(3):
                    out[k, d] = p0[e, d] + (p1[e, d] - p0[e, d]) / div * float(s)
                k += 1
        return out

    @njit(**_JIT)
    def _face_grid_nodes(owed):
        """Metro's carry recurrence: grid nodes per side of every face (0: no samples)."""
        nodes = np.zeros(owed.shape[0], np.int64)
        carry = 0.0
        for i in range(owed.shape[0]):
            carry += owed[i]
            if carry >= 1.0:
                k = int((math.sqrt(1.0 + 8.0 * float(int(carry))) + 5.0) / 2.0)
                nodes[i] = k
                carry -= float((k - 3) * (k - 2) // 2)
        return nodes

    @njit(**_JIT)
    def _face_points(v, faces, order, nodes):
        total = 0
        for f in order:
            k = nodes[f]
            total += (k - 3) * (k - 2) // 2
        out = np.empty((total, 3))
        n = 0
        for f in order:
            k = nodes[f]
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            div = float(k - 1)
            for i in range(1, k - 1):
                for j in range(1, k - 1 - i):
                    for d in range(3):
                        d1 = (v[b, d] - v[a, d]) / div
                        d2 = (v[c, d] - v[a, d]) / div
                        out[n, d] = (v[a, d] + float(i) * d1) + float(j) * d2
                    n += 1
        return out
