"""Resynchronisation for non-blind extraction: align the tested mesh to the original, then resample.

When the tested mesh no longer has the original's vertex ids (reordering, simplification,
subdivision, remeshing, cropping), the extractor needs, for every original vertex it reads, a
position on the tested surface (``method-notes.md`` 2.1 and 2.5):

1. coarse similarity alignment of the tested mesh to the original by surface moments (centroid,
   principal axes with third-moment signs, RMS radius), then ICP with scaling
   (``trimesh.registration.icp``) from both the identity and the moment estimate, keeping the one
   with the lower residual;
2. resampling: the nearest tested vertex (``nearest``, scipy cKDTree), the closest point on the
   tested surface (``closest``, libigl's AABB tree: ``watermark.aabb``), or the point where the line from the frame
   origin through the original point meets the tested surface, nearest to the original point
   (``ray``, :func:`ray_points`): a radial watermark moves a vertex along exactly that line, so on
   a reordered or remeshed surface the ray finds the moved position itself, not a point beside it.

``similarity_fit`` is the least-squares similarity (Umeyama 1991) between corresponding point
sets: the ``frame_fit: procrustes`` option of ``average_normal``.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .aabb import AABB, point_mesh_squared_distance
from .mesh import Mesh

ICP_SAMPLES = 4000


def surface_moments(mesh: Mesh):
    """Area-weighted centroid, principal axes (rows, third-moment signed) and RMS radius of the surface.

    The face centres are ``vertices[faces].mean(axis=1)``'s floats, ((a + b) + c) / 3, and the
    products are made in place: two (faces, 3) arrays at a time, not a (faces, 3, 3) one and five
    more (``align_to_original`` +0.83 GiB instead of +1.55 on an 8 M-face subdivided copy)."""
    v, f = mesh.vertices, mesh.faces
    w = mesh.face_areas
    w = w / w.sum()
    d = v[f[:, 0]]
    d += v[f[:, 1]]
    d += v[f[:, 2]]
    d /= 3.0  # the face centres
    c = w @ d
    d -= c  # centred
    weighted = d * w[:, None]
    cov = weighted.T @ d
    evals, evecs = np.linalg.eigh(cov)
    axes = evecs[:, ::-1].T.copy()
    cubed = np.matmul(d, axes.T, out=weighted)
    cubed **= 3
    cubed *= w[:, None]
    third = cubed.sum(axis=0)
    axes[third < 0] *= -1
    if np.linalg.det(axes) < 0:  # keep a rotation: flip the axis with the weakest sign evidence
        axes[np.argmin(np.abs(third))] *= -1
    return c, axes, float(np.sqrt(evals.sum()))


def _apply(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def moment_alignment(tested: Mesh, original: Mesh) -> np.ndarray:
    """4x4 similarity taking the tested mesh's moments onto the original's."""
    ct, at, rt = surface_moments(tested)
    co, ao, ro = surface_moments(original)
    rot = ao.T @ at
    s = ro / rt
    m = np.eye(4)
    m[:3, :3] = s * rot
    m[:3, 3] = co - s * rot @ ct
    return m


def align_to_original(tested: Mesh, original: Mesh, mode: str = "icp", seed: int = 0) -> np.ndarray:
    """4x4 similarity mapping tested coordinates onto the original's. ``mode``: none|moments|icp."""
    if mode == "none":
        return np.eye(4)
    moments = moment_alignment(tested, original)
    if mode == "moments":
        return moments
    from trimesh.registration import icp

    rng = np.random.default_rng(seed)
    pts = tested.vertices
    if len(pts) > ICP_SAMPLES:
        pts = pts[np.sort(rng.choice(len(pts), ICP_SAMPLES, replace=False))]
    target = original.vertices
    best, best_cost = None, np.inf
    for init in (np.eye(4), moments):
        matrix, _, cost = icp(pts, target, initial=init, threshold=1e-9, max_iterations=60,
                              reflection=False, scale=True)
        if cost < best_cost:
            best, best_cost = matrix, cost
    return best


