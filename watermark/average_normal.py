"""The seed paper's method: "A New Watermarking Method of 3D Mesh Model" (registered ``average_normal``).

Sections and equations are the paper's (``../shared/seed/paper.txt``); every reading of an unclear
step is the one ``../shared/docs/method-notes.md`` adopts, and is a parameter:

- Sec. 2.1, Eq. 1-2: reference frame of a feature region (``watermark.frame``). The region is the
  connected patch grown (breadth first) around the vertex of largest feature score until it holds
  ``region_share`` of the vertices; or given by the user (``region_ids``). It is never watermarked.
- Sec. 2.2, Eq. 3-5: S_i = mean area of the 2-ring faces (``watermark.topology``); vertices are
  taken greedily by ascending S_i, skipping any vertex within ``exclusion_rings`` rings of one
  already taken, and the region.
- Sec. 2.3: amplitude a_i = alpha * sin(beta_i), beta_i the angle between the mean 1-ring and
  2-ring face normals. The paper has no alpha (alpha = 1 there); alpha is the strength knob.
- Sec. 2.4, Eq. 6: in the frame, all three coordinates of v_i are multiplied by (1 + w_i a_i),
  w_i = +-1 from the stego-key: a radial move about the frame origin. Zero-bit (the paper), or a
  multi-bit payload: w_i = p_i (2 b_g(i) - 1), p keyed +-1, g a keyed balanced vertex-to-bit map.
- Sec. 2.5, Eq. 7-9: Eq. 7 is read as the radial component eps_i = <X'_i - X_i, X_i> / |X_i| (frame
  units), b''_i = sign(eps_i) (Eq. 8; 0 is an erasure), rho = normalised correlation of w and b''
  (Eq. 9), detected when rho > threshold. Multi-bit: bit j = sign(sum of p_i b''_i over its vertices).

Levers beyond the paper (each a parameter; the defaults are the faithful method above):

- ``shape: bump``: the radial factor 1 + w_i a_i of a selected vertex is applied to its
  ``bump_rings``-ring with weights omega_ij = (1 - (d_ij / r_i)^2)^2, d_ij the distance to v_i and
  r_i = (bump_rings + 1) times the mean edge length at v_i (region vertices get 0): every vertex
  j moves radially by the factor 1 + sum_i omega_ij w_i a_i. Detection by the same weights: the
  bump amplitudes are the least-squares fit of that model to the measured radial moves (bumps
  may overlap; ``_bump_amplitudes``). A smooth bump is a low-frequency move that smoothing passes
  and MSDM2 (a curvature statistic) barely sees.
- ``spread``: the selected vertices are dealt (keyed, balanced) into n_selected // spread
  symbols; a symbol's w is shared by its vertices and its b'' is the sign of the sum of
  eps_i * alpha sin(beta_i) |X_i| over them (a matched filter). rho and its p-value run over
  symbols. spread = 1 is the paper (one symbol per vertex, b'' = sign(eps_i)).
- ``frame_fit``: how the tested frame is found. ``region`` rebuilds Sec. 2.1's frame on the tested
  region (the paper); ``procrustes`` fits the least-squares similarity that takes the tested
  region's vertices onto the original's and carries the original frame over;
  ``procrustes_all`` does the same over every vertex the embedding did not move.
- ``resample: ray`` (``watermark.align.ray_points``): the watermarked vertices are looked up
  where the line from the original's frame origin through them meets the tested surface; the
  reference vertices (region, unmoved vertices) by their closest point. ``auto_ray``: index when
  the connectivity is the original's, else ray.
- ``align: icp_refine`` (the default): after ICP, point-to-plane steps on the vertices the
  embedding did not move (``watermark.align.refine_alignment``): exact on a renumbered copy, where
  ICP's matrix stops ~1e-5 off, and on a subdivided one, where the new vertices bias ICP's
  point-to-point matches (midpoint subdivision moves no surface point, yet after plain ``icp``
  the bunny read BER 0.125; after ``icp_refine`` 0). The method notes' "ICP refinement against
  the original" does not say which ICP; ``align: icp`` is the point-to-point one alone.

Deviations on by default (issue 16; ``docs/method.md``, "Frame conditioning"):

- ``conditioning: guard``: the Sec. 2.1 frame of the region is measured at the ``storage``
  precision (``watermark.frame.frame_condition``); an ill-conditioned region (a symmetric patch:
  the sign of u, the halves of the unit length or u itself decided by rounding) is replaced by the
  patch around the next feature seed, or the embedding is refused (``EmbeddingError``); vertices
  whose amplitude alpha sin(beta_i) is below the precision are not selected; a planar mesh is
  refused. On a mesh where the first region is accepted and no amplitude is that small (every
  model we run) the embedding is bit for bit the paper's; ``conditioning: paper`` always is.
- ``resample: auto`` (and ``auto_ray``) on a renumbered copy: the exact permutation
  (``watermark.align.vertex_permutation``) of the tested vertices onto the watermarked positions,
  rebuilt from the original and the record, before any alignment (``_permuted``).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from . import align
from .base import (ExtractionResult, Method, check_payload, correlation, correlation_p_value, key_rng,
                   payload_from_key, register_method)
from .errors import EmbeddingError, MeshmarkError, ParameterError
from .frame import Frame, compute_frame, frame_condition, frame_of, region_faces
from .mesh import Mesh
from .params import Param
from .topology import cached, local_area, normal_deviation, ring_matrix, ring_mean

RECORD_VERSION = 1
REFINE_STEPS = 3  # point-to-plane steps of align=icp_refine (two reach machine precision on a renumbered copy)

# conditioning: guard (issue 16; ``docs/method.md``, "Frame conditioning")
#: half the spacing of the stored coordinates, relative to the largest |coordinate|
STORAGE_ROUNDING = {"float32": 2.0 ** -24, "float64": 2.0 ** -53}
REGION_TRIES = 64  # distinct candidate regions tried before refusing
SIGN_GUARD = 4.0  # third-moment sign margin (a first-order worst case) a region needs
THETA_MAX = 1e-2  # rad: bound on the axes' rotation at the storage precision
SENSITIVITY_MAX = 1e-4  # measured relative change of the frame at the storage precision
AMPLITUDE_GUARD = 4.0  # a vertex's relative move alpha*sin(beta) must exceed this x its radial read error
PLANAR_SIN_BETA = 1e-12  # sin(beta) at or below this everywhere: a planar mesh


def select_region(mesh: Mesh, share: float, score: np.ndarray, accept=None,
                  tries: int = 1) -> tuple[np.ndarray, str | None]:
    """Sec. 2.1 feature region: BFS patch around argmax(score) holding ``share`` of the vertices.

    The score is averaged over the 2-ring first (a coarse-scale feature, so that one noisy spike
    does not decide). Returns (sorted vertex ids, None).

    ``accept(region) -> str | None`` (``conditioning: guard``, our addition): a region it refuses
    (it returns why) is replaced by the patch around the next seed in descending coarse score, up
    to ``tries`` distinct patches; when all are refused, returns (the first region, the reason
    for it). The first seed is always argmax, so a region accepted at once is the paper's.
    """
    coarse = ring_mean(mesh, 2, score)
    k = max(int(round(share * mesh.n_vertices)), 8)
    seeds = np.argsort(-coarse, kind="stable")[: max(tries, 1) * 4]
    first, first_why, seen = None, None, set()
    for seed in seeds:
        order = breadth_first_order(mesh.vertex_adjacency, int(seed), directed=False,
                                    return_predecessors=False)
        if len(order) < k:
            if first is None and accept is None:
                raise MeshmarkError(
                    f"region_share {share:g} needs {k} connected vertices but the component around the "
                    f"feature seed holds only {len(order)}"
                )
            continue
        region = np.sort(order[:k])
        sig = region.tobytes()
        if sig in seen:
            continue
        seen.add(sig)
        why = accept(region) if accept is not None else None
        if first is None:
            first, first_why = region, why
        if why is None:
            return region, None
        if len(seen) >= tries:
            break
    if first is None:
        raise MeshmarkError(f"region_share {share:g} needs {k} connected vertices but no component "
                            f"around a feature seed holds that many")
    return first, first_why


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def greedy_select(order: np.ndarray, blocked: np.ndarray, rings, count: int) -> np.ndarray:
    """Sec. 2.2: walk ``order`` (ascending S_i), take a vertex unless blocked, block its rings.

    The one Python loop of the method: a greedy pass is sequential by definition. Cost O(n) cheap
    iterations plus one slice assignment per selected vertex.
    """
    blocked = blocked.copy()
    indptr, indices = rings.indptr, rings.indices
    chosen = []
    for i in order:
        if blocked[i]:
            continue
        chosen.append(i)
        blocked[indices[indptr[i]:indptr[i + 1]]] = True
        if len(chosen) == count:
            break
    return np.asarray(chosen, dtype=np.int64)


def bump_weights(mesh: Mesh, selected: np.ndarray, region: np.ndarray, rings: int) -> sp.csr_matrix:
    """(len(selected), n) CSR of the bump weights omega_ij = (1 - (d_ij / r_i)^2)^2 (``shape: bump``).

    j runs over the ``rings``-ring of selected vertex i; d_ij = |v_j - v_i|; r_i = (rings + 1) x
    the mean length of the edges at v_i; region vertices get no weight (never watermarked).
    """
    v = mesh.vertices
    n = mesh.n_vertices
    reach = ring_matrix(mesh, rings)[selected].tocoo()
    adj = mesh.vertex_adjacency[selected].tocoo()
    edge_len = np.linalg.norm(v[adj.col] - v[selected[adj.row]], axis=1)
    deg = np.bincount(adj.row, minlength=len(selected))
    mean_edge = np.bincount(adj.row, weights=edge_len, minlength=len(selected)) / np.maximum(deg, 1)
    radius = (rings + 1) * mean_edge
    d = np.linalg.norm(v[reach.col] - v[selected[reach.row]], axis=1)
    r = radius[reach.row]
    w = np.clip(1.0 - (d / np.where(r > 0, r, 1.0)) ** 2, 0.0, None) ** 2
    w[r <= 0] = 0.0
    in_region = np.zeros(n, dtype=bool)
    in_region[region] = True
    w[in_region[reach.col]] = 0.0
    out = sp.csr_matrix((w, (reach.row, reach.col)), shape=(len(selected), n))
    out.eliminate_zeros()
    out.sort_indices()
    return out


def similarity_frame(frame: Frame, matrix: np.ndarray) -> Frame:
    """The frame F' with F'(p) = F(matrix p) for a 4x4 similarity ``matrix`` = [s R | t]."""
    sr, t = matrix[:3, :3], matrix[:3, 3]
    s = float(np.cbrt(np.linalg.det(sr)))
    rot = sr / s
    return Frame(rot.T @ (frame.origin - t) / s, frame.axes @ rot, frame.unit / s)


@register_method
class AverageNormal(Method):
    name = "average_normal"
    summary = "seed paper: average-normal frame, smallest 2-ring area vertices, radial move (non-blind)"
    blind = False
    params = (
        Param("alpha", "float", 0.05, "strength: amplitude a_i = alpha*sin(beta_i) (Sec. 2.3)", "",
              low=0, high=1, low_open=True),
        Param("capacity", "float", 0.05, "watermarked vertices: share of all vertices if <= 1, else a count",
              "share|count", low=0, low_open=True),
        Param("exclusion_rings", "int", 2, "a selected vertex excludes this many rings around it (Sec. 2.2)",
              "rings", low=0, high=4),
        Param("region_share", "float", 0.02, "feature region size as a share of the vertices (Sec. 2.1)",
              "share", low=0, high=0.5, low_open=True),
        Param("region_score", "str", "sin_beta", "feature score whose maximum seeds the region", "",
              choices=("sin_beta", "area")),
        Param("region_ids", "list", None, "explicit region vertex ids (overrides region_share)", "ids",
              nullable=True),
        Param("n_bits", "int", 0, "payload bits; 0 = zero-bit watermark as in the paper", "bits",
              low=0, high=4096),
        Param("threshold", "float", 0.5, "detection threshold on rho (Sec. 2.5)", "", low=-1, high=1),
        Param("resample", "str", "auto",
              "correspondence of tested to original vertices: auto = index if the connectivity is the "
              "original's, nearest if only the vertex count is, else closest; auto_ray = index, else ray",
              "", choices=("auto", "index", "nearest", "closest", "ray", "auto_ray")),
        Param("align", "str", "icp_refine",
              "alignment before resampling (ignored for index); icp = moments, then point-to-point ICP; "
              "icp_refine = icp, then 3 point-to-plane steps on the vertices the embedding did not move", "",
              choices=("none", "moments", "icp", "icp_refine")),
        Param("shape", "str", "vertex",
              "vertex: move each selected vertex alone (Eq. 6); bump: apply its radial factor to its "
              "bump_rings-ring with weights falling from the centre, detect by the same weights", "",
              choices=("vertex", "bump")),
        Param("bump_rings", "int", 2, "rings of a bump (shape=bump)", "rings", low=1, high=4),
        Param("spread", "int", 1, "selected vertices per +-1 symbol (1: one per vertex, the paper)",
              "vertices", low=1, high=100000),
        Param("frame_fit", "str", "region",
              "tested frame: region = rebuild Sec. 2.1's frame on the tested region (the paper); "
              "procrustes = least-squares similarity of the tested region onto the original's; "
              "procrustes_all = the same over every vertex the embedding did not move", "",
              choices=("region", "procrustes", "procrustes_all")),
        Param("conditioning", "str", "guard",
              "guard = refuse a frame (Sec. 2.1) or an amplitude that rounding to `storage` could upset: "
              "the region moves to the next feature seed until its frame is stable, vertices whose move "
              "is below the precision are not selected, planar meshes are refused; paper = as written", "",
              choices=("guard", "paper")),
        Param("storage", "str", "float32",
              "coordinate precision the guard protects against (float32: STL, a PLY with float properties)", "",
              choices=("float32", "float64")),
    )

    # -- Sec. 2.1-2.3: everything that depends on the original mesh only -----------------------
    def analyse(self, mesh: Mesh, p: dict) -> dict:
        sin_beta = normal_deviation(mesh)
        area = local_area(mesh)
        guard = p["conditioning"] == "guard"
        delta = STORAGE_ROUNDING[p["storage"]] * float(np.abs(mesh.vertices).max())
        if guard and not (sin_beta > PLANAR_SIN_BETA).any():
            raise EmbeddingError(
                f"method {self.name}: the mesh is planar (sin(beta) = 0 at every vertex, Sec. 2.3): "
                f"no vertex can carry an amplitude; use a curved mesh")
        conditions = {}

        def accept(region):
            try:
                c = frame_condition(mesh.vertices, mesh.faces, region, delta)
            except MeshmarkError as exc:
                return str(exc)
            conditions[region.tobytes()] = c
            if c.sign_margin < SIGN_GUARD or c.theta > THETA_MAX or c.sensitivity > SENSITIVITY_MAX:
                return f"its frame is ill-conditioned at {p['storage']} precision: {c.describe()}"
            return None

        if p["region_ids"] is not None:
            region = np.unique(np.asarray(p["region_ids"], dtype=np.int64))
            if region.size < 3 or region.min() < 0 or region.max() >= mesh.n_vertices:
                raise ParameterError(f"method {self.name}: region_ids must be >= 3 ids in [0, {mesh.n_vertices})")
            why = accept(region) if guard else None
            what = "the region_ids region is refused"
        else:
            score = sin_beta if p["region_score"] == "sin_beta" else -area
            region, why = select_region(mesh, p["region_share"], score, accept if guard else None,
                                        REGION_TRIES if guard else 1)
            what = f"none of up to {REGION_TRIES} candidate regions is accepted; the first"
        if why is not None:
            raise EmbeddingError(
                f"method {self.name}: {what}: {why}; "
                f"try another region_share or region_ids, storage=float64, or conditioning=paper")
        count = self._count(mesh, p["capacity"])
        blocked = np.zeros(mesh.n_vertices, dtype=bool)
        n_weak = 0
        if guard:  # amplitude floor: the relative move must dominate the radial read error
            c = conditions[region.tobytes()]
            frame = frame_of(mesh.vertices, mesh.faces, region)
            dist = np.linalg.norm(mesh.vertices - frame.origin, axis=1)
            safe = np.where(dist > 0, dist, np.inf)
            # relative radial read error of a vertex at distance |p - c|: the unit's change, the
            # origin's (over the distance in frame units) and the vertex's own rounding
            read_error = c.unit_sensitivity + (c.origin_sensitivity * frame.unit + 2.0 * delta) / safe
            weak = ~(p["alpha"] * sin_beta > AMPLITUDE_GUARD * read_error) | (dist == 0)
            weak[region] = False
            n_weak = int(weak.sum())
            blocked |= weak
        blocked[region] = True
        order = np.argsort(area, kind="stable")
        rings = ring_matrix(mesh, p["exclusion_rings"])
        selected = greedy_select(order, blocked, rings, count)
        if len(selected) < count:
            weak_note = (f" ({n_weak} {'vertex is' if n_weak == 1 else 'vertices are'} left out because alpha*sin(beta) is below "
                         f"{AMPLITUDE_GUARD:g}x their read error at {p['storage']} precision: raise alpha, "
                         f"or storage=float64)") if n_weak else ""
            raise ParameterError(
                f"method {self.name}: capacity {p['capacity']:g} asks for {count} vertices but with "
                f"exclusion_rings={p['exclusion_rings']} at most {len(selected)} "
                f"({len(selected) / mesh.n_vertices:.4f} of the vertices) can be taken{weak_note}; lower the "
                f"capacity or exclusion_rings"
            )
        out = {"region": region, "selected": selected, "sin_beta": sin_beta[selected]}
        if p["shape"] == "bump":
            out["bump"] = bump_weights(mesh, selected, region, p["bump_rings"])
        return out

    def _count(self, mesh: Mesh, capacity: float) -> int:
        if capacity <= 1:
            return max(1, int(round(capacity * mesh.n_vertices)))
        if capacity != int(capacity):
            raise ParameterError(f"method {self.name}: capacity > 1 is a vertex count and must be whole")
        return int(capacity)

    def signs(self, key: int, n_selected: int, n_bits: int, payload: np.ndarray | None):
        """Keyed +-1 chip p (purpose 1), symbol-to-bit map g (purpose 2), and w of Sec. 2.4.

        ``n_selected`` is the number of symbols (the selected vertices when spread = 1).
        """
        chips = key_rng(key, 1).integers(0, 2, size=n_selected) * 2 - 1
        if not n_bits:
            return chips, None, chips
        groups = key_rng(key, 2).permutation(np.arange(n_selected) % n_bits)
        return chips, groups, chips * (2 * payload[groups].astype(np.int64) - 1)

    @staticmethod
    def symbols(key: int, n_selected: int, spread: int):
        """(number of symbols, vertex-to-symbol map or None): keyed, balanced (purpose 3)."""
        if spread == 1:
            return n_selected, None
        m = max(1, n_selected // spread)
        return m, key_rng(key, 3).permutation(np.arange(n_selected) % m)

    @staticmethod
    def _bump_amplitudes(bump: sp.csr_matrix, marked: np.ndarray, eps: np.ndarray, norm: np.ndarray,
                         centre_norm: np.ndarray, n: int) -> np.ndarray:
        """Detection by the bump weights: least-squares bump amplitudes from the radial moves.

        The embedding moves vertex j radially by eps_j = |X_j| sum_i omega_ij c_i (c_i = w_i a_i):
        eps = A^T c with A_ij = omega_ij |X_j|. Neighbouring bumps may overlap, so the matched
        filter A eps is decorrelated, c = (A A^T)^-1 A eps: exact (sign(c) = w) when nothing
        else moved the surface. Returned as the radial move at each bump's centre, c_i |X_i|
        (``centre_norm`` = |X_i| of the selected vertices).
        """
        from scipy.sparse.linalg import spsolve

        scale = np.zeros(n)
        scale[marked] = norm
        a = sp.csr_matrix(bump.multiply(scale[None, :]))
        full = np.zeros(n)
        full[marked] = eps
        gram = (a @ a.T).tocsc()
        return np.atleast_1d(spsolve(gram, a @ full)) * centre_norm

    # -- Sec. 2.4 ---------------------------------------------------------------------------------
    def embed(self, mesh: Mesh, key: int, payload=None, **params):
        p = self.validate(params)
        if p["n_bits"] and p["capacity"] <= 1 and round(p["capacity"] * mesh.n_vertices) < p["n_bits"]:
            raise ParameterError(f"method {self.name}: capacity holds fewer vertices than n_bits={p['n_bits']}")
        bits = None
        if p["n_bits"]:
            bits = payload_from_key(key, p["n_bits"]) if payload is None else check_payload(payload, p["n_bits"])
        a = self.analyse(mesh, p)
        sel = a["selected"]
        frame = frame_of(mesh.vertices, mesh.faces, a["region"])
        m, sym = self.symbols(key, len(sel), p["spread"])
        if p["n_bits"] and m < p["n_bits"]:
            raise ParameterError(f"method {self.name}: {m} symbols (spread {p['spread']}) hold fewer than "
                                 f"n_bits={p['n_bits']}")
        _, _, w = self.signs(key, m, p["n_bits"], bits)
        if sym is not None:
            w = w[sym]
        v = self._displace(mesh, frame, sel, a["sin_beta"], a.get("bump"), w, p)
        record = {
            "method": self.name,
            "version": RECORD_VERSION,
            "params": p,
            "key": int(key),
            "payload": None if bits is None else bits.tolist(),
            "original": {"n_vertices": mesh.n_vertices, "n_faces": mesh.n_faces, "sha256": mesh.sha256},
            "region": a["region"].tolist(),
            "selected": sel.tolist(),
        }
        return Mesh(v, mesh.faces, mesh.name), record

    @staticmethod
    def _displace(mesh: Mesh, frame: Frame, sel: np.ndarray, sin_beta: np.ndarray, bump, w: np.ndarray,
                  p: dict) -> np.ndarray:
        """Eq. 6: the watermarked vertex array (``w``: the +-1 sign of every selected vertex)."""
        v = mesh.vertices.copy()
        if p["shape"] == "vertex":
            coords = frame.to_frame(mesh.vertices[sel])
            moved = coords * (1.0 + w * p["alpha"] * sin_beta)[:, None]
            v[sel] = frame.to_world(moved)
        else:  # bump: vertex j scaled radially by 1 + sum_i omega_ij w_i a_i
            support = np.unique(bump.indices)
            factor = bump.T @ (w * p["alpha"] * sin_beta)
            coords = frame.to_frame(mesh.vertices[support])
            v[support] = frame.to_world(coords * (1.0 + factor[support])[:, None])
        return v

    def _permuted(self, tested: Mesh, original: Mesh, record: dict, p: dict, frame: Frame, sel: np.ndarray,
                  bump) -> np.ndarray | None:
        """``resample: auto``/``auto_ray`` on a renumbered copy (issue 16): the tested vertices in
        the original's order when the tested vertex set is, up to order, exactly the watermarked
        one (rebuilt from the original and the record by Eq. 6, bit for bit the embedding's; also
        rounded to float32 when every tested coordinate is a float32, as an STL or a PLY with float
        properties holds them) or the original's (a renumbered unwatermarked mesh). None otherwise."""
        key = int(record["key"])
        m, sym = self.symbols(key, len(sel), p["spread"])
        bits = np.asarray(record["payload"]) if record["payload"] is not None else None
        _, _, w = self.signs(key, m, p["n_bits"], bits)
        if sym is not None:
            w = w[sym]
        sin_beta = cached(original, "average_normal.sin_beta", lambda: normal_deviation(original), _read_only)
        marked = self._displace(original, frame, sel, sin_beta[sel], bump, w, p)
        candidates = [marked]
        t = tested.vertices
        if np.array_equal(t, t.astype(np.float32).astype(np.float64)):
            candidates.append(marked.astype(np.float32).astype(np.float64))
        candidates.append(original.vertices)
        for ref in candidates:
            idx = align.vertex_permutation(t, ref)
            if idx is not None:
                return t[idx]
        return None

    # -- Sec. 2.5 ---------------------------------------------------------------------------------
    def extract(self, tested: Mesh, record: dict, original: Mesh | None = None) -> ExtractionResult:
        if original is None:
            raise ParameterError(f"method {self.name} is non-blind: extraction needs the original mesh")
        if record.get("original", {}).get("sha256") != original.sha256:
            raise ParameterError(f"method {self.name}: the original mesh is not the one this record was made on")
        p = self.validate(record["params"])
        region = np.asarray(record["region"], dtype=np.int64)
        sel = np.asarray(record["selected"], dtype=np.int64)
        key = int(record["key"])
        bump = bump_weights(original, sel, region, p["bump_rings"]) if p["shape"] == "bump" else None
        marked = sel if bump is None else np.unique(bump.indices)  # the vertices the embedding moved
        keep = np.ones(original.n_vertices, dtype=bool)
        keep[marked] = False
        unmoved = np.flatnonzero(keep)  # sorted, as np.setdiff1d would give, in O(n)
        reference = unmoved if p["frame_fit"] == "procrustes_all" else region
        rfaces = region_faces(original.faces, region, original.n_vertices)  # once, for both frames
        f_orig = compute_frame(original.vertices[region], original.vertices[rfaces])
        how = p["resample"]
        same = tested.n_vertices == original.n_vertices and (
            tested.faces is original.faces or np.array_equal(tested.faces, original.faces))
        if how == "auto":  # same connectivity: same ids; same count (reordered): nearest; else closest
            how = "index" if same else ("nearest" if tested.n_vertices == original.n_vertices else "closest")
        elif how == "auto_ray":
            how = "index" if same else "ray"
        tested_pos = None
        if p["resample"] in ("auto", "auto_ray") and not same and tested.n_vertices == original.n_vertices:
            tested_pos = self._permuted(tested, original, record, p, f_orig, sel, bump)
            if tested_pos is not None:
                how = "permutation"
        extra = {"resample": how}
        if how == "permutation":  # tested_pos holds the exact correspondence already
            pass
        elif how == "index":
            if tested.n_vertices != original.n_vertices:
                raise MeshmarkError(
                    f"resample=index needs the original's {original.n_vertices} vertices, tested has {tested.n_vertices}"
                )
            tested_pos = tested.vertices
        else:
            coarse = "icp" if p["align"] == "icp_refine" else p["align"]
            matrix = align.align_to_original(tested, original, coarse, seed=key % 2**32)
            if p["align"] == "icp_refine":
                matrix = align.refine_alignment(tested, matrix, original.vertices[unmoved], REFINE_STEPS)
            tested_pos = np.zeros_like(original.vertices)
            if how == "ray":  # reference vertices by closest point, watermarked ones along their rays
                tested_pos[reference] = align.resample(tested, matrix, original.vertices[reference], "closest")
                tested_pos[marked] = align.resample(tested, matrix, original.vertices[marked], "ray",
                                                    origin=f_orig.origin, stats=extra)
            else:
                ids = np.union1d(reference, marked)
                tested_pos[ids] = align.resample(tested, matrix, original.vertices[ids], how)
        if p["frame_fit"] == "region":
            f_test = compute_frame(tested_pos[region], tested_pos[rfaces])
        else:
            fit = align.similarity_fit(tested_pos[reference], original.vertices[reference])
            f_test = similarity_frame(f_orig, fit)
        x = f_orig.to_frame(original.vertices[marked])
        x_t = f_test.to_frame(tested_pos[marked])
        norm = np.linalg.norm(x, axis=1)
        eps = np.einsum("ij,ij->i", x_t - x, x) / np.where(norm > 0, norm, 1.0)  # Eq. 7, radial reading
        sel_norm = norm if bump is None else np.linalg.norm(f_orig.to_frame(original.vertices[sel]), axis=1)
        if bump is not None:
            eps = self._bump_amplitudes(bump, marked, eps, norm, sel_norm, original.n_vertices)
        m, sym = self.symbols(key, len(sel), p["spread"])
        if sym is None:
            detected_signs = np.sign(eps)  # Eq. 8
        else:  # spreading: matched filter over each symbol's vertices, weighted by the expected move
            amp = p["alpha"] * normal_deviation(original)[sel] * sel_norm
            detected_signs = np.sign(np.bincount(sym, weights=eps * amp, minlength=m))
        bits = np.asarray(record["payload"]) if record["payload"] is not None else None
        chips, groups, w = self.signs(key, m, p["n_bits"], bits)
        rho = correlation(w, detected_signs)  # Eq. 9
        ber, out_bits = None, None
        if p["n_bits"]:
            votes = np.bincount(groups, weights=chips * detected_signs, minlength=p["n_bits"])
            out_bits = (votes > 0).astype(int)
            ber = float(np.mean((votes == 0) | (out_bits != bits)))
        extra["erasures"] = int(np.sum(detected_signs == 0))
        return ExtractionResult(
            rho=rho, ber=ber, detected=bool(rho > p["threshold"]), n_watermarked=m,
            p_value=correlation_p_value(rho, m),
            bits=None if out_bits is None else out_bits.tolist(),
            extra=extra,
        )
