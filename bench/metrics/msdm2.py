"""MSDM2 (Lavoué 2011), the multiscale mesh structural distortion measure, in numpy.

This follows MEPP2's reference implementation (``FEVV/Filters/CGAL/Surface_mesh/msdm2.h`` and the
normal-cycle curvature of ``FEVV/Filters/Generic/Manifold/Curvature/curvature.hpp``) step by step,
vectorised over all vertices at once. ``msdm2_directed(vx, fx, vy, fy)`` is MEPP2's
``process_msdm2_multires(degraded=X, original=Y)``: it iterates over the vertices of X and projects
them onto Y.

What MEPP2 does, and therefore what this module does (see ``docs/msdm2.md``):

* ``maxdim`` is the largest side of the axis-aligned bounding box of **X** (the iterated mesh); it
  sets the radii of both meshes' curvature and scales both curvature fields.
* Three scales: curvature radius ``r = rc * maxdim`` with ``rc = 0.002, 0.003, 0.004`` (accumulated
  as ``0.002 + 0.001 + 0.001`` like MEPP2), neighbourhood radius ``h = rc * 5 * maxdim``.
* Neighbourhoods (curvature and statistics alike) are not Euclidean balls but MEPP2's "geodesic"
  traversal: starting at the centre vertex ``o``, a vertex ``w`` is entered from an already
  entered vertex ``a`` if ``w`` lies in the ball and either ``a`` is the centre or the edge points
  outwards, ``(w - a) . (a - o) > 0``. Every such outward edge of an entered vertex is integrated;
  an edge leaving the ball is clipped at the sphere.
* Curvature tensor: ``sum beta_e * |clipped e| * e e^T / |e|^2`` over those edges, divided by
  ``pi r^2``; ``beta_e = asin((n1 x n2) . e / |e|)`` (clamped, so folds beyond 90 degrees fold
  back), border edges contribute nothing. Eigenvalues sorted by decreasing absolute value; per
  vertex ``C = (|l0| + |l1|) / 2 * maxdim``.
* Curvature on Y at the projection of a vertex ``v`` of X onto face ``(x1, x2, x3)``: weights are
  Heron areas of the triangles ``(v, x2, x3)``, ``(x1, v, x3)``, ``(x1, x2, v)`` built with the
  *unprojected* vertex ``v`` (MEPP2's choice, not exact barycentric coordinates).
* Statistics over the neighbourhood of X (centre, every entered vertex once, every clipped edge
  end with linearly interpolated curvature) and its image on Y (the same samples, at the
  projections of the entered vertices, clipped samples interpolated along the projected edge).
  Gaussian weights ``exp(-d^2 / (2 sigma^2))``, ``sigma = h / 2``, with ``d`` measured from the
  centre on X and from the centre's projection on Y. The covariance uses the Y weights and is
  divided by the sum of the X weights, as in MEPP2.
* Per scale ``(L + C + 0.5 S) / 2.5``; per vertex the mean over the scales; global
  ``(mean local^3)^(1/3)``.

Degenerate input, as MEPP2 treats it (issue 18, ``docs/msdm2.md`` "Degenerate meshes"):

* The arrays are measured as given (load files with ``watermark.mesh.load_mesh_as_given``), then
  turned into the mesh MEPP2's reader builds (``bench.metrics.mepp2_surface``): where CGAL's ``Euler::add_face``
  refuses a face (non-manifold edge or vertex, a directed edge used twice, a repeated corner) the
  reader gives its faulty corners new copies; the copies are iterated over too and count in the
  global value. ``local_x`` / ``local_y`` hold the values of the given vertices only.
* A zero-area face has a NaN unit normal in MEPP2, a zero-length edge a 0/0 sine: a curvature
  neighbourhood that integrates such an interior edge has a NaN tensor, Eigen's solver fails and
  the vertex's curvature is 0. We give those vertices 0 (without computing NaN).
"""
from __future__ import annotations

import numpy as np

from . import curvature
from .curvature import PreparedMesh, row_dot, run_chunks
from .msdm2_kernels import heron_weights, statistics

__all__ = ["msdm2", "msdm2_directed", "prepare"]

_NB_LEVELS = 3
_RC0, _RC_STEP = 0.002, 0.001
_NEIGH_FACTOR = 5.0
_C3 = 0.5  # weight of the structure term


def _scales():
    """MEPP2's radius_curvature values, accumulated in floating point like the C++ loop."""
    out, rc = [], _RC0
    for _ in range(_NB_LEVELS):
        out.append(rc)
        rc += _RC_STEP
    return out


