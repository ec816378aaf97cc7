"""Ohbuchi, Mukaiyama, Takahashi 2002: mesh-spectral watermarking (non-blind), ``ohbuchi2002_spectral``.

References: R. Ohbuchi, S. Takahashi, T. Miyazawa, A. Mukaiyama, "Watermarking 3D Polygonal Meshes
in the Mesh Spectral Domain", Graphics Interface 2001; R. Ohbuchi, A. Mukaiyama, S. Takahashi, "A
Frequency-Domain Approach to Watermarking 3D Shapes", Computer Graphics Forum 21(3), 2002. Only
the abstracts and talk slides could be read (``../shared/docs/ohbuchi2002.md``); every step below
that they do not pin down is one of that outline's "readings" (R1-R5) and a parameter
(``docs/ohbuchi2002-method.md``).

Verified: the watermark modifies the spectral coefficients of the vertex coordinates on the
eigenvectors of the Kirchhoff matrix K = D - A, per coordinate; large meshes are cut into
patches; detection needs the original, to which the tested mesh is registered and resampled.

As implemented:

1. Patches (R1, ``patch_size``): ``n_patches = max(1, round(n / patch_size))`` seeds by
   farthest-point sampling (Euclidean, from the vertex farthest from the centroid), then every
   vertex joins the seed nearest along the edge graph (multi-source Dijkstra with edge lengths,
   ``scipy.sparse.csgraph.dijkstra(min_only=True)``): a graph Voronoi partition, whose cells are
   connected. The paper used METIS; the outline accepts any connected partition.
2. Basis (R2): per patch, K_p = D_p - A_p of the patch's induced subgraph; its
   ``min(n_coeffs, size_p - 1) + 1`` smallest eigenpairs (``n_coeffs`` the smallest band that
   holds the slots of step 3: a patch smaller than the band, e.g. a separate small component,
   carries fewer) (``eigsh`` in shift-invert mode about sigma = -1e-3, seeded start vector;
   ``scipy.linalg.eigh`` on the dense matrix for small patches or many coefficients,
   ``eigensolver``), ascending. Each eigenvector's sign is fixed (its largest-magnitude entry
   positive) so that embedding and extraction, each computing the basis anew from the original,
   use the same vectors.
3. Embedding (R3): the payload bits a_j in {-1, +1}; chip rate c (``chip_rate``). The coefficient
   slots are (rank k >= 1, patch p), rank 0 (the patch mean) skipped, taken in order of rank, then
   patch (the lowest frequencies of every patch first), n_bits * c of them. Slot i carries bit
   floor(i / c) (``bit_map: contiguous``, the outline) or a keyed balanced assignment
   (``bit_map: keyed``); keyed +-1 chips p_i. r'_{i,k} = r_{i,k} + alpha_abs a_j p_i for k = x, y,
   z, i.e. X' = X + E (alpha_abs a p) per coordinate. alpha_abs = ``alpha`` x the bounding-box
   diagonal of the mesh (``alpha_unit: mesh``) or of the slot's patch (``patch``).
4. Extraction (R4): the tested mesh is put on the original's vertices (``resample``):
   ``index`` when it has the original's faces (vertex i is vertex i), aligned to the original by
   the least-squares similarity of corresponding vertices (``watermark.align.similarity_fit``);
   else, when a vertex-set matcher is available (``_match_vertices``, the single plug-in point of
   ``watermark.align.vertex_permutation``), an exact renumbering onto the expected watermarked
   positions (rebuilt from the original, key and payload of the record) or onto the original;
   else moment alignment and ICP with scaling, point-to-plane refinement
   (``watermark.align.align_to_original``, ``refine_alignment``), then the nearest tested vertex
   (same vertex count) or the closest surface point (``watermark.align.resample``). Then
   q_j = sum over the chips of bit j of sum_k (r''_{i,k} - r_{i,k}) p_i with r'' = E^T X'' on the
   *original* basis; bit = [q_j > 0]; q_j = 0 is an erasure (counted as an error).
   ``rho`` = normalised correlation of the embedded and extracted +-1 bit sequences (1 - 2 BER
   without erasures), ``p_value`` = its normal tail over n_bits symbols
   (``watermark.base.correlation_p_value``), detected when rho > ``threshold``.

Deviations: the outline's R5 notes that the two public re-implementations do not de-spread over
chips correctly; this one sums the chips of each bit (the matched filter of R4). Resampling along
the original vertex normals (the outline's alternative in R4) is not implemented: the closest
point is used. The basis is recomputed at extraction (not stored: a record of the eigenvectors
would be O(n * n_coeffs)); it is cached on the original ``Mesh`` (``watermark.topology.cached``).
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from . import align
from .base import (ExtractionResult, Method, check_payload, correlation, correlation_p_value, key_rng,
                   payload_from_key, register_method)
from .errors import MeshmarkError, ParameterError
from .mesh import Mesh
from .params import Param
from .topology import cached

RECORD_VERSION = 1
CHIP_TAG = 2002      # key stream of the +-1 chips
BITMAP_TAG = 2003    # key stream of the keyed slot-to-bit map
SHIFT = -1e-3        # eigsh shift-invert point: K - SHIFT I is positive definite (K is PSD)
DENSE_BELOW = 200    # patches smaller than this are solved densely (eigensolver: auto)
DENSE_SHARE = 6      # ... and patches needing more than 1/6 of their spectrum (eigsh is slower there)
REFINE_STEPS = 3     # point-to-plane steps after ICP (as average_normal's icp_refine)


def partition(mesh: Mesh, patch_size: int) -> np.ndarray:
    """(n,) patch label of every vertex (step 1): farthest-point seeds, graph Voronoi cells."""
    v = mesh.vertices
    n = mesh.n_vertices
    k = max(1, min(n, int(round(n / patch_size))))
    if k == 1:
        return np.zeros(n, dtype=np.int64)
    seeds = np.empty(k, dtype=np.int64)
    seeds[0] = int(np.argmax(np.einsum("ij,ij->i", v - v.mean(axis=0), v - v.mean(axis=0))))
    d = np.linalg.norm(v - v[seeds[0]], axis=1)
    for i in range(1, k):  # k iterations of O(n) numpy: k is n / patch_size
        seeds[i] = int(np.argmax(d))
        np.minimum(d, np.linalg.norm(v - v[seeds[i]], axis=1), out=d)
    e = mesh.edges_unique
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    w = np.maximum(w, 1e-300)  # a zero-length edge would vanish from the sparse graph
    g = sp.csr_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n))
    dist, _, sources = dijkstra(g, directed=False, indices=seeds, min_only=True, return_predecessors=True)
    label = np.full(n, -1, dtype=np.int64)
    reached = sources >= 0
    lookup = np.full(n, -1, dtype=np.int64)
    lookup[seeds] = np.arange(k)
    label[reached] = lookup[sources[reached]]
    if (~reached).any():  # other connected components: one extra patch each
        from scipy.sparse.csgraph import connected_components

        _, comp = connected_components(mesh.vertex_adjacency, directed=False)
        _, new = np.unique(comp[~reached], return_inverse=True)
        label[~reached] = k + new
    return label


def _patch_basis(adj: sp.csr_matrix, n_vectors: int, solver: str, patch: int) -> np.ndarray:
    """(n_p, n_vectors) lowest eigenvectors of the patch's Kirchhoff matrix, ascending, signs fixed."""
    n_p = adj.shape[0]
    deg = np.asarray(adj.sum(axis=1)).ravel()
    kirchhoff = (sp.diags(deg) - adj).tocsc()
    use_dense = solver == "dense" or (solver == "auto" and (n_p < DENSE_BELOW or DENSE_SHARE * n_vectors >= n_p))
    if use_dense or n_vectors >= n_p - 1:
        from scipy.linalg import eigh

        _, vecs = eigh(kirchhoff.toarray(), subset_by_index=[0, n_vectors - 1])
    else:
        from scipy.sparse.linalg import eigsh

        v0 = np.random.default_rng(np.random.SeedSequence([CHIP_TAG, patch])).uniform(0.5, 1.5, n_p)
        vals, vecs = eigsh(kirchhoff, k=n_vectors, sigma=SHIFT, which="LM", v0=v0)
        vecs = vecs[:, np.argsort(vals, kind="stable")]
    peak = np.argmax(np.abs(vecs), axis=0)
    vecs = vecs * np.sign(vecs[peak, np.arange(vecs.shape[1])])[None, :]
    return vecs


