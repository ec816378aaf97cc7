"""The compiled loops of MSDM (``bench.metrics.msdm``): ring walks, curvature, window statistics.

Each loop follows one routine of MEPP v1 (``MEPP-team/MEPP``), named in its docstring; the order of
the floating-point operations is kept where it can move a result (the order in which the window
samples are collected decides the covariance pairing). Sequential by nature (a depth-first walk
per vertex, a Jacobi iteration per tensor), hence numba.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_PI_CURV = 3.14159265359  # Curvature_Component.cpp m_pi
_PI_GAUSS = 3.141592  # MSDM_Component.cpp, in the Gaussian weight


@njit(cache=True, error_model="numpy")
def rings(f, n, start, opp, border_next, border_src):
    """Every vertex's one-ring in CGAL's ``Halfedge_around_vertex_circulator`` order.

    Halfedge ``3t + k`` runs from ``f[t, k]`` to ``f[t, (k+1) % 3]``; ``3m + j`` is the border
    halfedge opposite the interior halfedge ``border_src[j]``. ``start[v]`` is the incoming
    halfedge the polyhedron builder left at ``v``; the circulator steps ``h <- opposite(next(h))``.
    Returns CSR ``(ptr, nb, f_in, f_out)``: per slot the neighbour (the source of ``h``), the face of
    ``h`` (incoming) and of its opposite (outgoing), ``-1`` on the border side.
    """
    m = f.shape[0]
    deg = np.zeros(n, np.int64)
    for t in range(m):
        for k in range(3):
            deg[f[t, k]] += 1
            if opp[3 * t + k] >= 3 * m:  # a border edge adds one slot at each end
                deg[f[t, (k + 1) % 3]] += 1
    ptr = np.zeros(n + 1, np.int64)
    for v in range(n):
        ptr[v + 1] = ptr[v] + deg[v]
    nb = np.empty(ptr[n], np.int64)
    f_in = np.empty(ptr[n], np.int64)
    f_out = np.empty(ptr[n], np.int64)
    fill = ptr[:-1].copy()
    for v in range(n):
        h0 = start[v]
        if h0 < 0:
            continue
        h = h0
        while True:
            s = fill[v]
            if s >= ptr[v + 1]:  # a second fan not reached from the first (non-manifold vertex)
                break
            fill[v] += 1
            o = opp[h]
            if h < 3 * m:
                nb[s] = f[h // 3, h % 3]
                f_in[s] = h // 3
                f_out[s] = o // 3 if o < 3 * m else -1
                nxt = 3 * (h // 3) + (h % 3 + 1) % 3
            else:  # border halfedge: source is the target of its interior opposite
                nb[s] = f[o // 3, (o % 3 + 1) % 3]
                f_in[s] = -1
                f_out[s] = o // 3
                nxt = border_next[h - 3 * m]
            h = opp[nxt]
            if h == h0:
                break
    return ptr, nb, f_in, f_out


@njit(cache=True, error_model="numpy")
def _jacobi(a, u):
    """``ValPro`` of MEPP's ``extract_Vpropres.cpp`` (Jacobi, ER = 1e-15, IM = 10000) on a 3x3
    matrix, 0-based here; ``a`` is overwritten, its diagonal holds the eigenvalues. False when no
    pivot is found (a NaN matrix)."""
    ni, nj, it = -1, 0, 0
    for i in range(3):
        for j in range(3):
            u[i, j] = 0.0
    xnd, st = 0.0, 0.0
    for i in range(3):
        u[i, i] = 1.0
        xnd += a[i, i] * a[i, i]
        for j in range(i + 1, 3):
            st += a[i, j] * a[i, j]
    xna = xnd + 2.0 * st
    while True:
        st = 0.0
        for i in range(2):
            for j in range(i + 1, 3):
                te = abs(a[i, j])
                if te > st:
                    st, ni, nj = te, i, j
        if ni == -1:
            return False
        b = a[ni, ni] - a[nj, nj]
        if abs(b) > 2e-16:
            q = abs(b)
            p = -2.0 * a[ni, nj] if b < 0 else (2.0 * a[ni, nj] if b > 0 else 0.0)
            st = math.sqrt(p * p + q * q)
            c = math.sqrt((1.0 + q / st) / 2.0)
            s = p / (2.0 * st * c)
        else:
            c = 1.0 / math.sqrt(2.0)
            s = c if a[ni, nj] > 0 else (-c if a[ni, nj] < 0 else 0.0)
        for k in range(3):
            st = u[k, ni]
            u[k, ni] = c * st + s * u[k, nj]
            u[k, nj] = c * u[k, nj] - s * st
        for k in range(ni):
            st = a[k, ni]
            a[k, ni] = c * st + s * a[k, nj]
            a[k, nj] = c * a[k, nj] - s * st
        for k in range(ni + 1, nj):
            st = a[ni, k]
            a[ni, k] = c * st + s * a[k, nj]
            a[k, nj] = c * a[k, nj] - s * st
        for k in range(nj + 1, 3):
            st = a[ni, k]
            a[ni, k] = c * st + s * a[nj, k]
            a[nj, k] = c * a[nj, k] - s * st
        xnd = xnd + 2.0 * a[ni, nj] * a[ni, nj]
        st = a[ni, ni]
        a[ni, ni] = c * c * st + 2.0 * s * c * a[ni, nj] + s * s * a[nj, nj]
        a[nj, nj] = c * c * a[nj, nj] + s * s * st - 2.0 * s * c * a[ni, nj]
        a[ni, nj] = 0.0
        it += 1
        if abs(1.0 - xna / xnd) < 1e-15 or it > 10000:
            return True


@njit(cache=True, error_model="numpy")
def _walk(c, v, ptr, nb, radius, msdm_clip, seen, stack, xs, ss, ts):
    """The edges MEPP's sphere-bounded walk around ``c`` integrates, in its order.

    Depth-first from the centre (``std::stack``; each vertex entered once, ``seen[x] == c``); from
    an entered vertex ``a`` the ring edge to ``b`` is taken when ``a`` is the centre or
    ``(b - a) . (a - o) > 0``, and clipped at the sphere: ``V = (b - a) * t``. ``b`` is entered when
    the edge stays inside (``t >= 1``). ``msdm_clip`` selects ``sphere_clip_vector_MSDM`` (a
    zero-length edge is left as it is, ``t == 0`` becomes 0.01) over the curvature's
    ``sphere_clip_vector`` (a zero-length edge gets ``t = 0/0 = NaN``, as in MEPP). Returns
    ``(count, xs, ss, ts)``: per edge the vertex ``a``, its ring slot and ``t`` (1 when unclipped);
    the buffers are grown when full."""
    ox, oy, oz = v[c, 0], v[c, 1], v[c, 2]
    r2 = radius * radius
    cnt = 0
    stack[0] = c
    top = 1
    seen[c] = c
    while top > 0:
        top -= 1
        x = stack[top]
        px, py, pz = v[x, 0], v[x, 1], v[x, 2]
        wx, wy, wz = px - ox, py - oy, pz - oz
        for s in range(ptr[x], ptr[x + 1]):
            y = nb[s]
            vx, vy, vz = v[y, 0] - px, v[y, 1] - py, v[y, 2] - pz
            if x != c and not (vx * wx + vy * wy + vz * wz > 0.0):
                continue
            qa = vx * vx + vy * vy + vz * vz
            t, inside = 1.0, False
            if msdm_clip and qa == 0:
                pass
            else:
                qb = 2.0 * (vx * wx + vy * wy + vz * wz)
                qc = (wx * wx + wy * wy + wz * wz) - r2
                d = qb * qb - 4 * qa * qc
                if d >= 0:
                    tt = (-qb + math.sqrt(d)) / (2.0 * qa)
                    if not tt < 0.0:
                        if tt >= 1.0:
                            inside = True
                        else:
                            t = 0.01 if (msdm_clip and tt == 0) else tt
            if cnt == xs.shape[0]:
                xs2, ss2, ts2 = np.empty(2 * cnt, np.int64), np.empty(2 * cnt, np.int64), np.empty(2 * cnt)
                xs2[:cnt], ss2[:cnt], ts2[:cnt] = xs, ss, ts
                xs, ss, ts = xs2, ss2, ts2
            xs[cnt], ss[cnt], ts[cnt] = x, s, t
            cnt += 1
            if inside and seen[y] != c:
                seen[y] = c
                stack[top] = y
                top += 1
    return cnt, xs, ss, ts


@njit(cache=True, error_model="numpy")
def curvature(v, ptr, nb, f_in, f_out, fn, radius, coef):
    """MEPP's ``geodes_principal_curvature_per_vert`` + ``principal_curvature`` + MSDM's
    ``KmaxKmean``: per vertex ``(|k_max| + |k_min|) / 2 * coef``.

    Over the edges of ``_walk`` (curvature clip) that are not border edges: the tensor
    ``sum beta/|V| V V^T / (pi r^2)``, ``beta = asin((n_in x n_out) . V / |V|)`` clamped
    (``fix_sine``). A zero-length interior edge at the centre makes the tensor NaN and the
    curvature 0, as in MEPP. Eigenvalues by ``ValPro``, sorted by decreasing absolute value
    (``EigSrt``)."""
    n = v.shape[0]
    out = np.zeros(n)
    seen = np.full(n, -1, np.int64)
    stack = np.empty(n, np.int64)
    xs, ss, ts = np.empty(64, np.int64), np.empty(64, np.int64), np.empty(64)
    a = np.empty((3, 3))
    u = np.empty((3, 3))
    for c in range(n):
        for i in range(3):
            for j in range(3):
                a[i, j] = 0.0
        cnt, xs, ss, ts = _walk(c, v, ptr, nb, radius, False, seen, stack, xs, ss, ts)
        for e in range(cnt):
            s = ss[e]
            if f_in[s] < 0 or f_out[s] < 0:
                continue
            x, y, t = xs[e], nb[s], ts[e]
            vx, vy, vz = (v[y, 0] - v[x, 0]) * t, (v[y, 1] - v[x, 1]) * t, (v[y, 2] - v[x, 2]) * t
            ln = math.sqrt(vx * vx + vy * vy + vz * vz)
            n1 = fn[f_in[s]]
            n2 = fn[f_out[s]]
            cx = n1[1] * n2[2] - n1[2] * n2[1]
            cy = n1[2] * n2[0] - n1[0] * n2[2]
            cz = n1[0] * n2[1] - n1[1] * n2[0]
            sine = (cx * vx + cy * vy + cz * vz) / ln
            if sine >= 1:
                beta = _PI_CURV / 2
            elif sine <= -1:
                beta = -_PI_CURV / 2
            else:
                beta = math.asin(sine)
            co = beta / ln
            ev = (vx, vy, vz)
            for i in range(3):
                for j in range(3):
                    a[i, j] += co * ev[i] * ev[j]
        area = _PI_CURV * radius * radius
        for i in range(3):
            for j in range(3):
                a[i, j] /= area
        if a[0, 1] == 0 and a[0, 2] == 0 and a[1, 0] == 0 and a[1, 2] == 0 and a[2, 1] == 0 and a[2, 0] == 0:
            ok = True
        else:
            ok = _jacobi(a, u)
        if ok:
            d = (a[0, 0], a[1, 1], a[2, 2])
            # EigSrt: straight insertion by decreasing |eigenvalue|, a tie going to the later one
            k, p = 0, d[0]
            for j in (1, 2):
                if abs(d[j]) >= abs(p):
                    k, p = j, d[j]
            d0 = p
            d1 = d[0] if k == 1 else d[1]
            d2 = d[0] if k == 2 else d[2]
            if abs(d2) >= abs(d1):
                d1 = d2
            kmax = d0 if d0 > 0 else -d0
            kmin = d1 if d0 > 0 else -d1
            out[c] = (kmax * coef + abs(kmin * coef)) / 2.0
    return out


@njit(cache=True, error_model="numpy")
def _gauss(d, dim):
    return 1 / 0.008 / dim / math.sqrt(2 * _PI_GAUSS) * math.exp(-(d * d) / 2 / 0.008 / 0.008 / dim / dim)


@njit(cache=True, error_model="numpy")
def _samples(c, v, ptr, nb, curv, radius, seen, stack, buf, td, tp):
    """``ComputeLocalCurvatureStatistics_PerVertex``'s samples around ``c`` into ``td`` / ``tp``
    (grown when needed): one per edge of ``_walk`` (MSDM clip), the far vertex, or the clip point
    with the curvature interpolated linearly along the edge. Returns ``(count, buf, td, tp)``."""
    xs, ss, ts = buf
    cnt, xs, ss, ts = _walk(c, v, ptr, nb, radius, True, seen, stack, xs, ss, ts)
    if td.shape[0] < cnt:
        td, tp = np.empty(xs.shape[0]), np.empty((xs.shape[0], 3))
    for e in range(cnt):
        x, y, t = xs[e], nb[ss[e]], ts[e]
        vx, vy, vz = v[y, 0] - v[x, 0], v[y, 1] - v[x, 1], v[y, 2] - v[x, 2]
        len_old = math.sqrt(vx * vx + vy * vy + vz * vz)
        vx, vy, vz = vx * t, vy * t, vz * t
        len_edge = math.sqrt(vx * vx + vy * vy + vz * vz)
        if len_old != 0:
            td[e] = (1 - len_edge / len_old) * curv[x] + len_edge / len_old * curv[y]
            tp[e, 0], tp[e, 1], tp[e, 2] = v[x, 0] + vx, v[x, 1] + vy, v[x, 2] + vz
        else:
            td[e] = curv[y]
            tp[e, 0], tp[e, 1], tp[e, 2] = v[y, 0], v[y, 1], v[y, 2]
    return cnt, (xs, ss, ts), td, tp


@njit(cache=True, error_model="numpy")
def _moments(c, v, td, tp, cnt, dim):
    """Gaussian-weighted mean and standard deviation of the samples (weights kept as float32 for
    the variance, ``tab_wi`` in MEPP)."""
    sw, sd = 0.0, 0.0
    wf = np.empty(cnt)
    for i in range(cnt):
        dx, dy, dz = tp[i, 0] - v[c, 0], tp[i, 1] - v[c, 1], tp[i, 2] - v[c, 2]
        w = _gauss(math.sqrt(dx * dx + dy * dy + dz * dz), dim)
        wf[i] = np.float32(w)
        sw += w
        sd += td[i] * w
    mu = sd / sw
    var = 0.0
    for i in range(cnt):
        var += wf[i] * (td[i] - mu) ** 2
    return mu, math.sqrt(var / sw)


@njit(cache=True, error_model="numpy")
def _one_sided(d1, p1, n1, m1, d2, p2, n2, m2, ecart, cx, cy, cz, dim):
    """One half of ``ProcessCovariance_PerVertex``: each sample of window 1 is paired with the
    nearest sample of window 2 among the indices ``[i - 2 ecart, i + 2 ecart]``; weights centred
    on the second mesh's vertex."""
    s, sw = 0.0, 0.0
    for i in range(n1):
        lo = max(i - 2 * ecart, 0)
        hi = min(i + 2 * ecart, n2 - 1)
        x2 = d2[lo]
        bq = (p2[lo, 0] - p1[i, 0]) ** 2 + (p2[lo, 1] - p1[i, 1]) ** 2 + (p2[lo, 2] - p1[i, 2]) ** 2
        best = math.sqrt(bq)
        for j in range(lo + 1, hi + 1):
            q = (p2[j, 0] - p1[i, 0]) ** 2 + (p2[j, 1] - p1[i, 1]) ** 2 + (p2[j, 2] - p1[i, 2]) ** 2
            # MEPP compares the square roots; sqrt is monotone, so only q < bq can win (the root
            # decides a tie of the roots, as in MEPP)
            if q < bq:
                b = math.sqrt(q)
                if b < best:
                    best, bq, x2 = b, q, d2[j]
        dx, dy, dz = p1[i, 0] - cx, p1[i, 1] - cy, p1[i, 2] - cz
        w = _gauss(math.sqrt(dx * dx + dy * dy + dz * dz), dim)
        sw += w
        s += w * (d1[i] - m1) * (x2 - m2)
    return s / sw