def _match(px: np.ndarray, py: PreparedMesh):
    """Closest points on Y and MEPP2's interpolation weights for every vertex ``px`` of X.

    The closest face comes from libigl's AABB tree (``py.aabb()``: the tree and query that
    ``igl.point_mesh_squared_distance`` builds on every call); where two faces are equally close
    (the vertex projects onto an edge or a vertex of Y) it may pick another face than CGAL's tree.
    """
    _, fid, near = py.aabb().squared_distance(py.v, py.f, px)
    fid = np.asarray(fid, dtype=np.int64).ravel()
    near = np.ascontiguousarray(near, dtype=np.float64)
    tri = py.f[fid]
    return near, tri, heron_weights(px, py.v, tri)


def _local_value(cc, m, d1, d2, w1, w2):
    """MEPP2's compute_statistics for m centres at once (samples grouped by centre cc)."""
    sw1 = np.bincount(cc, weights=w1, minlength=m)
    sw2 = np.bincount(cc, weights=w2, minlength=m)
    z = np.zeros(m)
    ok1, ok2 = sw1 > 0, sw2 > 0
    mu1 = np.divide(np.bincount(cc, weights=w1 * d1, minlength=m), sw1, out=z.copy(), where=ok1)
    mu2 = np.divide(np.bincount(cc, weights=w2 * d2, minlength=m), sw2, out=z.copy(), where=ok2)
    r1 = d1 - mu1.take(cc)
    r2 = d2 - mu2.take(cc)
    var1 = np.divide(np.bincount(cc, weights=w1 * r1 * r1, minlength=m), sw1, out=z.copy(), where=ok1)
    var2 = np.divide(np.bincount(cc, weights=w2 * r2 * r2, minlength=m), sw2, out=z.copy(), where=ok2)
    # MEPP2 weights the covariance with the Y weights but divides by the sum of the X weights
    cov = np.divide(np.bincount(cc, weights=w2 * r1 * r2, minlength=m), sw1, out=z.copy(), where=ok1)
    s1, s2 = np.sqrt(var1), np.sqrt(var2)
    f1 = np.abs(mu1 - mu2) / (np.maximum(mu1, mu2) + 1)
    f2 = np.abs(s1 - s2) / (np.maximum(s1, s2) + 1)
    f3 = np.abs(s1 * s2 - cov) / (s1 * s2 + 1)
    return (f1 + f2 + _C3 * f3) / (2.0 + _C3)


def _directed(px: PreparedMesh, py: PreparedMesh):
    n = px.n
    maxdim = px.maxdim
    rcs = _scales()
    near, tri, wbar = _match(px.v, py)
    curv_r = [maxdim * rc for rc in rcs]
    kx = px.curvatures(curv_r, maxdim)
    ky = py.curvatures(curv_r, maxdim)
    k1 = [kx[r] for r in curv_r]
    k2 = [np.einsum("ij,ij->i", ky[r][tri], wbar) for r in curv_r]
    hs = [rc * _NEIGH_FACTOR * maxdim for rc in rcs]
    if curvature.COMPILED:
        local = statistics(px, hs, near, k1, k2)
    else:
        local = np.zeros(n)
        chunks, size = px.chunks()

        def work(c0, c1, visited):
            pc, pa, pd2, E = px.traverse_chunk(c0, c1, max(hs), visited,
                                              crossing=[h * h for h in hs])
            local[c0:c1] = _stats_chunk(pc, pa, pd2, E, c0, c1 - c0, near, k1, k2, hs)

        run_chunks(work, chunks, size * n)
    local /= _NB_LEVELS
    return float(np.mean(local ** 3) ** (1.0 / 3.0)), local