def refine_alignment(tested: Mesh, matrix: np.ndarray, points: np.ndarray, iterations: int = 5) -> np.ndarray:
    """Point-to-plane refinement of a similarity ``matrix`` (tested -> original coordinates).

    ``points`` are original positions that should lie on the aligned tested surface (vertices the
    embedding did not move). Each iteration takes their closest points c_j on the aligned tested
    surface and the normals n_j of the faces there, and solves the linearised least squares
    min sum (n_j . (c_j + s c_j + w x c_j + t - p_j))^2 for a small scale s, rotation w and
    translation t (Chen & Medioni's point-to-plane ICP, with scale); it converges in a few steps
    where point-to-point ICP creeps along the surface.
    """
    from scipy.spatial.transform import Rotation

    p = np.ascontiguousarray(points, dtype=np.float64)
    centre = p.mean(axis=0)
    size = float(np.sqrt(((p - centre) ** 2).sum(axis=1).mean())) or 1.0
    faces = np.ascontiguousarray(tested.faces)
    tree = None
    for _ in range(iterations):
        aligned = np.ascontiguousarray(_apply(matrix, tested.vertices))
        if tree is None:
            tree = AABB(aligned, faces)  # libigl's tree and answers (watermark.aabb)
        else:
            tree.move(aligned)
        _, fid, c = tree.squared_distance(p)
        tri = aligned[faces[fid]]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1)
        keep = norm > 0
        n = n[keep] / norm[keep][:, None]
        cc = (c[keep] - centre) / size  # centred and scaled: a well-conditioned system
        pp = (p[keep] - centre) / size
        a = np.c_[np.einsum("ij,ij->i", n, cc), np.cross(cc, n), n]
        b = -np.einsum("ij,ij->i", n, cc - pp)
        sol = np.linalg.lstsq(a, b, rcond=None)[0]
        # the step y -> (1 + s) R y + t acts on y = (x - centre) / size: in world coordinates
        sr = (1.0 + sol[0]) * Rotation.from_rotvec(sol[1:4]).as_matrix()
        step = np.eye(4)
        step[:3, :3] = sr
        step[:3, 3] = centre - sr @ centre + size * sol[4:7]
        matrix = step @ matrix
    return matrix


def similarity_fit(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """4x4 similarity ``x -> s R x + t`` (no reflection) minimising sum |s R src + t - dst|^2."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    u, sv, vt = np.linalg.svd(b.T @ a)
    d = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[2] = -1.0
    rot = (u * d) @ vt
    var = float((a * a).sum())
    s = float((sv * d).sum() / var) if var > 0 else 1.0
    m = np.eye(4)
    m[:3, :3] = s * rot
    m[:3, 3] = mu_d - s * rot @ mu_s
    return m


def _line_hits(points, dirs, tri, tol=1e-9):
    """Signed distance t along the unit ``dirs`` from ``points`` to the triangles ``tri`` (k, 3, 3)
    (Moller-Trumbore on the whole line, double precision, barycentric tolerance ``tol`` so that a
    line through a vertex or an edge is never lost between two faces); NaN where it misses.
    Also returns whether the line passes through a corner of the triangle (within ``tol``)."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pvec = np.cross(dirs, e2)
    det = np.einsum("ij,ij->i", e1, pvec)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    ok = np.abs(det) > 1e-12 * scale
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    tvec = points - tri[:, 0]
    u = np.einsum("ij,ij->i", tvec, pvec) * inv
    qvec = np.cross(tvec, e1)
    v = np.einsum("ij,ij->i", dirs, qvec) * inv
    t = np.einsum("ij,ij->i", e2, qvec) * inv
    hit = ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol)
    corner = hit & (np.maximum(np.maximum(u, v), 1 - u - v) >= 1 - tol)
    return np.where(hit, t, np.nan), corner


