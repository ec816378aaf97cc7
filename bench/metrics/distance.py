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
- ``grid`` (default): a search over a uniform grid of cells, each listing the faces whose
  bounding box overlaps it. A sample starts with a known upper bound, its distance to the face
  that was closest to the previous sample (the samples are visited cell by cell, so that face
  is nearby); faces are skipped when their bounding box is farther than the bound, and the
  search stops once the cells searched hold every point within the bound. Each candidate's
  distance is computed by the arithmetic of libigl's ``point_simplex_squared_distance``
  (Ericson, *Real-Time Collision Detection*, 5.1.5), operation for operation and in libigl's
  float order, so the minimum is libigl's value bit for bit (``tests/test_distance_bounded.py``
  checks it on every reference pair and on attacked pairs). A sample whose bound is more than
  a few cells wide (far from the other surface: a translated or rotated copy) is handed to
  libigl's AABB search instead. The kernels are compiled by numba (cached on disk).

The pymeshlab filter's uniform-grid search degrades badly when the two meshes lie far apart (a
bunny translated by 0.3 diagonals: 272 s against 2.2 s for libigl), which every similarity
attack causes; this is why it is not the default.
"""
from __future__ import annotations

import math
import os

import numpy as np

from watermark.mesh import Mesh
from watermark.topology import cached

try:  # the compiled kernels; without numba the ``grid`` engine falls back to ``igl`` (same floats)
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency
    njit = None

#: Metro's default density: the sample budget is this many times the larger face count.
METRO_SAMPLES_PER_FACE = 10.0
ENGINES = ("grid", "igl", "pymeshlab")

#: Grid cell edge, in mean face-bounding-box extents (measured: 0.5-2 are within 10 %).
GRID_CELL = 1.0
#: A sample whose search block would exceed this many cells per axis goes to libigl's AABB.
GRID_MAX_SPAN = 5
#: At most this many cells per face (and 32 listings per face): ``h`` grows until both hold.
CELLS_PER_FACE = 8
#: Bounds are inflated by this relative amount (and an absolute ``1e-10 x`` the coordinates'
#: scale) before pruning: a face is skipped only when it is provably farther, far beyond rounding.
_REL_SLACK = 1e-9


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
        if engine == "pymeshlab":
            measure = _two_way_distances
        elif engine == "igl" or njit is None:
            measure = _two_way_distances_igl
        else:
            measure = _two_way_distances_grid
        # the reference's samples, kept with it: every cell of a group measures against the same mesh
        samples = cached(original, ("metro_samples", n_target), lambda: metro_sample_points(original, n_target),
                         freeze=_read_only)
        fwd, bwd = measure(original, other, samples, metro_sample_points(other, n_target))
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
    v = mesh.vertices
    referenced = np.flatnonzero(np.bincount(mesh.faces.ravel(), minlength=mesh.n_vertices))  # index order
    parts = [v[referenced]]
    n_vert = len(referenced)
    area = float(mesh.face_areas.sum())
    budget = n_target - n_vert
    if budget > 0 and area > 0:
        edge_points = _edge_samples(v, mesh.edges_unique, math.sqrt(budget / area))
        parts.append(edge_points)
        # Metro's running count includes the vertex samples again (see the module docstring)
        budget -= n_vert + len(edge_points)
        if budget > 0:
            parts.append(_similar_triangle_samples(v, mesh.faces, mesh.face_areas * (budget / area)))
    return np.concatenate(parts)


def _edge_samples(v: np.ndarray, edges: np.ndarray, per_length: float) -> np.ndarray:
    """Evenly spaced interior points on each edge, ``per_length`` a unit length, carried over."""
    p0, p1 = v[edges[:, 0]], v[edges[:, 1]]
    owed = np.cumsum(np.linalg.norm(p1 - p0, axis=1) * per_length)
    counts = np.diff(np.floor(owed), prepend=0.0).astype(np.int64)  # carry: floor of the running sum
    if njit is None:  # pragma: no cover - numba is a dependency
        owner = np.repeat(np.arange(len(edges)), counts)
        step = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts) + 1  # 1..count
        return p0[owner] + (p1 - p0)[owner] / (counts[owner] + 1)[:, None] * step[:, None]
    return _edge_points(p0, p1, counts)


def _similar_triangle_samples(v: np.ndarray, faces: np.ndarray, owed: np.ndarray) -> np.ndarray:
    """Metro's "similar triangles" face sampling; ``owed`` = expected samples per face.

    The carry depends on how many points each face really got (a triangular number <= owed),
    so the recurrence runs face by face (compiled). Points are grouped by grid size ``k``
    (ascending), faces in index order within a group, nodes ``(i, j)`` row by row, each
    ``c0 + i (c1 - c0) / (k - 1) + j (c2 - c0) / (k - 1)``."""
    if njit is None:  # pragma: no cover - numba is a dependency
        return _similar_triangle_samples_py(v[faces], owed)
    nodes = _face_grid_nodes(np.ascontiguousarray(owed, dtype=np.float64))
    used = nodes > 0
    if not used.any():
        return np.empty((0, 3))
    ks = nodes[used]
    order = np.flatnonzero(used)[np.argsort(ks, kind="stable")]  # by k, then face index
    return _face_points(v, faces, order, nodes)


def _similar_triangle_samples_py(corners: np.ndarray, owed: np.ndarray) -> np.ndarray:
    """The numpy/Python version of :func:`_similar_triangle_samples` (``corners`` (m, 3, 3)): the
    path without numba, and the reference the compiled one is tested against."""
    nodes = np.zeros(len(owed), dtype=np.int64)  # grid nodes per side, 0 = no samples
    carry = 0.0
    for i, x in enumerate(owed.tolist()):
        carry += x
        if carry >= 1.0:
            k = int((math.sqrt(1.0 + 8.0 * int(carry)) + 5.0) / 2.0)
            nodes[i] = k
            carry -= (k - 3) * (k - 2) // 2
    parts = []
    for k in np.unique(nodes[nodes > 0]).tolist():
        ij = np.array([(i, j) for i in range(1, k - 1) for j in range(1, k - 1 - i)], dtype=np.float64)
        c = corners[nodes == k]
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
    return _stats(fwd), _stats(bwd)


def _stats(d2: np.ndarray) -> dict:
    d = np.sqrt(np.maximum(d2, 0.0))
    return {"rms": float(np.sqrt(np.mean(d2))), "max": float(d.max()), "mean": float(d.mean())}


# -- engine "grid": bounded search over a cell grid, libigl's point-triangle arithmetic ---------


class CellGrid:
    """Faces of one mesh listed per cell of a uniform grid, for exact closest-point queries.

    Cells are cubes of edge ``h`` (``GRID_CELL`` x the mean face bounding-box extent, enlarged
    until the grid has at most ``8 x faces`` cells and ``32 x faces`` listings) over the faces'
    bounding box; a face is listed in every cell its bounding box overlaps (with a margin of
    1e-6 cells against rounding). With ``inline`` each listing carries its face's bounding box
    and corners (a cell's candidates are read from contiguous memory: faster queries, about 3 x
    the memory and a longer build; used for the cached reference), else listings are face ids."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, inline: bool = False):
        v = vertices
        c0, c1, c2 = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
        flo = np.minimum(np.minimum(c0, c1), c2)
        fhi = np.maximum(np.maximum(c0, c1), c2)
        self.origin = flo.min(axis=0)
        extent = fhi.max(axis=0) - self.origin
        m = len(faces)
        h = GRID_CELL * float(np.mean((fhi - flo).max(axis=1)))
        if not h > 0:
            h = float(extent.max()) or 1.0
        while True:
            dims = np.floor(extent / h).astype(np.int64) + 1
            lo = np.clip(np.floor((flo - self.origin) / h - 1e-6), 0, dims - 1).astype(np.int64)
            hi = np.clip(np.floor((fhi - self.origin) / h + 1e-6), 0, dims - 1).astype(np.int64)
            listings = int(np.prod(hi - lo + 1, axis=1).sum())
            if np.prod(dims.astype(np.float64)) <= max(CELLS_PER_FACE * m, 4096) and listings <= 32 * m + 4096:
                break
            h *= 1.5
        self.h, self.dims = h, dims
        self.start, entry_face = _fill_cells(lo, hi, dims)
        tri = np.concatenate([c0, c1, c2], axis=1)  # (m, 9): a, b, c
        if inline:  # each listing carries its face's box and corners: a cell's candidates are contiguous
            self.ids = np.arange(len(entry_face), dtype=np.int64)
            self.lo, self.hi, self.tri = flo[entry_face], fhi[entry_face], tri[entry_face]
        else:
            self.ids, self.lo, self.hi, self.tri = entry_face, flo, fhi, tri
        scale = max(float(np.abs(flo).max()), float(np.abs(fhi).max())) + float(extent.max())
        self.slack = (1e-10 * scale) ** 2  # absolute slack on squared distances

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.start, self.ids, self.lo, self.hi, self.tri))

    def order(self, points: np.ndarray) -> np.ndarray:
        """A permutation of ``points`` that visits them cell by cell (counting sort)."""
        return _cell_order(_read_only_view(points), self.origin, self.h, self.dims)

    def squared_distances(self, points: np.ndarray, order: np.ndarray | None = None,
                          threads: int | None = None) -> np.ndarray:
        """Squared distance of every point to the mesh: NaN where the search gave up (the point's
        bound spans more than ``GRID_MAX_SPAN`` cells per axis); libigl's floats elsewhere."""
        points = _read_only_view(points)
        order = self.order(points) if order is None else _read_only_view(order, np.int64)
        out = np.empty(len(points))
        args = (points, order, self.origin, self.h, self.dims, self.start, self.ids, self.lo, self.hi, self.tri,
                self.slack, _REL_SLACK, GRID_MAX_SPAN, out)
        threads = _threads() if threads is None else threads
        n = len(points)
        if threads <= 1 or n < 50_000:
            _search(*args, 0, n)
        else:
            from concurrent.futures import ThreadPoolExecutor

            cuts = np.linspace(0, n, 4 * threads + 1).astype(np.int64)
            with ThreadPoolExecutor(threads) as pool:  # the kernel releases the GIL
                list(pool.map(lambda k: _search(*args, cuts[k], cuts[k + 1]), range(len(cuts) - 1)))
        return out