def _stats_chunk(pc, pa, pd2, E, c0, m, near, k1, k2, hs):
    """Sum over the scales of the local values of centres c0..c0+m."""
    # the image on Y of the neighbourhood: projections of the entered vertices
    q = near.take(pa, axis=0) - near.take(pc, axis=0)
    qd2 = row_dot(q, q)
    pl = pc - c0
    ec, ea, eb = E["c"], E["a"], E["b"]
    da2, db2, bh, ao, ab = E["da2"], E["db2"], E["bh"], E["ao"], E["ab"]
    A = row_dot(ab, ab)
    na = near.take(ea, axis=0)
    nao = na - near.take(ec, axis=0)
    nab = near.take(eb, axis=0) - na
    total = np.zeros(m)
    for lvl, h in enumerate(hs):
        h2 = h * h
        K1, K2 = k1[lvl], k2[lvl]
        sv = np.flatnonzero(pd2 <= h2)
        se = np.flatnonzero((da2 <= h2) & (db2 > h2))
        a_, b_ = ea.take(se), eb.take(se)
        # sphere_clip_vector_msdm2(o, h, p = a, v = b - a): |v| = 0, a negative discriminant
        # or t < 0 leave v whole; t < 1e-16 becomes 0.01
        Ae, Be = A.take(se), bh.take(se)
        disc = Be * Be - Ae * (da2.take(se) - h2)
        t = np.ones(len(se))
        good = np.flatnonzero((Ae != 0) & (disc >= 0))
        t[good] = (-Be.take(good) + np.sqrt(disc.take(good))) / Ae.take(good)
        t[(t < 0) | (t >= 1)] = 1.0
        t[t < 1e-16] = 0.01
        # samples: the centre and the entered vertices, then the clipped edge ends
        va = pa.take(sv)
        cc = np.concatenate([pl.take(sv), ec.take(se) - c0])
        ka, kb = K1.take(a_), K1.take(b_)
        d1 = np.concatenate([K1.take(va), ka + t * (kb - ka)])
        ka, kb = K2.take(a_), K2.take(b_)
        d2 = np.concatenate([K2.take(va), ka + t * (kb - ka)])
        tc = t[:, None]
        e1 = ao.take(se, axis=0) + tc * ab.take(se, axis=0)
        e2 = nao.take(se, axis=0) + tc * nab.take(se, axis=0)
        g1 = np.concatenate([pd2.take(sv), row_dot(e1, e1)])
        g2 = np.concatenate([qd2.take(sv), row_dot(e2, e2)])
        sig = h / 2
        w1 = np.exp(g1 * (-1.0 / (2 * sig * sig)))
        w2 = np.exp(g2 * (-1.0 / (2 * sig * sig)))
        total += _local_value(cc, m, d1, d2, w1, w2)
    return total


def msdm2_directed(vx, fx, vy, fy) -> tuple[float, np.ndarray]:
    """MSDM2 of X against Y: vertices of X projected on the surface of Y.

    This is MEPP2's ``process_msdm2_multires`` with X the "degraded" mesh (iterated over, its
    bounding box gives ``maxdim``) and Y the "original". Returns the global value and the
    per-vertex local values of X, shape ``(n_x,)``.
    """
    px = PreparedMesh(vx, fx)
    g, local = _directed(px, PreparedMesh(vy, fy, like=px))
    return g, local[:px.n_given]


def prepare(v, f) -> PreparedMesh:
    """The per-mesh part of MSDM2 (connectivity, edge terms, then curvatures and the AABB tree
    as they are needed), to pass as ``prep_y`` to every :func:`msdm2` call against the same Y
    (``bench.metrics.measure`` keeps it with the reference mesh). The values are the same bit for
    bit: a curvature radius is computed from a traversal at the largest radius asked for at the
    time, and a neighbourhood of a smaller radius is that traversal filtered by distance, in the
    same order (``PreparedMesh.traverse_chunk``); ``tests/test_msdm2.py`` compares."""
    return PreparedMesh(v, f)


def msdm2(vx, fx, vy, fy, symmetric: bool = True, prep_y: PreparedMesh | None = None) -> dict:
    """MSDM2 between X and Y (``prep_y``: ``prepare(vy, fy)`` kept from an earlier call, or None).

    ``x_to_y`` iterates over X (projected on Y), ``y_to_x`` the reverse; ``msdm2`` is their mean
    when ``symmetric`` (MEPP2's symmetric value), else ``x_to_y``. ``local_x`` / ``local_y`` are
    the per-vertex local values of each direction (``local_y`` is None when not symmetric), for
    the given vertices; ``local_x_copies`` / ``local_y_copies`` those of the vertex copies MEPP2's
    reader adds (``mepp2_surface``; usually empty): a global value is the cube mean of both.
    """
    # an attacked copy that moved only vertices shares the reference's connectivity
    px = PreparedMesh(vx, fx, like=prep_y)
    py = prep_y if prep_y is not None else PreparedMesh(vy, fy, like=px)
    if symmetric:
        # both directions need each mesh's curvature at the radii of both maxdims: one traversal
        radii = [md * rc for md in (px.maxdim, py.maxdim) for rc in _scales()]
        px.curvatures(radii)
        py.curvatures(radii)
    gx, lx = _directed(px, py)
    out = {"msdm2": gx, "x_to_y": gx, "y_to_x": None, "local_x": lx[:px.n_given], "local_y": None,
           "local_x_copies": lx[px.n_given:], "local_y_copies": None}
    if not symmetric:
        return out
    gy, ly = _directed(py, px)
    out.update(msdm2=0.5 * (gx + gy), y_to_x=gy, local_y=ly[:py.n_given], local_y_copies=ly[py.n_given:])
    return out
