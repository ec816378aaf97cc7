"""The adversary who knows the method (issue 25): re-watermarking, collusion, estimate-and-remove.

Every other attack family is blind to the watermark. These are declared ``knows="method"``
(``attacks.registry``): each receives an :class:`~attacks.registry.AttackerView` -- the published
method, the parameters the owner embedded with (calibrated strength included), keys of the
attacker's own, and for collusion the copies the owner sold to other buyers -- and never the
owner's key, payload or record. What each attacker is assumed to know is in its docstring and in
``docs/adversary.md``.

Literature: re-watermarking (an "ambiguity" or overwriting attack) and averaging collusion are the
classic attacks on robust watermarks (Cox, Miller, Bloom, Fridrich, Kalker, *Digital
Watermarking and Steganography*, 2nd ed. 2008, Sec. 10.3 "unauthorized removal" and the
collusion attacks of Sec. 10.3.3); the estimate-and-remove attack follows Voloshynovskiy et al.,
"Attacks on digital watermarks: classification, estimation-based attacks, and benchmarks", IEEE
Communications Magazine 39(8), 2001 (denoise the marked signal, subtract the estimate). The mesh
versions here are ours.
"""
from __future__ import annotations

import numpy as np

from watermark.base import get_method
from watermark.errors import MeshmarkError
from watermark.mesh import Mesh
from watermark.params import Param

from .registry import AttackerView, attack

_GAIN = dict(unit="ratio", low=0.0, low_open=True, high=100.0)


def _scaled(params: dict, names, gain: float, method) -> dict:
    """``params`` with the first float strength parameter of ``names`` the method has, times ``gain``."""
    floats = {p.name for p in method.params if p.kind == "float"}
    for name in names:
        if name in floats and params.get(name) is not None:
            return dict(params, **{name: float(params[name]) * gain})
    if gain != 1.0:
        raise MeshmarkError(f"rewatermark: method {method.name} has no float strength parameter "
                            f"({', '.join(n for n in names if n)}) to scale by gain {gain:g}")
    return dict(params)


@attack(
    "rewatermark",
    params=(
        Param("method", "str", "", "method to embed with: '' = the owner's method and setting, or another method's "
              "name (then at its defaults)"),
        Param("gain", "float", 1.0, "embedding strength relative to the owner's (calibrated) strength", **_GAIN),
    ),
    family="adversary",
    knows="method",
)
def rewatermark(mesh: Mesh, rng, attacker: AttackerView, method, gain) -> Mesh:
    """Embed a second watermark over the owner's: the same method, the attacker's key and payload.

    Knows: the method and the owner's published setting at its calibrated strength (not the key).
    The attacker embeds ``method`` (default: the owner's) into the copy they hold with their own
    key ``attacker.key`` and the payload derived from it, at ``gain`` times the owner's strength
    (the parameter the sweep calibrated, else ``alpha``); the owner's extraction of the result is
    scored. With another ``method`` named, that method embeds at its own defaults (``gain`` scales
    its ``alpha``): the sweep calibrated only the owner's method. The second mark's record is
    discarded. Deterministic for the attack seed (the key comes from it).
    """
    if method and method != attacker.method.name:
        m = get_method(method)
        params = _scaled(m.validate({}), ("alpha",), gain, m)
    else:
        m = attacker.method
        params = _scaled(attacker.params, (attacker.strength_param, "alpha"), gain, m)
    marked, _record = m.embed(mesh, attacker.key, None, **params)
    return marked


@attack(
    "collusion",
    params=(
        Param("k", "int", 2, "copies pooled: the tested copy and k - 1 other buyers' copies", unit="copies",
              low=2, high=16),
        Param("combine", "str", "mean", "per-vertex combination of the k copies", choices=("mean", "median")),
    ),
    family="adversary",
    knows="method",
)
def collusion(mesh: Mesh, rng, attacker: AttackerView, k, combine) -> Mesh:
    """k buyers pool their copies: the per-vertex mean (or median) of k differently keyed copies.

    Knows: nothing of the method's internals; the colluders hold k copies of one model that the
    owner watermarked for k buyers (k different keys). The tested copy (the owner's embedding the
    sweep made) is one of them; the other k - 1 are ``attacker.buyer_copy(key)`` for the
    attacker-side keys ``attacker.keys[:k - 1]``, made by the same method and strength. The
    result is the per-vertex mean (or coordinate-wise median) of the k vertex arrays, on the
    tested copy's faces. Only for methods that keep the vertices (same count and faces in every
    copy, as the original): per-vertex pooling needs vertex correspondence, so any other method
    is refused with a one-line error. Deterministic.
    """
    if attacker.buyer_copy is None:
        raise MeshmarkError("collusion: no other buyers' copies can be made here (the runner gave none)")
    copies = [attacker.buyer_copy(key) for key in attacker.keys[:k - 1]]
    for c in copies:
        if c.n_vertices != attacker.original_vertices or c.n_vertices != mesh.n_vertices \
                or c.faces.shape != mesh.faces.shape or not np.array_equal(c.faces, mesh.faces):
            raise MeshmarkError(
                f"collusion: method {attacker.method.name} does not keep the vertices (original "
                f"{attacker.original_vertices}, tested copy {mesh.n_vertices}, another buyer's copy {c.n_vertices}); "
                f"per-vertex pooling needs copies with the same vertices and faces: refused")
    base = mesh.vertices
    offsets = np.stack([np.zeros_like(base)] + [c.vertices - base for c in copies])
    # the mean as the tested copy plus the mean offset: k identical copies give the copy exactly
    pooled = base + offsets.mean(axis=0) if combine == "mean" else np.median(np.stack([base] + [c.vertices for c in copies]), axis=0)
    return mesh.with_vertices(pooled)