def _read_only_view(a: np.ndarray, dtype=np.float64) -> np.ndarray:
    """A read-only C-contiguous view (numba compiles one signature per array type: the cached
    samples and their order are read-only, so every query array is made so)."""
    view = np.ascontiguousarray(a, dtype=dtype).view()
    view.setflags(write=False)
    return view


def _threads() -> int:
    """Threads for the queries: ``IGL_NUM_THREADS`` (set per worker by ``bench.executors``),
    else the cores this process may use."""
    value = os.environ.get("IGL_NUM_THREADS", "")
    if value.isdigit() and int(value) > 0:
        return int(value)
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _grid(mesh: Mesh) -> CellGrid:
    return cached(mesh, "metro_grid", lambda: CellGrid(mesh.vertices, mesh.faces, inline=True), freeze=lambda g: g)


def _sample_order(mesh: Mesh, samples: np.ndarray, grid: CellGrid) -> np.ndarray:
    """The cached samples of ``mesh`` in the cell order of its own grid (any order is exact; this
    one keeps consecutive queries close together, also against a slightly moved copy)."""
    return cached(mesh, ("metro_order", len(samples)), lambda: grid.order(samples), freeze=_read_only)


def _exact_squared_distances(grid: CellGrid, target: Mesh, points: np.ndarray, order: np.ndarray,
                             tree=None) -> np.ndarray:
    """Grid search, then libigl's AABB search (``tree()``, default a new tree of ``target``) for
    the points where the grid gave up."""
    d2 = grid.squared_distances(points, order)
    far = np.flatnonzero(np.isnan(d2))
    if len(far):
        aabb = tree() if tree is not None else _aabb(target)
        d2[far], _, _ = aabb.squared_distance(target.vertices, target.faces, points[far])
    return d2


