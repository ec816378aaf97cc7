"""MSDM (Lavoué et al. 2006), the mesh structural distortion measure, as MEPP v1 computes it.

This is the metric of the Wang et al. 2010 benchmark's Perceptual protocol, not MSDM2 (2011, in
``bench.metrics.msdm2``). It follows MEPP v1's component (``MEPP-team/MEPP``,
``src/components/Distance/MSDM/src/MSDM_Component.cpp``, its plugin
``mepp_component_MSDM_plugin.cpp`` for the defaults, and the curvature of
``src/components/Analysis/Curvature/src/Curvature_Component.cpp``), see ``docs/msdm.md``:

* ``maxdim``: the largest bounding-box side of the reference (MEPP's first mesh).
* Curvature on each mesh: normal-cycle tensor over the sphere-clipped walk of radius
  ``0.005 * maxdim`` (the dialog value, a float32: 0.004999999888...), per vertex
  ``C = (|k_max| + |k_min|) / 2 * maxdim`` (``KmaxKmean``).
* Per vertex and per mesh, a window of radius ``0.015 * maxdim`` walked on that mesh; each edge the
  walk integrates is one sample (its far end, or its clipped end with linearly interpolated
  curvature), in the walk's order. Gaussian weights ``sigma = 0.008 * maxdim``; weighted mean and
  standard deviation; the covariance pairs each sample with the nearest sample of the other window
  among the indices within ``2 |n_x - n_y|`` of its own, both ways, averaged.
* ``L = |mu_x - mu_y| / (max + 1)``, ``C = |s_x - s_y| / (max + 1)``,
  ``S = |s_x s_y - s_xy| / (s_x s_y + 1)``; local ``((L^3 + C^3 + 0.5 S^3) / 2.5)^(1/3)``;
  global ``(mean local^3)^0.33333`` (MEPP's exponent).
* MSDM needs vertex correspondence: vertex ``i`` of one mesh is vertex ``i`` of the other.

Two properties of MEPP's code move the values by several per cent and are reproduced:

* Its OFF reader parses coordinates into ``float`` (``mepp_reader=True`` rounds the inputs to
  float32 the same way, from their ``%.17g`` text, see ``mepp_float32``; exact-zero tests on
  degenerate faces depend on it).
* The sample order, hence the covariance pairing, follows each vertex's ring order in CGAL's
  ``Polyhedron_3``: the ring starts at the halfedge the incremental builder leaves at the vertex
  (the incoming halfedge of the last face of the file that holds it) and turns like CGAL's
  ``Halfedge_around_vertex_circulator`` (``h <- opposite(next(h))``). The faces must therefore be
  given in the file's order.

Facet normals are MEPP's ``Facet_normal``: the sum over the three corners of the corner's cross
product divided by its norm rounded to float, then normalised. The means, deviations and covariance
are stored as float32 (MEPP's ``MSDM_Vertex`` fields), the weights of the variance too (``tab_wi``).
"""
from __future__ import annotations

import numpy as np

from watermark.errors import MeshError

from . import msdm_kernels as _k
from .curvature import max_bbox_side
from .mepp2_surface import problem_vertices

__all__ = ["msdm", "prepare", "MsdmSurface", "mepp_float32"]

RADIUS_CURVATURE = float(np.float32(0.005))  # MSDM dialog "Radius" (a QDoubleSpinBox read as float)
RADIUS_WINDOW = 0.015
_EXPONENT = 0.33333  # MEPP: L = pow(mean, 0.33333)