# -- estimate and remove ---------------------------------------------------------------------------
def _laplacian_residual(mesh: Mesh) -> np.ndarray:
    """r = v - (mean of the edge neighbours): the high-pass part one umbrella step would remove."""
    a = mesh.vertex_adjacency.astype(np.float64)
    deg = np.asarray(a.sum(axis=1)).ravel()
    mean = (a @ mesh.vertices) / np.where(deg > 0, deg, 1.0)[:, None]
    r = mesh.vertices - mean
    r[deg == 0] = 0.0
    return r


def _remove_along(mesh: Mesh, idx: np.ndarray, directions: np.ndarray, gain: float) -> Mesh:
    """Subtract ``gain`` x the residual's component along the unit ``directions`` at vertices ``idx``."""
    r = _laplacian_residual(mesh)[idx]
    along = np.einsum("ij,ij->i", r, directions)
    v = mesh.vertices.copy()
    v[idx] -= gain * along[:, None] * directions
    return mesh.with_vertices(v)


def _unit(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=1, keepdims=True)
    return np.divide(x, n, out=np.zeros_like(x), where=n > 0)


def _estimate_average_normal(mesh: Mesh, attacker: AttackerView, gain: float, rng=None) -> Mesh:
    """Every vertex that may carry the mark (key-free) moved towards its neighbours' mean."""
    from watermark.topology import local_area

    method, params = attacker.method, attacker.method.validate(attacker.params)
    a = method.analyse(mesh, params)
    # the greedy selection (ascending 2-ring area S_i, with exclusion rings) is not stable under the
    # mark's own change of S_i, so the attacker takes every vertex up to the largest S_i it selects
    area = local_area(mesh)
    idx = np.flatnonzero(area <= area[a["selected"]].max())
    if "bump" in a:  # a bump moves the rings around its centre too
        idx = np.union1d(idx, np.unique(a["bump"].indices))
    v = mesh.vertices.copy()
    v[idx] -= gain * _laplacian_residual(mesh)[idx]
    return mesh.with_vertices(v)


def _estimate_cho(mesh: Mesh, attacker: AttackerView, gain: float, rng=None, passes: int = 3) -> Mesh:
    """Per bin, the histogram mapping that brings the moment back to its unmarked value; repeated
    ``passes`` times (as the embedder's passes), since moving the norms moves the centroid."""
    from watermark.cho2007 import norm_bins

    method = attacker.method
    for _ in range(passes):
        bins = norm_bins(mesh.vertices, int(attacker.params["n_bits"]))
        if bins.degenerate:
            raise MeshmarkError(f"estimate_remove: the vertex norms of mesh {mesh.name} span no range to bin")
        lo, hi = np.full(len(bins.counts), np.log(1e-3)), np.full(len(bins.counts), np.log(1e3))
        for _ in range(60):  # bisection on log k, all bins at once; the moment falls as k grows
            mid = 0.5 * (lo + hi)
            above = method.bin_moments(bins, np.exp(mid)) > method.reference
            lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
        k = np.where(bins.counts > 0, np.exp(0.5 * (lo + hi)), 1.0) ** gain
        u = method.mapped(bins.u, k[bins.bin])
        rho = bins.rho_min + (bins.bin + u) * bins.width
        scale = np.divide(rho, bins.rho, out=np.ones_like(rho), where=bins.rho > 0)
        mesh = mesh.with_vertices(bins.centre + bins.offsets * scale[:, None])
    return mesh


def _estimate_wang2011(mesh: Mesh, attacker: AttackerView, gain: float, rng) -> Mesh:
    """Every candidate cell's moment moved by +-gain Delta / 2 on a random half of the cells: half a
    quantisation step takes a moment from the lattice of bit b to the lattice of 1 - b whatever the
    key's dither, so the bits of the shifted half flip (BER about 1/2), with the method's own
    pose-holding deformation, so the extractor finds the same frame and cells."""
    from watermark.cylinder_cells import cell_moments

    method = attacker.method
    p = method.validate(attacker.params)
    frame, u, cells = method.analyse(mesh.vertices, mesh.faces, p)
    candidates = method.candidate_cells(frame, cells, u, mesh.faces, p)
    m = cell_moments(u, mesh.faces, cells, frame.sign)[candidates]
    shift = np.where(rng.random(len(candidates)) < 0.5, gain * p["alpha"] / 2.0, 0.0)
    new_u, _ = method.deform(u, mesh.faces, cells, frame, candidates, m + shift, p)
    return mesh.with_vertices(frame.to_world(new_u))