def _two_way_distances_grid(a: Mesh, b: Mesh, samples_a: np.ndarray, samples_b: np.ndarray) -> tuple[dict, dict]:
    """As :func:`_two_way_distances_igl` (the same floats), by the bounded grid search.

    ``a``'s grid, its AABB tree (built only if some sample needs it) and the cell order of its
    samples are cached with ``a``; ``b``'s grid is built per call."""
    grid_a = _grid(a)
    fwd = _exact_squared_distances(CellGrid(b.vertices, b.faces), b, samples_a, _sample_order(a, samples_a, grid_a))
    bwd = _exact_squared_distances(grid_a, a, samples_b, grid_a.order(samples_b), tree=lambda: _cached_aabb(a))
    return _stats(fwd), _stats(bwd)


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


# -- compiled kernels (numba; nopython, no fast-math: IEEE double in source order) --------------

if njit is not None:
    _JIT = dict(cache=True, nogil=True, error_model="numpy")  # numpy error model: x / 0 -> inf, as in C++

    @njit(inline="always", **_JIT)
    def _dot(x0, x1, x2, y0, y1, y2):
        # Eigen's fixed-size dot product of 3-vectors: (x0 y0 + x1 y1) + x2 y2 (checked bit for bit
        # against libigl's results on 760,000 Bunny samples)
        return (x0 * y0 + x1 * y1) + x2 * y2

    @njit(inline="always", **_JIT)
    def _point_triangle_sqr(px, py, pz, t):
        """Squared distance of p to the triangle ``t`` (9 coordinates a, b, c): libigl's
        ``point_simplex_squared_distance`` (Ericson's closest point by Voronoi regions, then
        ``(p - c).squaredNorm()``), the same operations in the same order."""
        a0, a1, a2, b0, b1, b2, c0, c1, c2 = t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8]
        ab0, ab1, ab2 = b0 - a0, b1 - a1, b2 - a2
        ac0, ac1, ac2 = c0 - a0, c1 - a1, c2 - a2
        ap0, ap1, ap2 = px - a0, py - a1, pz - a2
        d1 = _dot(ab0, ab1, ab2, ap0, ap1, ap2)
        d2 = _dot(ac0, ac1, ac2, ap0, ap1, ap2)
        if d1 <= 0.0 and d2 <= 0.0:  # vertex region a
            return _dot(ap0, ap1, ap2, ap0, ap1, ap2)
        bp0, bp1, bp2 = px - b0, py - b1, pz - b2
        d3 = _dot(ab0, ab1, ab2, bp0, bp1, bp2)
        d4 = _dot(ac0, ac1, ac2, bp0, bp1, bp2)
        if d3 >= 0.0 and d4 <= d3:  # vertex region b
            return _dot(bp0, bp1, bp2, bp0, bp1, bp2)
        vc = d1 * d4 - d3 * d2
        if (a0 != b0 or a1 != b1 or a2 != b2) and vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge ab
            v = d1 / (d1 - d3)
            e0, e1, e2 = px - (a0 + v * ab0), py - (a1 + v * ab1), pz - (a2 + v * ab2)
            return _dot(e0, e1, e2, e0, e1, e2)
        cp0, cp1, cp2 = px - c0, py - c1, pz - c2
        d5 = _dot(ab0, ab1, ab2, cp0, cp1, cp2)
        d6 = _dot(ac0, ac1, ac2, cp0, cp1, cp2)
        if d6 >= 0.0 and d5 <= d6:  # vertex region c
            return _dot(cp0, cp1, cp2, cp0, cp1, cp2)
        vb = d5 * d2 - d1 * d6
        if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge ac
            w = d2 / (d2 - d6)
            e0, e1, e2 = px - (a0 + w * ac0), py - (a1 + w * ac1), pz - (a2 + w * ac2)
            return _dot(e0, e1, e2, e0, e1, e2)
        va = d3 * d6 - d5 * d4
        if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # edge bc
            w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            e0, e1, e2 = px - (b0 + w * (c0 - b0)), py - (b1 + w * (c1 - b1)), pz - (b2 + w * (c2 - b2))
            return _dot(e0, e1, e2, e0, e1, e2)
        denom = 1.0 / (va + vb + vc)  # interior
        v = vb * denom
        w = vc * denom
        e0 = px - ((a0 + ab0 * v) + ac0 * w)
        e1 = py - ((a1 + ab1 * v) + ac1 * w)
        e2 = pz - ((a2 + ab2 * v) + ac2 * w)
        return _dot(e0, e1, e2, e0, e1, e2)

    @njit(**_JIT)
    def _fill_cells(lo, hi, dims):
        """CSR of cells -> faces: ``start`` (cells + 1) and the face of every listing."""
        ny, nz = dims[1], dims[2]
        counts = np.zeros(dims[0] * ny * nz + 1, np.int64)
        for f in range(lo.shape[0]):
            for x in range(lo[f, 0], hi[f, 0] + 1):
                for y in range(lo[f, 1], hi[f, 1] + 1):
                    for z in range(lo[f, 2], hi[f, 2] + 1):
                        counts[(x * ny + y) * nz + z + 1] += 1
        start = np.cumsum(counts)
        fill = start[:-1].copy()
        entry = np.empty(start[-1], np.int64)
        for f in range(lo.shape[0]):
            for x in range(lo[f, 0], hi[f, 0] + 1):
                for y in range(lo[f, 1], hi[f, 1] + 1):
                    for z in range(lo[f, 2], hi[f, 2] + 1):
                        c = (x * ny + y) * nz + z
                        entry[fill[c]] = f
                        fill[c] += 1
        return start, entry

    @njit(inline="always", **_JIT)
    def _cell_of(x, o, h, n):
        return min(max(int(math.floor((x - o) / h)), 0), n - 1)

    @njit(**_JIT)
    def _cell_order(points, origin, h, dims):
        ny, nz = dims[1], dims[2]
        n = points.shape[0]
        key = np.empty(n, np.int64)
        counts = np.zeros(dims[0] * ny * nz + 1, np.int64)
        for i in range(n):
            c = ((_cell_of(points[i, 0], origin[0], h, dims[0]) * ny + _cell_of(points[i, 1], origin[1], h, ny)) * nz
                 + _cell_of(points[i, 2], origin[2], h, nz))
            key[i] = c
            counts[c + 1] += 1
        pos = np.cumsum(counts)
        order = np.empty(n, np.int64)
        for i in range(n):
            order[pos[key[i]]] = i
            pos[key[i]] += 1
        return order

    @njit(inline="always", **_JIT)
    def _scan_cell(px, py, pz, c, start, ids, lo, hi, tri, best, bj, thr, slack, rel):
        for k in range(start[c], start[c + 1]):
            j = ids[k]
            bx = max(lo[j, 0] - px, px - hi[j, 0], 0.0)
            by = max(lo[j, 1] - py, py - hi[j, 1], 0.0)
            bz = max(lo[j, 2] - pz, pz - hi[j, 2], 0.0)
            if bx * bx + by * by + bz * bz > thr:  # the face's box is beyond the bound
                continue
            d = _point_triangle_sqr(px, py, pz, tri[j])
            if d < best:
                best = d
                bj = j
                thr = min(thr, d * (1.0 + rel) + slack)
        return best, bj, thr

    @njit(**_JIT)
    def _search(points, order, origin, h, dims, start, ids, lo, hi, tri, slack, rel, max_span, out, i0, i1):
        """``out[order[i]]`` for i in [i0, i1): the smallest squared point-triangle distance.

        Bound: the distance to the previous query's closest face (an upper bound on the minimum),
        inflated by ``rel`` and ``slack``; a face is skipped when its bounding box is farther.
        First the query's own cell; if the bound reaches beyond that cell's walls, every cell
        overlapping the bound's box (all faces within the bound have a box overlapping one), or
        NaN when that block is wider than ``max_span`` cells."""
        nx, ny, nz = dims[0], dims[1], dims[2]
        ox, oy, oz = origin[0], origin[1], origin[2]
        bj = -1
        for i in range(i0, i1):
            q = order[i]
            px, py, pz = points[q, 0], points[q, 1], points[q, 2]
            best = np.inf
            thr = np.inf
            if bj >= 0:  # warm start from the previous (nearby) query's closest face
                best = _point_triangle_sqr(px, py, pz, tri[bj])
                thr = best * (1.0 + rel) + slack
            cx, cy, cz = _cell_of(px, ox, h, nx), _cell_of(py, oy, h, ny), _cell_of(pz, oz, h, nz)
            c0 = (cx * ny + cy) * nz + cz
            best, bj, thr = _scan_cell(px, py, pz, c0, start, ids, lo, hi, tri, best, bj, thr, slack, rel)
            # distance from p to the walls of its cell that have cells behind them
            rho = np.inf
            if cx > 0:
                rho = min(rho, px - (ox + cx * h))
            if cx < nx - 1:
                rho = min(rho, ox + (cx + 1) * h - px)
            if cy > 0:
                rho = min(rho, py - (oy + cy * h))
            if cy < ny - 1:
                rho = min(rho, oy + (cy + 1) * h - py)
            if cz > 0:
                rho = min(rho, pz - (oz + cz * h))
            if cz < nz - 1:
                rho = min(rho, oz + (cz + 1) * h - pz)
            if rho > 0.0 and thr <= rho * rho:
                out[q] = best
                continue
            r = math.sqrt(thr)
            if not r <= max_span * h * 0.5:
                out[q] = np.nan
                bj = -1
                continue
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
                        best, bj, thr = _scan_cell(px, py, pz, c, start, ids, lo, hi, tri, best, bj, thr, slack, rel)
            out[q] = best if best < np.inf else np.nan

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