def mepp_float32(v: np.ndarray) -> np.ndarray:
    """The coordinates MEPP's OFF reader holds after parsing a file written with ``%.17g``
    (meshmark's ``save_mesh``, the reference pairs): each decimal rounded to the nearest float
    (``operator>>`` into ``float``, glibc's correctly rounded ``strtof``), as float64.

    Rounding the float64 value instead differs exactly when it lies halfway between two floats
    (its 29 dropped mantissa bits are 1000...0): the decimal text is then slightly above or below
    the midpoint and decides, where a float64 -> float32 cast rounds to even. Quantized
    coordinates, with their short mantissas, hit that case often."""
    from fractions import Fraction

    x = np.ascontiguousarray(v, dtype=np.float64)
    out = x.astype(np.float32)
    bits = x.view(np.uint64)
    half = ((bits & np.uint64((1 << 29) - 1)) == np.uint64(1 << 28)) & (np.abs(x) >= np.finfo(np.float32).tiny)
    for i in zip(*np.nonzero(half)):
        xi = float(x[i])
        d, e = Fraction("%.17g" % xi), Fraction(xi)
        if d == e:
            continue  # a true tie: round half to even, as the cast did
        f = out[i]  # one of the two floats around the midpoint xi; the other one:
        g = np.nextafter(f, np.float32(-np.inf if float(f) > xi else np.inf))
        out[i] = max(f, g) if d > e else min(f, g)
    return out.astype(np.float64)


def _facet_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """MEPP's ``Facet_normal`` for triangles (see the module docstring); a zero vector for a
    face whose corners all have zero cross products."""
    p = v[f]  # (m, 3, 3)
    total = np.zeros((len(f), 3))
    for k in range(3):
        a, b, c = p[:, k], p[:, (k + 1) % 3], p[:, (k + 2) % 3]
        cr = np.cross(b - a, c - b)
        sq = np.einsum("ij,ij->i", cr, cr)
        nf = np.sqrt(sq).astype(np.float32).astype(np.float64)
        total += np.divide(cr, nf[:, None], out=cr.copy(), where=(sq != 0)[:, None])
    sq = np.einsum("ij,ij->i", total, total)
    return np.divide(total, np.sqrt(sq)[:, None], out=np.zeros_like(total), where=(sq != 0.0)[:, None])


def _halfedges(f: np.ndarray, n: int):
    """Opposites, border links and every vertex's starting halfedge, as CGAL's
    ``Polyhedron_incremental_builder_3`` leaves them after adding the faces in order."""
    m = len(f)
    src = f.ravel()
    dst = f[:, [1, 2, 0]].ravel()
    key = src * n + dst
    order = np.argsort(key, kind="stable")
    ks = key[order]
    rkey = dst * n + src
    j = np.minimum(np.searchsorted(ks, rkey), len(ks) - 1)
    found = ks[j] == rkey
    opp = np.where(found, order[j], -1).astype(np.int64)
    # border halfedges 3m + j, opposite the interior halfedges without a twin
    lone = np.flatnonzero(~found)
    opp[lone] = 3 * m + np.arange(len(lone))
    opp = np.concatenate([opp, lone])
    # next of a border halfedge b -> a (twin of a -> b) is the border halfedge leaving a, i.e. the
    # twin of the lone interior halfedge c -> a; one per vertex on a manifold border
    leaving = np.full(n, -1, dtype=np.int64)
    leaving[dst[lone]] = 3 * m + np.arange(len(lone))  # border halfedge starting at dst(lone)
    border_next = leaving[src[lone]]
    # the builder sets each vertex's halfedge to the face's halfedge pointing into it, face after
    # face: the last face holding the vertex wins
    start = np.full(n, -1, dtype=np.int64)
    corner = np.arange(3 * m)
    start[dst[corner]] = corner  # fancy assignment keeps the last write per vertex
    return opp, border_next, lone, start


