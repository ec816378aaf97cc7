"""Cho, Prost, Jung 2007: blind watermarking by the distribution of vertex norms (methods I and II).

Reference: J.-W. Cho, R. Prost, H.-Y. Jung, "An oblivious watermarking for 3-D polygonal meshes
using distribution of vertex norms", IEEE Trans. Signal Processing 55(1):142-155, 2007. Sources
used: the project's outline (``docs/cho2007-method.md`` says which), and the paper's abstract as
transcribed at
http://technodocbox.com/3D_Graphics/104450724-142-ieee-transactions-on-signal-processing-vol-55-no-1-january-2007.html
(the body of the paper could not be read here, so the values of ``alpha`` and ``delta_k`` it used
are unverified). It is the method the Wang et al. 2010 benchmark reports first.

The scheme, as implemented (section numbers are those of the outline):

1. Centre ``c`` = mean of the vertex positions; vertex norm ``rho_i = |v_i - c|``. The direction of
   ``v_i - c`` is never changed.
2. ``[rho_min, rho_max]`` is cut into ``N = n_bits`` bins of equal width ``w``; a vertex falls in
   bin ``n = floor((rho - rho_min) / w)`` (the ``rho_max`` vertex in the last bin) and is
   normalised with the bin's own bounds, ``u = (rho - lo_n) / w`` in ``[0, 1]``.
3. Method I (mean, :class:`ChoMean`): bit 1 makes the mean of ``u`` in the bin at least
   ``1/2 + alpha``, bit 0 at most ``1/2 - alpha``, through the histogram mapping ``u -> u**k``.
4. Method II (variance, :class:`ChoVariance`): with ``h = 2u - 1`` in ``[-1, 1]``, bit 1 makes the
   second moment ``mean(h**2)`` at least ``1/3 + alpha``, bit 0 at most ``1/3 - alpha``, through
   ``h -> sign(h) |h|**k``.
   Both mappings keep ``u = 0`` and ``u = 1`` (and, for II, ``u = 1/2``) fixed: no vertex leaves its
   bin and ``rho_min``/``rho_max`` survive.
5. ``k`` starts at 1 in every bin and moves by ``delta_k`` (``k <- k - delta_k`` to raise the
   moment, ``k <- k + delta_k`` to lower it) until the target holds, the paper's iterative search.
   All bins iterate together (NumPy masks over the vertices of the still-unfinished bins); only the
   iteration count is a Python loop.
6. The new norm goes back along the vertex's direction from ``c``.

Bin keying (not in the outline; our choice, documented in ``docs/cho2007-method.md``): payload bit
``i`` is carried by bin ``perm[i]``, where ``perm`` is a permutation of the ``N`` bins drawn from the
stego-key. Extraction with a wrong key then reads the bins in another order (BER about 1/2) even
when the payload itself is known; the default payload also comes from the key
(:func:`~watermark.base.payload_from_key`).

Centre and bounds after embedding (the "causality problem" of norm-based methods, named so by
K. Wang, G. Lavoue, F. Denis, A. Baskurt, "Robust and blind mesh watermarking based on volume
moments", Computers & Graphics 35(1), 2011): changing the norms moves the centroid, and with it
every norm, ``rho_min``/``rho_max`` and the bin assignment that extraction computes from the
watermarked mesh itself. The outline of Cho et al. does not correct for this. We re-run the
embedding on its own output (passes): each pass analyses the current mesh from scratch (its own
centroid, bounds, bins), leaves every bin that already meets its target untouched (``k = 1``) and
re-maps the others. Embedding stops at the first pass that finds every bin on target, so that the
returned mesh, analysed exactly as extraction will analyse it, carries every bit with margin
``alpha`` (up to ``max_passes``; the record says whether it converged). On the bunny and Venus 2 to
5 passes suffice; after the first, a pass re-maps a few bins with ``|k - 1| <= 0.015``.

Detection: ``rho`` is the normalised correlation of the embedded and extracted ±1 sequences (for
``N`` bits, ``rho = 1 - 2 BER``); ``detected = rho > threshold`` (default 0.5, i.e. BER < 1/4, a
false-alarm probability of 1.6e-5 for 64 bits); ``p_value`` is the exact binomial tail
``P(matches >= observed)`` for independent fair bits.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Sequence

import numpy as np

from .base import (
    ExtractionResult,
    Method,
    check_payload,
    key_rng,
    payload_from_key,
    register_method,
    score_bits,
)
from .errors import MeshError, ParameterError
from .mesh import Mesh
from .params import Param

#: purpose tag of the key stream that permutes bits over bins (payload_from_key uses 7)
BIN_PERMUTATION_TAG = 2007

#: a norm range narrower than this share of rho_max is numerical noise (e.g. a sphere)
MIN_RELATIVE_RANGE = 1e-6


def _params(alpha_default: float, alpha_high: float) -> tuple[Param, ...]:
    return (
        Param("alpha", "float", alpha_default,
              "strength: the bin moment is pushed to reference +/- alpha", low=0.0, high=alpha_high,
              low_open=True, high_open=True),
        Param("delta_k", "float", 0.001, "step of the exponent k of the histogram mapping",
              low=0.0, high=1.0, low_open=True),
        Param("n_bits", "int", 64, "payload length = number of norm bins", low=1, high=65536),
        Param("max_iter", "int", 20000,
              "most k steps per bin and pass (k stays within [delta_k, 1 + max_iter delta_k])",
              low=1, high=10_000_000),
        Param("max_passes", "int", 10,
              "most embedding passes (each re-analyses the mesh with its new centroid and bounds)",
              low=1, high=1000),
        Param("threshold", "float", 0.5, "detected when rho > threshold (rho = 1 - 2 BER)",
              low=-1.0, high=1.0),
    )


@dataclass
class NormBins:
    """Vertex norms about the centroid, cut into bins (steps 1-2)."""

    centre: np.ndarray   # (3,)
    offsets: np.ndarray  # (n, 3) v - centre
    rho: np.ndarray      # (n,)
    rho_min: float
    width: float         # bin width (rho_max - rho_min) / N
    bin: np.ndarray      # (n,) int bin index
    u: np.ndarray        # (n,) position in the bin, [0, 1]
    counts: np.ndarray   # (N,) vertices per bin
    degenerate: bool     # norm range too narrow to bin


def norm_bins(vertices: np.ndarray, n_bins: int) -> NormBins:
    """Steps 1-2 on ``vertices``: centroid, norms, equal-width bins, in-bin positions."""
    v = np.asarray(vertices, dtype=np.float64)
    centre = v.mean(axis=0)
    offsets = v - centre
    rho = np.sqrt(np.einsum("ij,ij->i", offsets, offsets))
    rho_min, rho_max = float(rho.min()), float(rho.max())
    degenerate = not (rho_max > 0 and rho_max - rho_min > MIN_RELATIVE_RANGE * rho_max)
    width = (rho_max - rho_min) / n_bins
    if degenerate:
        t = np.zeros_like(rho)
    else:
        t = (rho - rho_min) / width
    b = np.clip(np.floor(t).astype(np.int64), 0, n_bins - 1)
    u = np.clip(t - b, 0.0, 1.0)
    counts = np.bincount(b, minlength=n_bins)
    return NormBins(centre, offsets, rho, rho_min, width, b, u, counts, degenerate)


class ChoNormHistogram(Method):
    """Shared machinery of methods I and II; a subclass gives the mapping and the moment."""

    blind = True
    capacity_unit = "bins"  # what n_watermarked counts
    #: the moment of an unmarked (uniform) bin: 1/2 for the mean, 1/3 for the second moment
    reference: ClassVar[float] = 0.0

    # -- what differs between the two methods ---------------------------------------------------
    @staticmethod
    def mapped(u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """The histogram mapping of in-bin positions ``u`` with per-vertex exponents ``k``."""
        raise NotImplementedError

    @staticmethod
    def moment_terms(u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Per-vertex terms whose bin mean is the moment of the mapped positions."""
        raise NotImplementedError

    # -- shared -----------------------------------------------------------------------------
    def bin_moments(self, bins: NormBins, k: np.ndarray | float = 1.0) -> np.ndarray:
        """(N,) moment of every bin after mapping with per-bin ``k``; NaN for an empty bin."""
        kv = np.broadcast_to(np.asarray(k, dtype=np.float64), bins.counts.shape)[bins.bin]
        sums = np.bincount(bins.bin, weights=self.moment_terms(bins.u, kv), minlength=len(bins.counts))
        with np.errstate(invalid="ignore", divide="ignore"):
            return sums / bins.counts

    def unmet_bins(self, bins: NormBins, bin_bits: np.ndarray, alpha: float) -> np.ndarray:
        """(N,) occupied bins whose unmapped moment misses its target (bit 1: >= ref + alpha)."""
        m = self.bin_moments(bins)
        miss = np.where(bin_bits == 1, m < self.reference + alpha, m > self.reference - alpha)
        return (bins.counts > 0) & miss

    def search_k(self, bins: NormBins, bin_bits: np.ndarray, alpha: float, delta_k: float,
                 max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step 5 for all bins at once: k per bin, the bins that needed a change, those that failed.

        A bin is "failed" when it is empty or its target is still unmet when k reaches
        ``delta_k`` (k must stay positive) or after ``max_iter`` steps.
        """
        n_bins = len(bins.counts)
        k = np.ones(n_bins)
        up = bin_bits == 1
        unmet = self.unmet_bins(bins, bin_bits, alpha)
        changed = unmet.copy()
        failed = bins.counts == 0
        active = unmet.copy()
        step = np.where(up, -delta_k, delta_k)
        idx = np.flatnonzero(active[bins.bin])   # vertices of the active bins
        for _ in range(max_iter):
            if not active.any():
                break
            k_new = k + step
            stuck = active & (k_new < delta_k * (1 - 1e-9))
            failed |= stuck
            active &= ~stuck
            k = np.where(active, k_new, k)
            idx = idx[active[bins.bin[idx]]]
            b = bins.bin[idx]
            sums = np.bincount(b, weights=self.moment_terms(bins.u[idx], k[b]), minlength=n_bins)
            with np.errstate(invalid="ignore", divide="ignore"):
                m = sums / bins.counts
            met = np.where(up, m >= self.reference + alpha, m <= self.reference - alpha)
            active &= ~met
        failed |= active  # ran out of iterations
        return k, changed, failed

    def embed(self, mesh: Mesh, key: int, payload: Sequence[int] | None = None, **params):
        p = self.validate(params)
        n_bits = p["n_bits"]
        perm = key_rng(key, BIN_PERMUTATION_TAG).permutation(n_bits)
        bits = payload_from_key(key, n_bits) if payload is None else check_payload(payload, n_bits)
        bin_bits = np.empty(n_bits, dtype=np.int8)
        bin_bits[perm] = bits

        vertices = mesh.vertices.copy()
        converged = False
        passes = 0
        failed = np.zeros(n_bits, dtype=bool)
        for passes in range(1, p["max_passes"] + 1):
            bins = norm_bins(vertices, n_bits)
            if bins.degenerate:
                raise MeshError(
                    f"{mesh.name}: the vertex norms about the centroid span a range too narrow to "
                    f"bin (relative range below {MIN_RELATIVE_RANGE:g}); Cho 2007 cannot mark a "
                    f"mesh whose vertices lie on one sphere"
                )
            k, changed, failed = self.search_k(bins, bin_bits, p["alpha"], p["delta_k"], p["max_iter"])
            if not (changed & ~failed).any():
                converged = True
                break
            # a bin that cannot reach its target is pushed as far as it goes once, not every pass
            remap = changed & (~failed | (passes == 1))
            new_u = np.where(remap[bins.bin], self.mapped(bins.u, k[bins.bin]), bins.u)
            new_rho = bins.rho_min + bins.width * (bins.bin + new_u)
            scale = np.divide(new_rho, bins.rho, out=np.ones_like(new_rho), where=bins.rho > 0)
            vertices = bins.centre + bins.offsets * scale[:, None]
        if not converged:  # the last pass changed the mesh: check it as extraction will
            bins = norm_bins(vertices, n_bits)
            converged = not (self.unmet_bins(bins, bin_bits, p["alpha"]) & ~failed).any()

        record = self.new_record(p, key, bits, n_vertices=mesh.n_vertices,
                                 # diagnostics only; extraction needs none of them
                                 passes=passes, converged=bool(converged),
                                 failed_bins=[int(i) for i in np.flatnonzero(failed)])
        return mesh.with_vertices(vertices), record

    def extract(self, tested: Mesh, record: dict, original: Mesh | None = None) -> ExtractionResult:
        if record.get("method") != self.name:
            raise ParameterError(f"record of method {record.get('method')!r} given to {self.name}")
        p = self.validate(record["params"])
        n_bits = p["n_bits"]
        embedded = check_payload(record["payload"], n_bits)
        perm = key_rng(int(record["key"]), BIN_PERMUTATION_TAG).permutation(n_bits)

        bins = norm_bins(tested.vertices, n_bits)
        if bins.degenerate:
            moments = np.full(n_bits, np.nan)
        else:
            moments = self.bin_moments(bins)
        empty = np.isnan(moments)
        bin_bits = np.where(empty, 0, moments > self.reference).astype(np.int8)
        bits = bin_bits[perm]

        return score_bits(embedded, bits, p["threshold"], empty_bins=int(empty.sum()), degenerate=bool(bins.degenerate))


@register_method
class ChoMean(ChoNormHistogram):
    """Method I: shift the mean of the normalised norms of each bin to 1/2 +/- alpha (u -> u^k)."""

    name = "cho2007_mean"
    summary = "Cho, Prost, Jung 2007, method I: mean of the vertex-norm histogram bins (blind)"
    reference = 1.0 / 2.0
    params = _params(0.05, 0.5)

    @staticmethod
    def mapped(u, k):
        return u ** k

    @staticmethod
    def moment_terms(u, k):
        return u ** k


@register_method
class ChoVariance(ChoNormHistogram):
    """Method II: set the second moment of h = 2u - 1 in each bin to 1/3 +/- alpha (sign(h)|h|^k)."""

    name = "cho2007_variance"
    summary = "Cho, Prost, Jung 2007, method II: variance of the vertex-norm histogram bins (blind)"
    reference = 1.0 / 3.0
    params = _params(0.05, 1.0 / 3.0)

    @staticmethod
    def mapped(u, k):
        h = 2.0 * u - 1.0
        return 0.5 * (np.sign(h) * np.abs(h) ** k + 1.0)

    @staticmethod
    def moment_terms(u, k):
        return np.abs(2.0 * u - 1.0) ** (2.0 * k)