class Basis:
    """The patches and their spectral bases (steps 1-2): what depends on the original mesh only.

    Patch p keeps its ``min(n_coeffs, size_p - 1) + 1`` lowest eigenvectors (a patch smaller than
    the band, e.g. a small separate component, carries fewer coefficients)."""

    def __init__(self, mesh: Mesh, label: np.ndarray, n_coeffs: int, solver: str):
        order = np.argsort(label, kind="stable")
        counts = np.bincount(label)
        starts = np.r_[0, np.cumsum(counts)]
        adj = mesh.vertex_adjacency.astype(np.float64).tocsr()
        self.ids: list[np.ndarray] = []
        self.vectors: list[np.ndarray] = []
        self.diagonals = np.empty(len(counts))
        v = mesh.vertices
        for p in range(len(counts)):  # one eigenproblem per patch (tens of patches)
            ids = order[starts[p]:starts[p + 1]]
            self.ids.append(ids)
            k = min(n_coeffs, len(ids) - 1) + 1
            self.vectors.append(_patch_basis(adj[ids][:, ids], k, solver, p))
            self.diagonals[p] = float(np.linalg.norm(v[ids].max(axis=0) - v[ids].min(axis=0)))
        self.n_patches = len(counts)


def band(sizes: np.ndarray, n_slots: int, where: str) -> int:
    """Smallest n_coeffs with sum_p min(n_coeffs, size_p - 1) >= n_slots (R3's slots fit)."""
    usable = np.maximum(sizes - 1, 0)
    if usable.sum() < n_slots:
        raise ParameterError(
            f"method ohbuchi2002_spectral: {where} has {int(usable.sum())} non-constant coefficient slots "
            f"over {len(sizes)} patches, fewer than n_bits * chip_rate = {n_slots}; lower n_bits or chip_rate")
    k = int(math.ceil(n_slots / len(sizes)))
    while np.minimum(usable, k).sum() < n_slots:
        k += 1
    return k