def _mean_edge(vertices: np.ndarray, faces: np.ndarray) -> float:
    return float(np.linalg.norm(vertices[faces[:, 1]] - vertices[faces[:, 0]], axis=1).mean())


#: A ray's meeting point is kept only within this many closest-point distances of the query (a
#: line at angle theta to a plane meets it at d / cos(theta): 3 keeps theta below ~70 degrees);
#: beyond that the line runs nearly along the surface and the closest point is the better guess.
RAY_MAX_RATIO = 3.0


def ray_points(vertices: np.ndarray, faces: np.ndarray, query: np.ndarray, origin: np.ndarray,
               incidence=None):
    """Where the line from ``origin`` through each ``query`` point meets the surface (vertices,
    faces), the meeting point nearest to the query point. Returns ``(points, n_fallback)``.
    ``incidence``: the (n, m) vertex-face incidence of ``faces`` if at hand (``Mesh.vertex_face_incidence``).

    1. local, exact: the line is tested (double precision) against the faces that share a corner
       with the face closest to the query point (libigl's AABB answer: ``watermark.aabb``);
    2. where that finds nothing: every crossing of the ray from ``origin`` (libigl AABB
       ``intersect_ray``, in coordinates scaled to unit edge length: its single-precision test
       misses small triangles otherwise);
    3. a meeting point farther from the query than ``RAY_MAX_RATIO`` times the closest-point
       distance (plus 1e-9 edge lengths) is refused, and the closest point is used instead
       (counted in ``n_fallback``), unless the line passes through a vertex of the tested mesh:
       on a renumbered copy of the watermarked mesh every line from the origin through an
       original vertex meets its moved vertex exactly, whatever the angle, and is kept.
    """
    import igl
    import scipy.sparse as sp

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    q = np.ascontiguousarray(query, dtype=np.float64)
    d = q - origin
    length = np.linalg.norm(d, axis=1)
    dirs = d / np.where(length > 0, length, 1.0)[:, None]
    sqd, face_id, closest = point_mesh_squared_distance(q, v, f)
    edge = _mean_edge(v, f)
    limit = RAY_MAX_RATIO * np.sqrt(sqd) + 1e-9 * edge
    # faces around the corners of the closest face: concatenated CSR rows, one run per corner
    inc = incidence if incidence is not None else sp.csr_matrix(
        (np.ones(f.size, dtype=np.int8), (f.ravel(), np.repeat(np.arange(len(f)), 3))), shape=(len(v), len(f)))
    corners = f[face_id].ravel()
    counts = np.diff(inc.indptr)[corners]
    offs = np.repeat(inc.indptr[corners] - (np.cumsum(counts) - counts), counts) + np.arange(counts.sum())
    cand = inc.indices[offs]
    owner = np.repeat(np.repeat(np.arange(len(q)), 3), counts)
    t, corner = _line_hits(q[owner], dirs[owner], v[f[cand]])
    good = ~np.isnan(t)
    best = np.full(len(q), np.inf)
    np.minimum.at(best, owner[good], np.abs(t[good]))
    tb = np.full(len(q), np.nan)
    match = good & (np.abs(np.where(good, t, 0.0)) == best[owner])
    tb[owner[match]] = t[match]
    at_vertex = np.zeros(len(q), dtype=bool)
    at_vertex[owner[match & corner]] = True
    miss = np.flatnonzero(np.isnan(tb))
    if len(miss):
        k = 1.0 / edge
        tree = igl.AABB()
        tree.init(np.ascontiguousarray(v * k), f)
        hits = tree.intersect_ray(np.ascontiguousarray(v * k), f,
                                  np.ascontiguousarray(np.tile(origin * k, (len(miss), 1))),
                                  np.ascontiguousarray(dirs[miss]))
        for i, h in zip(miss, hits):
            if h:
                ts = np.array([x[1] for x in h]) * edge - length[i]
                tb[i] = ts[np.argmin(np.abs(ts))]
    refused = ~(np.abs(tb) <= limit) & ~at_vertex  # NaN (no meeting point) is refused too
    out = q + np.where(refused, 0.0, tb)[:, None] * dirs
    out[refused] = closest[refused]
    return out, int(refused.sum())