@njit(cache=True, error_model="numpy")
def _statistics_range(c0, c1, v1, ptr1, nb1, k1, v2, ptr2, nb2, k2, radius, dim, out):
    """``statistics`` for the vertices ``c0 <= c < c1`` (own walk buffers)."""
    n = v1.shape[0]
    seen1 = np.full(n, -1, np.int64)
    seen2 = np.full(n, -1, np.int64)
    st1 = np.empty(n, np.int64)
    st2 = np.empty(n, np.int64)
    td1, tp1 = np.empty(256), np.empty((256, 3))
    td2, tp2 = np.empty(256), np.empty((256, 3))
    b1 = (np.empty(256, np.int64), np.empty(256, np.int64), np.empty(256))
    b2 = (np.empty(256, np.int64), np.empty(256, np.int64), np.empty(256))
    for c in range(c0, c1):
        m1, b1, td1, tp1 = _samples(c, v1, ptr1, nb1, k1, radius, seen1, st1, b1, td1, tp1)
        m2, b2, td2, tp2 = _samples(c, v2, ptr2, nb2, k2, radius, seen2, st2, b2, td2, tp2)
        if m1 == 0 or m2 == 0:
            continue
        mu1, s1 = _moments(c, v1, td1, tp1, m1, dim)
        mu2, s2 = _moments(c, v2, td2, tp2, m2, dim)
        ecart = abs(m1 - m2)
        cx, cy, cz = v2[c, 0], v2[c, 1], v2[c, 2]
        cov1 = _one_sided(td1, tp1, m1, mu1, td2, tp2, m2, mu2, ecart, cx, cy, cz, dim)
        cov2 = _one_sided(td2, tp2, m2, mu2, td1, tp1, m1, mu1, ecart, cx, cy, cz, dim)
        out[c, 0] = np.float32(mu1)
        out[c, 1] = np.float32(mu2)
        out[c, 2] = np.float32(s1)
        out[c, 3] = np.float32(s2)
        out[c, 4] = np.float32((cov2 + cov1) / 2)


@njit(cache=True, error_model="numpy", parallel=True)
def statistics(v1, ptr1, nb1, k1, v2, ptr2, nb2, k2, radius, dim):
    """``ComputeLocalCurvatureStatistics``: per vertex pair the two windows' means, deviations and
    the covariance, stored as float32 as in MEPP's vertex items; shape (n, 5) =
    ``(mu_x, mu_y, sigma_x, sigma_y, sigma_xy)``. A vertex without samples gets NaN. Vertices are
    independent: ranges of them run in parallel, each with its own buffers (same values)."""
    n = v1.shape[0]
    out = np.full((n, 5), np.nan)
    chunks = 64
    step = (n + chunks - 1) // chunks
    for i in prange(chunks):
        c0 = i * step
        c1 = min(n, c0 + step)
        if c0 < c1:
            _statistics_range(c0, c1, v1, ptr1, nb1, k1, v2, ptr2, nb2, k2, radius, dim, out)
    return out
