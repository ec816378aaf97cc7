"""The mesh MEPP2's reader builds from triangle arrays (the input side of ``bench.metrics.msdm2``).

CGAL's ``Surface_mesh`` is built face by face with ``Euler::add_face``; where it refuses a face
(non-manifold edge or vertex, a directed edge used twice, a repeated corner), MEPP2's reader gives
the faulty corners new vertex copies. ``mepp2_surface`` reproduces that: it returns the arrays of
the mesh MEPP2 measures, and which given vertex each appended copy copies (issue 18,
``docs/msdm2.md`` "Degenerate meshes").
"""
from __future__ import annotations

import numpy as np


def problem_vertices(f: np.ndarray, n: int) -> np.ndarray:
    """Vertices where MEPP2's reader may not take the faces as they are (boolean, shape (n,)).

    Those are the corners of a face with a repeated corner, the ends of a directed edge that two
    faces use (a non-manifold or inconsistently oriented edge) and the vertices whose faces form
    more than one fan. Everywhere else CGAL's incremental ``Euler::add_face`` accepts the faces in
    any order and builds exactly the given connectivity.
    """
    bad = np.zeros(n, dtype=bool)
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    bad[f[rep].ravel()] = True
    hs, hd = f.ravel(), f[:, [1, 2, 0]].ravel()
    key = hs * n + hd
    order = np.argsort(key, kind="stable")
    ks = key[order]
    dup = np.zeros(len(key), dtype=bool)
    same = ks[1:] == ks[:-1]
    dup[order[1:][same]] = True
    dup[order[:-1][same]] = True
    bad[hs[dup]] = True
    bad[hd[dup]] = True
    # fans: the corner at a of the face holding a -> b is joined to the corner at a of the face
    # holding b -> a (halfedge 3t + k goes from corner (t, k) to corner (t, k + 1))
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    okh = ~dup & ~np.repeat(rep, 3)
    rkey = hd * n + hs
    j = np.searchsorted(ks, rkey)
    j = np.minimum(j, len(ks) - 1)
    has = okh & (ks[j] == rkey)
    h = np.flatnonzero(has)
    g = order[j[h]]  # the halfedge b -> a of halfedge h (a -> b)
    tail_corner = h  # corner (t, k): the source a of h
    tgt_corner = 3 * (g // 3) + (g % 3 + 1) % 3  # corner of a (the target of g) in g's face
    m3 = 3 * len(f)
    graph = csr_matrix((np.ones(len(h), dtype=np.int8), (tail_corner, tgt_corner)), shape=(m3, m3))
    n_lab, label = connected_components(graph, directed=False)
    fan = np.unique(hs * np.int64(n_lab) + label)  # one entry per (vertex, fan)
    bad |= np.bincount(fan // n_lab, minlength=n) > 1
    return bad


def mepp2_surface(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh MEPP2 measures when it reads the vertices ``v`` and triangles ``f`` of a file.

    MEPP2's reader (``mesh_from_vector_representation``) adds the faces one by one, in file order,
    with CGAL's ``Euler::add_face``. When a face is refused (a repeated corner, a corner that is
    already an interior vertex, a directed edge that already has a face, or a patch that cannot
    be relinked around a vertex), it gives new copies to the "faulty" corners (a non-isolated,
    non-border vertex, or the start of an edge that already has a face; all three corners when
    none is faulty) and adds the face again; a face refused a second time is left out. The copies
    are new vertices at the same position, numbered after the file's vertices, and MSDM2 iterates
    over them too.

    Returns ``(vertices, faces, copied_from)``: the vertices (the given ones, then the copies),
    the faces MEPP2 keeps (the given ones, renumbered where a corner was copied) and, for each
    copy, the vertex it copies. A mesh without any problem vertex (``problem_vertices``) comes
    back as it is, without the face-by-face construction. Otherwise only the faces touching a
    problem vertex are replayed, in file order, through a halfedge structure that follows
    ``Euler::add_face`` step by step: elsewhere every face is accepted whatever the order.
    """
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64)
    n = len(v)
    bad = problem_vertices(f, n)
    if not bad.any():
        return v, f, np.zeros(0, dtype=np.int64)
    replay = np.flatnonzero(bad[f].any(axis=1))
    out = f.copy()
    keep = np.ones(len(f), dtype=bool)
    copies = _replay_add_face(n, f, replay, out, keep)
    src = np.asarray(copies, dtype=np.int64)
    return np.concatenate([v, v[src]]), out[keep], src


def _replay_add_face(n0: int, f: np.ndarray, replay: np.ndarray, out: np.ndarray,
                     keep: np.ndarray) -> list:
    """Replay CGAL ``Euler::add_face`` and MEPP2's vertex copies for the faces ``replay``.

    A sequential loop on purpose: each face's outcome depends on the faces added before it. It
    runs only over the faces touching a problem vertex (a few hundred on the reference pairs).
    Halfedges ``2e`` and ``2e + 1`` are the two sides of edge ``e``; ``vh[x]`` is a halfedge
    with target ``x`` (a border one when there is one), as in CGAL's ``Surface_mesh``.
    """
    vh: dict[int, int] = {}
    tgt: list[int] = []
    nxt: list[int] = []
    prv: list[int] = []
    fac: list[int] = []
    copies: list[int] = []

    def around(x):  # CGAL halfedges_around_target: h, opposite(next(h)), ...
        h = vh.get(x, -1)
        if h < 0:
            return
        hh = h
        while True:
            yield h
            h = nxt[h] ^ 1
            if h == hh:
                return

    def is_border_v(x):
        return any(fac[h] < 0 for h in around(x))

    def find(a, b):  # Surface_mesh::halfedge(source a, target b): a search around b
        for h in around(b):
            if tgt[h ^ 1] == a:
                return h
        return -1

    def add_edge(a, b):
        h = len(tgt)
        tgt.extend((b, a))
        nxt.extend((-1, -1))
        prv.extend((-1, -1))
        fac.extend((-1, -1))
        return h

    def add_face(vs, fi):
        k = len(vs)
        if len(set(vs)) < k:
            return False
        hs = [-1] * k
        new = [False] * k
        for i in range(k):
            x = vs[i]
            if vh.get(x, -1) >= 0 and not is_border_v(x):
                return False
            h = find(x, vs[(i + 1) % k])
            hs[i], new[i] = h, h < 0
            if h >= 0 and fac[h] >= 0:
                return False
        cache = []
        for i in range(k):
            ii = (i + 1) % k
            if not new[i] and not new[ii]:
                ip, inx = hs[i], hs[ii]
                if nxt[ip] != inx:  # relink a patch: look for a free gap around vs[ii]
                    bp = inx ^ 1
                    while True:
                        bp = nxt[bp] ^ 1
                        if fac[bp] < 0 and bp != ip:
                            break
                    bn = nxt[bp]
                    if bn == inx:
                        return False
                    cache += [(bp, nxt[ip]), (prv[inx], bn), (ip, inx)]
        for i in range(k):
            if new[i]:
                hs[i] = add_edge(vs[i], vs[(i + 1) % k])
        for i in range(k):
            ii = (i + 1) % k
            x = vs[ii]
            ip, inx = hs[i], hs[ii]
            code = (1 if new[i] else 0) | (2 if new[ii] else 0)
            if code:
                op, on = inx ^ 1, ip ^ 1
                if code == 1:
                    cache.append((prv[inx], on))
                    vh[x] = prv[inx]
                elif code == 2:
                    cache.append((op, nxt[ip]))
                    vh[x] = op
                else:
                    hv = vh.get(x, -1)
                    if hv >= 0 and fac[hv] >= 0:
                        hv = next((h for h in around(x) if fac[h] < 0), -1)
                    if hv < 0:
                        vh[x] = op
                        cache.append((op, on))
                    else:
                        cache += [(hv, on), (op, nxt[hv])]
                cache.append((ip, inx))
            fac[hs[i]] = fi
        for a, b in cache:
            nxt[a] = b
            prv[b] = a
        for x in vs:  # CGAL internal::adjust_incoming_halfedge
            h = vh.get(x, -1)
            if h >= 0:
                if tgt[h] != x:
                    vh[x] = h = h ^ 1
                for g in around(x):
                    if fac[g] < 0:
                        vh[x] = g
                        break
        return True

    for fi in replay.tolist():
        vs = f[fi].tolist()
        if add_face(vs, fi):
            continue
        k, copied = len(vs), False
        for i in range(k):
            x = vs[i]
            h = find(x, vs[(i + 1) % k])
            if (vh.get(x, -1) >= 0 and not is_border_v(x)) or (h >= 0 and fac[h] >= 0):
                copies.append(x)
                vs[i] = n0 + len(copies) - 1
                copied = True
        if not copied:
            for i in range(k):
                copies.append(vs[i])
                vs[i] = n0 + len(copies) - 1
        if add_face(vs, fi):
            out[fi] = vs
        else:
            keep[fi] = False  # MEPP2: "failed to create one face"; its copies stay, isolated
    return copies