def resample(tested: Mesh, matrix: np.ndarray, query: np.ndarray, how: str,
             origin: np.ndarray | None = None, stats: dict | None = None) -> np.ndarray:
    """Positions on the aligned tested mesh that stand for the original points ``query``.

    ``ray`` needs ``origin``, the point the lines start from (the frame origin of the original);
    ``stats``, when given, receives ``ray_fallback`` (queries that fell back to the closest point).
    """
    aligned = _apply(matrix, tested.vertices)
    if how == "ray":
        if origin is None:
            raise ValueError("resample='ray' needs the ray origin")
        points, n_fallback = ray_points(aligned, tested.faces, query, np.asarray(origin, dtype=np.float64),
                                        tested.vertex_face_incidence)
        if stats is not None:
            stats["ray_fallback"] = stats.get("ray_fallback", 0) + n_fallback
        return points
    if how == "nearest":
        _, idx = cKDTree(aligned).query(query)
        return aligned[idx]
    if how == "closest":
        return point_mesh_squared_distance(query, aligned, tested.faces)[2]
    raise ValueError(f"unknown resampling {how!r}")


def _coordinate_hash(v: np.ndarray) -> np.ndarray:
    """One uint64 per row of the (n, 3) float64 array: its bit patterns mixed by odd multipliers."""
    bits = np.ascontiguousarray(v).view(np.uint64)
    with np.errstate(over="ignore"):
        return ((bits[:, 0] * np.uint64(0x9E3779B97F4A7C15)) ^ (bits[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F))
                ^ (bits[:, 2] * np.uint64(0x165667B19E3779F9)))


def vertex_permutation(tested_vertices: np.ndarray, reference_vertices: np.ndarray) -> np.ndarray | None:
    """Exact correspondence of two vertex sets equal up to order, or None when they differ.

    Returns ``idx`` with ``tested_vertices[idx] == reference_vertices`` bit for bit (so the tested
    vertex ``idx[i]`` stands for reference vertex i), when the two (n, 3) arrays hold the same
    multiset of coordinate triples; None otherwise (other counts, any coordinate that differs, a
    triple repeated a different number of times). Both are sorted by a 64-bit hash of the
    coordinates' bits (one ``argsort``; when two different triples share a hash, a lexicographic
    sort, ``np.lexsort``, decides). Equal coordinates are paired in order of their ids, which for
    exactly repeated vertices is as good as any pairing (they are the same point). -0.0 and 0.0
    are equal. This is what a renumbering (the ``reorder`` file attack) keeps: the
    resynchronisation is exact and costs two sorts instead of an alignment and a closest-point
    search (issue 16).
    """
    t = np.asarray(tested_vertices, dtype=np.float64)
    r = np.asarray(reference_vertices, dtype=np.float64)
    if t.shape != r.shape or t.ndim != 2 or t.shape[1] != 3:
        return None
    if len(t) == 0:
        return np.zeros(0, dtype=np.int64)
    t = t + 0.0  # -0.0 -> 0.0, so that the hash, the sort and the comparison agree
    r = r + 0.0
    ht, hr = _coordinate_hash(t), _coordinate_hash(r)
    ot, orr = np.argsort(ht), np.argsort(hr)
    if not np.array_equal(ht[ot], hr[orr]):
        return None  # different hash multisets: different coordinate multisets
    if not np.array_equal(t[ot], r[orr]):  # a hash collision between different triples: sort exactly
        ot = np.lexsort((t[:, 2], t[:, 1], t[:, 0]))
        orr = np.lexsort((r[:, 2], r[:, 1], r[:, 0]))
        if not np.array_equal(t[ot], r[orr]):
            return None
    idx = np.empty(len(r), dtype=np.int64)
    idx[orr] = ot
    return idx