class MsdmSurface:
    """One mesh as MEPP v1 holds it: positions (float32-rounded when emulating its reader),
    rings in CGAL order, MEPP's facet normals; curvature fields by ``(radius, coef)``."""

    def __init__(self, v, f, mepp_reader: bool = True):
        v = np.asarray(v, dtype=np.float64)
        f = np.ascontiguousarray(f, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or not len(v) or not len(f):
            raise MeshError("MSDM: expected non-empty vertices (n, 3) and triangles (m, 3)")
        if f.min() < 0 or f.max() >= len(v):
            raise MeshError("MSDM: face index out of range")
        if not np.isfinite(v).all():
            raise MeshError("MSDM: NaN or infinite vertex coordinates")
        if mepp_reader:
            v = mepp_float32(v)
        n = len(v)
        bad = problem_vertices(f, n)
        if bad.any():
            raise MeshError(f"MSDM: vertex {int(np.flatnonzero(bad)[0])} is not manifold (several fans, a "
                            "repeated corner or a non-manifold / inconsistently oriented edge), which "
                            "MEPP's polyhedron builder refuses or joins in an order msdm does not model")
        self.v = np.ascontiguousarray(v)
        self.f = f
        self.n = n
        self.used = np.zeros(n, dtype=bool)
        self.used[f.ravel()] = True
        self.maxdim = max_bbox_side(v[self.used])
        opp, border_next, lone, start = _halfedges(f, n)
        self.ptr, self.nb, self.f_in, self.f_out = _k.rings(f, n, start, opp, border_next, lone)
        self.fn = _facet_normals(self.v, f)
        self._curv: dict[tuple[float, float], np.ndarray] = {}

    def curvature(self, radius: float, coef: float) -> np.ndarray:
        key = (radius, coef)
        if key not in self._curv:
            self._curv[key] = _k.curvature(self.v, self.ptr, self.nb, self.f_in, self.f_out, self.fn,
                                           radius, coef)
        return self._curv[key]


def prepare(v, f, mepp_reader: bool = True) -> MsdmSurface:
    """The reference side of ``msdm`` (rings, normals; its curvature is computed on first use)."""
    return MsdmSurface(v, f, mepp_reader)


def msdm(v_ref, f_ref, v_other, f_other, *, mepp_reader: bool = True,
         prep_ref: MsdmSurface | None = None) -> dict:
    """MSDM of ``other`` against ``ref`` (MEPP's first mesh), vertex ``i`` against vertex ``i``.

    Returns ``{"msdm": global value, "local": per-vertex values (NaN at unreferenced vertices,
    which MEPP's reader removes and the global value leaves out)}``. Raises ``MeshError`` when the
    two meshes do not have the same number of vertices and faces: MSDM needs correspondence.
    """
    nv1, nv2 = len(v_ref), len(v_other)
    nf1, nf2 = len(f_ref), len(f_other)
    if nv1 != nv2 or nf1 != nf2:
        raise MeshError(f"MSDM needs vertex correspondence: {nv1} vertices / {nf1} faces against "
                        f"{nv2} / {nf2} (use mrms, hausdorff or msdm2 for remeshed pairs)")
    x = prep_ref if prep_ref is not None else MsdmSurface(v_ref, f_ref, mepp_reader)
    y = MsdmSurface(v_other, f_other, mepp_reader)
    if not np.array_equal(x.used, y.used):
        raise MeshError("MSDM needs vertex correspondence: the meshes reference different vertices")
    dim = x.maxdim
    r_curv = RADIUS_CURVATURE * dim
    kx = x.curvature(r_curv, dim)
    ky = y.curvature(r_curv, dim)
    st = _k.statistics(x.v, x.ptr, x.nb, kx, y.v, y.ptr, y.nb, ky, RADIUS_WINDOW * dim, dim)
    mx, my, sx, sy, sxy = st.T
    lum = np.abs(mx - my) / (np.maximum(mx, my) + 1)
    con = np.abs(sx - sy) / (np.maximum(sx, sy) + 1)
    stru = np.abs(sx * sy - sxy) / (sx * sy + 1)
    local = ((lum ** 3 + con ** 3 + 0.5 * stru ** 3) / 2.5) ** (1.0 / 3.0)
    local[~x.used] = np.nan
    value = float(np.mean(local[x.used] ** 3) ** _EXPONENT)
    return {"msdm": value, "local": local}