def basis_of(mesh: Mesh, patch_size: int, n_slots: int, solver: str):
    """(Basis, n_coeffs) for ``n_slots`` slots, cached on the mesh."""
    def build():
        label = partition(mesh, patch_size)
        n_coeffs = band(np.bincount(label), n_slots, mesh.name)
        return Basis(mesh, label, n_coeffs, solver), n_coeffs

    return cached(mesh, ("ohbuchi2002_basis", patch_size, n_slots, solver), build, freeze=lambda b: b)


def _match_vertices(tested_vertices: np.ndarray, reference_vertices: np.ndarray) -> np.ndarray | None:
    """Plug-in point of ``watermark.align.vertex_permutation`` (another helper adds it): ``perm``
    with ``tested_vertices[perm] == reference_vertices``, or None (no exact match, or no matcher)."""
    matcher = getattr(align, "vertex_permutation", None)
    if matcher is None:
        return None
    return matcher(tested_vertices, reference_vertices)


@register_method
class Ohbuchi2002(Method):
    name = "ohbuchi2002_spectral"
    summary = "Ohbuchi et al. 2002: spread-spectrum in mesh-spectral (Kirchhoff) coefficients of patches (non-blind)"
    blind = False
    capacity_unit = "bits"  # what n_watermarked counts
    params = (
        Param("alpha", "float", 0.001, "strength: coefficient change alpha x diagonal per chip (R3)",
              "fraction of the diagonal", low=0, high=1, low_open=True),
        Param("alpha_unit", "str", "mesh", "the diagonal alpha is relative to: of the mesh, or of the patch",
              choices=("mesh", "patch")),
        Param("n_bits", "int", 64, "payload bits", "bits", low=1, high=4096),
        Param("chip_rate", "int", 16, "coefficient slots per bit (R3's c)", "slots", low=1, high=10000),
        Param("patch_size", "int", 1000, "target vertices per patch (R1)", "vertices", low=10),
        Param("bit_map", "str", "contiguous",
              "slot i (lowest frequencies first) carries bit floor(i / chip_rate), or a keyed balanced map",
              choices=("contiguous", "keyed")),
        Param("eigensolver", "str", "auto",
              f"eigsh (shift-invert), dense (scipy.linalg.eigh), auto: dense below {DENSE_BELOW} vertices "
              f"or when the patch needs more than 1/{DENSE_SHARE} of its spectrum", choices=("auto", "eigsh", "dense")),
        Param("resample", "str", "auto",
              "tested mesh onto the original's vertices: auto = index if the faces are the original's, "
              "exact renumbering if one is found, nearest if the vertex count is the original's, else closest",
              choices=("auto", "index", "nearest", "closest")),
        Param("threshold", "float", 0.5, "detected when rho > threshold (rho = 1 - 2 BER)", low=-1, high=1),
    )

    # -- shared by embedding and extraction ----------------------------------------------------
    def layout(self, mesh: Mesh, p: dict, key: int):
        """Basis, slots (patch, rank), bit of every slot, keyed chips."""
        n_slots = p["n_bits"] * p["chip_rate"]
        basis, n_coeffs = basis_of(mesh, p["patch_size"], n_slots, p["eigensolver"])
        n_p = basis.n_patches
        avail = np.array([v.shape[1] - 1 for v in basis.vectors])  # non-constant vectors per patch
        rank = np.repeat(np.arange(1, n_coeffs + 1), n_p)
        patch = np.tile(np.arange(n_p), n_coeffs)
        keep = rank <= avail[patch]  # rank-major, patch-minor, skipping ranks a small patch lacks
        rank, patch = rank[keep][:n_slots], patch[keep][:n_slots]
        if p["bit_map"] == "contiguous":
            bit_of = np.arange(n_slots) // p["chip_rate"]
        else:
            bit_of = key_rng(key, BITMAP_TAG).permutation(np.arange(n_slots) % p["n_bits"])
        chips = key_rng(key, CHIP_TAG).integers(0, 2, size=n_slots) * 2 - 1
        return basis, patch, rank, bit_of, chips

    @staticmethod
    def _synthesise(mesh: Mesh, basis: Basis, patch, rank, amplitude) -> np.ndarray:
        """(n,) sum over slots of amplitude_i E_p[:, rank_i], the per-coordinate displacement."""
        out = np.zeros(mesh.n_vertices)
        for q in range(basis.n_patches):
            sel = patch == q
            if sel.any():
                out[basis.ids[q]] += basis.vectors[q][:, rank[sel]] @ amplitude[sel]
        return out

    @staticmethod
    def _analyse(basis: Basis, patch, rank, delta: np.ndarray) -> np.ndarray:
        """(n_slots, 3) coefficients E_p[:, rank_i]^T delta[patch p] of a per-vertex (n, 3) field."""
        out = np.zeros((len(patch), 3))
        for q in range(basis.n_patches):
            sel = np.flatnonzero(patch == q)
            if len(sel):
                out[sel] = basis.vectors[q][:, rank[sel]].T @ delta[basis.ids[q]]
        return out

    def _amplitudes(self, mesh, basis, patch, p, bits, bit_of, chips):
        scale = mesh.bbox_diagonal if p["alpha_unit"] == "mesh" else basis.diagonals[patch]
        return p["alpha"] * scale * (2.0 * bits[bit_of] - 1.0) * chips

    def watermarked_vertices(self, mesh: Mesh, key: int, bits: np.ndarray, p: dict) -> np.ndarray:
        basis, patch, rank, bit_of, chips = self.layout(mesh, p, key)
        d = self._synthesise(mesh, basis, patch, rank, self._amplitudes(mesh, basis, patch, p, bits, bit_of, chips))
        return mesh.vertices + d[:, None]  # the same change on x, y and z (R3)

    # -- R3 ---------------------------------------------------------------------------------
    def embed(self, mesh: Mesh, key: int, payload=None, **params):
        p = self.validate(params)
        bits = payload_from_key(key, p["n_bits"]) if payload is None else check_payload(payload, p["n_bits"])
        v = self.watermarked_vertices(mesh, key, bits, p)
        record = self.new_record(p, key, bits, version=RECORD_VERSION,
                                 original={"n_vertices": mesh.n_vertices, "n_faces": mesh.n_faces,
                                           "sha256": mesh.sha256})
        return mesh.with_vertices(v), record

    # -- R4 ---------------------------------------------------------------------------------
    def resampled(self, tested: Mesh, original: Mesh, how: str, expected: np.ndarray | None,
                  key: int, extra: dict) -> np.ndarray:
        """(n_original, 3) tested positions standing for the original vertices, in original coordinates."""
        same = tested.n_vertices == original.n_vertices and (
            tested.faces is original.faces or np.array_equal(tested.faces, original.faces))
        if how == "auto" and not same and tested.n_vertices == original.n_vertices:
            for reference in ((expected,) if expected is not None else ()) + (original.vertices,):
                perm = _match_vertices(tested.vertices, reference)
                if perm is not None:
                    extra["resample"] = "permutation"
                    v = tested.vertices[perm]
                    return align._apply(align.similarity_fit(v, original.vertices), v)
        if how == "auto":
            how = "index" if same else ("nearest" if tested.n_vertices == original.n_vertices else "closest")
        extra["resample"] = how
        if how == "index":
            if tested.n_vertices != original.n_vertices:
                raise MeshmarkError(
                    f"resample=index needs the original's {original.n_vertices} vertices, "
                    f"tested has {tested.n_vertices}")
            return align._apply(align.similarity_fit(tested.vertices, original.vertices), tested.vertices)
        matrix = align.align_to_original(tested, original, "icp", seed=key % 2**32)
        matrix = align.refine_alignment(tested, matrix, original.vertices, REFINE_STEPS)
        return align.resample(tested, matrix, original.vertices, how)

    def extract(self, tested: Mesh, record: dict, original: Mesh | None = None) -> ExtractionResult:
        if record.get("method") != self.name:
            raise ParameterError(f"record of method {record.get('method')!r} given to {self.name}")
        if original is None:
            raise ParameterError(f"method {self.name} is non-blind: extraction needs the original mesh")
        if record.get("original", {}).get("sha256") != original.sha256:
            raise ParameterError(f"method {self.name}: the original mesh is not the one this record was made on")
        p = self.validate(record["params"])
        key = int(record["key"])
        embedded = check_payload(record["payload"], p["n_bits"])
        basis, patch, rank, bit_of, chips = self.layout(original, p, key)
        expected = None
        if getattr(align, "vertex_permutation", None) is not None:
            expected = self.watermarked_vertices(original, key, embedded, p)
        extra: dict = {}
        pos = self.resampled(tested, original, p["resample"], expected, key, extra)
        coeff = self._analyse(basis, patch, rank, pos - original.vertices)  # r'' - r (R4)
        q = np.bincount(bit_of, weights=coeff.sum(axis=1) * chips, minlength=p["n_bits"])
        bits = (q > 0).astype(np.int8)
        erased = q == 0
        signs = np.where(erased, 0.0, 2.0 * bits - 1.0)
        rho = correlation(2.0 * embedded - 1.0, signs)
        ber = float(np.mean(erased | (bits != embedded)))
        extra["erasures"] = int(erased.sum())
        return ExtractionResult(
            rho=rho, ber=ber, detected=bool(rho > p["threshold"]), n_watermarked=p["n_bits"],
            p_value=correlation_p_value(rho, p["n_bits"]), bits=[int(b) for b in bits], extra=extra,
        )
