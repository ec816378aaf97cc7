"""Geometric distortion between two meshes: MRMS and Hausdorff distance, measured like Metro.

Metro (vcglib ``apps/metro``, Cignoni et al. 1998) samples the surface of one mesh and takes,
for every sample, the distance to the closest point of the other surface; RMS, mean and max of
those distances in both directions give MRMS (the larger RMS) and the symmetric Hausdorff
distance (the larger max). This module reproduces Metro's *default* sampling exactly and
measures the point-to-surface distances with pymeshlab's ``get_hausdorff_distance`` filter
(vcglib's own closest-point search), so its numbers agree with Metro's to the digits Metro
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

Why not the filter's own sampling: with ``samplevert``/``sampleedge``/``sampleface`` it takes
all vertices plus ``samplenum`` edge samples plus ``samplenum`` Monte Carlo face samples; the
Monte Carlo part draws from a process-wide random generator that has no seed parameter, so two
calls in one process give different numbers, and its vertex/edge/face proportions differ from
Metro's (MRMS 0.6-4.7 % below Metro on the reference pairs). Here the filter only measures:
the samples are handed to it as a point cloud (vertex sampling of every point). It rounds each
distance to float32 (relative error <= 6e-8; sums are in double), which is far below anything
the benchmark resolves; libigl's exact search agrees to that level (``tests/test_distance.py``).
"""
from __future__ import annotations

import math

import numpy as np

from watermark.mesh import Mesh
from watermark.topology import cached

#: Metro's default density: the sample budget is this many times the larger face count.
METRO_SAMPLES_PER_FACE = 10.0


def surface_distance(original: Mesh, other: Mesh, samples_per_face: float = METRO_SAMPLES_PER_FACE,
                     engine: str = "igl") -> dict:
    """Metro-style two-way surface distance of ``other`` from ``original``.

    Returns ``{'mrms', 'hausdorff', 'rms_fwd', 'rms_bwd', 'max_fwd', 'max_bwd', 'mean_fwd',
    'mean_bwd', 'diag'}``; every distance is divided by ``diag``, the bounding-box diagonal of
    ``original``. ``fwd`` samples ``original`` and measures to ``other``, ``bwd`` the reverse;
    ``mrms = max(rms_fwd, rms_bwd)`` and ``hausdorff = max(max_fwd, max_bwd)``. Both directions
    get ``int(samples_per_face * max(original.n_faces, other.n_faces))`` as sample budget, as in
    Metro. There is no distance cut-off. Deterministic: the same inputs give the same floats.
    Identical vertex and face arrays give exactly 0 without sampling.

    ``engine`` measures the sample-to-surface distances: ``igl`` (default, libigl's exact AABB
    search in double precision) or ``pymeshlab`` (the ``get_hausdorff_distance`` filter, float32
    distances). Both agree with Metro on the reference pairs; the filter's uniform-grid search
    degrades badly when the two meshes lie far apart (a bunny translated by 0.3 diagonals: 272 s
    against 2.2 s for libigl, measured on this machine), which every similarity attack causes.
    """
    diag = original.bbox_diagonal
    if not diag > 0:
        raise ValueError(f"{original.name}: bounding-box diagonal is {diag}, distances cannot be made relative")
    if np.array_equal(original.vertices, other.vertices) and np.array_equal(original.faces, other.faces):
        fwd = bwd = {"rms": 0.0, "max": 0.0, "mean": 0.0}
    else:
        n_target = int(samples_per_face * max(original.n_faces, other.n_faces))
        measure = _two_way_distances if engine == "pymeshlab" else _two_way_distances_igl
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


def metro_sample_points(mesh: Mesh, n_target: int) -> np.ndarray:
    """(s, 3) sample points of ``mesh``'s surface: Metro's default sampling for ``n_target``."""
    v = mesh.vertices
    parts = [v[np.unique(mesh.faces)]]  # referenced vertices, in index order
    n_vert = len(parts[0])
    area = float(mesh.face_areas.sum())
    budget = n_target - n_vert
    if budget > 0 and area > 0:
        edge_points = _edge_samples(v, mesh.edges_unique, math.sqrt(budget / area))
        parts.append(edge_points)
        # Metro's running count includes the vertex samples again (see the module docstring)
        budget -= n_vert + len(edge_points)
        if budget > 0:
            parts.append(_similar_triangle_samples(v[mesh.faces], mesh.face_areas * (budget / area)))
    return np.concatenate(parts)


def _edge_samples(v: np.ndarray, edges: np.ndarray, per_length: float) -> np.ndarray:
    """Evenly spaced interior points on each edge, ``per_length`` a unit length, carried over."""
    p0, p1 = v[edges[:, 0]], v[edges[:, 1]]
    owed = np.cumsum(np.linalg.norm(p1 - p0, axis=1) * per_length)
    counts = np.diff(np.floor(owed), prepend=0.0).astype(np.int64)  # carry: floor of the running sum
    owner = np.repeat(np.arange(len(edges)), counts)
    step = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts) + 1  # 1..count
    return p0[owner] + (p1 - p0)[owner] / (counts[owner] + 1)[:, None] * step[:, None]


def _similar_triangle_samples(corners: np.ndarray, owed: np.ndarray) -> np.ndarray:
    """Metro's "similar triangles" face sampling; ``owed`` = expected samples per face."""
    # The carry depends on how many points each face really got (a triangular number <= owed),
    # so this recurrence runs face by face; it is cheap next to the distance queries.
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


def _aabb(mesh: Mesh):
    import igl

    tree = igl.AABB()
    tree.init(mesh.vertices, mesh.faces)
    return tree


def _two_way_distances_igl(a: Mesh, b: Mesh, samples_a: np.ndarray, samples_b: np.ndarray) -> tuple[dict, dict]:
    """As :func:`_two_way_distances`, with libigl's exact point-to-mesh distance (double precision).

    ``a``'s AABB tree is built once and cached (``igl.AABB``; the same tree and query that
    ``igl.point_mesh_squared_distance`` builds on every call, so the same distances, bit for bit)."""
    import igl

    fwd, _, _ = igl.point_mesh_squared_distance(samples_a, b.vertices, b.faces)
    tree = cached(a, "metro_aabb", lambda: _aabb(a), freeze=lambda t: t)
    bwd, _, _ = tree.squared_distance(a.vertices, a.faces, samples_b)
    return _stats(fwd), _stats(bwd)


def _stats(d2: np.ndarray) -> dict:
    d = np.sqrt(np.maximum(d2, 0.0))
    return {"rms": float(np.sqrt(np.mean(d2))), "max": float(d.max()), "mean": float(d.mean())}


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