def _vertex_normals(mesh: Mesh) -> np.ndarray:
    """Area-weighted vertex normals (the sum of the incident faces' cross products), unit."""
    return _unit(mesh.vertex_face_incidence @ mesh.face_cross)


def _estimate_generic(mesh: Mesh, attacker: AttackerView, gain: float, rng=None) -> Mesh:
    """No structure to exploit: the high-pass residual along the vertex normals, on every vertex."""
    idx = np.arange(mesh.n_vertices)
    return _remove_along(mesh, idx, _vertex_normals(mesh), gain)


#: method name -> (estimator, what the adversary is assumed to know); others: the generic estimate
ESTIMATORS = {
    "average_normal": (_estimate_average_normal, "the key-free selection rule (2-ring areas) and that marks are isolated vertex moves"),
    "cho2007_mean": (_estimate_cho, "norm bins and histogram mapping, centre guessed as the copy's centroid"),
    "cho2007_variance": (_estimate_cho, "norm bins and histogram mapping, centre guessed as the copy's centroid"),
    "wang2011_moments": (_estimate_wang2011, "the key-free cell grid of the canonical pose and the step Delta "
                         "(the published strength), not which cells carry bits nor the dithers"),
}


@attack(
    "estimate_remove",
    params=(
        Param("gain", "float", 1.0, "share of the estimated mark removed (1: all of it; > 1 overshoots)", **_GAIN),
    ),
    family="adversary",
    knows="method",
)
def estimate_remove(mesh: Mesh, rng, attacker: AttackerView, gain) -> Mesh:
    """Estimate the mark from the copy alone (no key) and subtract ``gain`` times the estimate.

    Knows: the method's published structure and setting, not the key. Per method:

    - ``average_normal``: which vertices may carry the mark does not depend on the key (Sec. 2.2:
      the smallest 2-ring areas S_i, greedily, with exclusion rings), so the attacker runs the
      selection on the copy (``AverageNormal.analyse``). The greedy choice is not stable under the
      mark's own change of S_i (on the bunny at alpha 0.126 it finds 860 of the 1404 marked
      vertices), so every vertex up to the largest S_i it selected is a candidate (7700, holding
      1279 of them). The mark moves isolated vertices (a marked vertex's neighbours are unmoved:
      ``exclusion_rings``), so the estimate of a candidate's original position is its
      neighbours' mean: the umbrella-Laplacian residual v_i - mean(neighbours) is the estimated
      mark, subtracted (for ``shape: bump``, at every bump vertex too). The frame is not used:
      its feature region is not stable on the copy either (a marked vertex can become the
      largest sin(beta); on the bunny at alpha 0.126 the copy's region shares 0 of 562 vertices).
    - ``cho2007_mean`` / ``cho2007_variance``: the bins are key-free (equal-width norm bins about
      the centroid; the centre is guessed as the copy's centroid, as the blind extractor does); in
      every bin the attacker finds the exponent k of the method's own histogram mapping that brings
      the bin's moment back to its unmarked value (1/2, 1/3; bisection on log k) and applies it
      (``gain`` as the power k^gain), which undoes each bin's shift whatever bit it carried.
    - ``wang2011_moments``: the canonical pose and the cylindrical cells are key-free (Wang et al.
      2011, R2-R3), and the quantisation step Delta is the published strength ``alpha``; the key
      picks which candidate cells carry bits and dithers their lattices, but half a step moves a
      moment from the lattice of one bit value to the other's whatever the dither. The attacker
      therefore moves the volume moment of a random half of all candidate cells (the key-free
      ``candidate_cells`` rule) by ``gain`` x Delta / 2 with the method's own deformation (the pose held, so the
      owner's extractor finds the same cells), flipping about half of the bits: not an estimate
      of the mark but the method's quantisation used against it (``gain`` 1: a full flip of the
      shifted half; 0.5: those moments on the decision boundary).
    - any other method (``ohbuchi2002_spectral``, plugins): no structure-specific estimate is
      implemented (Ohbuchi's mark is a key-spread perturbation of the low spectral coefficients,
      which without the key cannot be told from the shape); the attacker removes the generic one,
      the umbrella residual along the area-weighted vertex normals on every vertex (a denoiser,
      Voloshynovskiy et al. 2001), which these low-frequency marks are built to pass.

    Deterministic for a given attack seed (``wang2011_moments`` draws its half from ``rng``).
    """
    estimator = ESTIMATORS.get(attacker.method.name, (_estimate_generic, ""))[0]
    return estimator(mesh, attacker, gain, rng)
