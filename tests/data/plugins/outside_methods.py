"""Two test-only methods in a plugin file (issue 35), standing in for outside methods; not built-ins.

- ``test_resampled_corr``: non-blind, zero-bit. Every vertex moves along its direction from the
  centroid by ``alpha`` diagonals times a key-drawn sign w. The detector projects the difference
  to the original on those directions and, as a detector that aligns and resamples does, reads it
  with a deterministic jitter of ``jitter`` times the amplitude (seed 0: the "resampling" error).
  On its own mesh it reads rho = corr(w, w + jitter z) ~ 1 / sqrt(1 + jitter^2) (0.981 for the
  default 0.2), never 1, with p ~ erfc(rho sqrt(n / 2)) / 2: far below 1e-3 for a few hundred vertices.
- ``test_radial_qim``: blind, multi-bit: quantisation index modulation of the x coordinate
  (step ``step`` diagonals, dither +-1/4 step): each vertex carries one chip of a key-spread bit,
  read back from x alone (no original; the record keeps the step's length), exactly on the
  unattacked mesh.
"""
import numpy as np

from watermark.base import Method, correlation, key_rng, payload_from_key, register_method, score_bits, score_rho
from watermark.params import Param


def _directions(mesh):
    d = mesh.vertices - mesh.vertices.mean(axis=0)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@register_method
class ResampledCorrelation(Method):
    name = "test_resampled_corr"
    summary = "test plugin: zero-bit radial correlation read with a resampling jitter (rho ~ 0.98 unattacked)"
    blind = False
    params = (Param("alpha", "float", 2e-3, "amplitude (diagonals)", low=0, low_open=True),
              Param("jitter", "float", 0.2, "detector's resampling error (x amplitude)", low=0),
              Param("threshold", "float", 0.15, "detected when rho > threshold", low=-1, high=1))

    def embed(self, mesh, key, payload=None, **params):
        p = self.validate(params)
        w = 2.0 * key_rng(key, 1).integers(0, 2, mesh.n_vertices) - 1
        v = mesh.vertices + (p["alpha"] * mesh.bbox_diagonal * w)[:, None] * _directions(mesh)
        return mesh.with_vertices(v), self.new_record(p, key, [])

    def extract(self, tested, record, original=None):
        p = self.validate(record["params"])
        w = 2.0 * key_rng(int(record["key"]), 1).integers(0, 2, original.n_vertices) - 1
        d = np.einsum("ij,ij->i", tested.vertices - original.vertices, _directions(original))
        amp = p["alpha"] * original.bbox_diagonal
        read = d + p["jitter"] * amp * np.random.default_rng(0).standard_normal(len(d))
        return score_rho(correlation(w, read), p["threshold"], len(d))


@register_method
class RadialQIM(Method):
    name = "test_radial_qim"
    summary = "test plugin: blind QIM of x, one key-spread bit per vertex group"
    blind = True
    capacity_unit = "bits"
    params = (Param("n_bits", "int", 8, "payload bits", "bits", low=1, high=64),
              Param("step", "float", 1e-3, "quantisation step (diagonals)", low=0, low_open=True))

    def _spread(self, key, n, n_bits):
        return key_rng(key, 2).permutation(np.arange(n) % n_bits), 2.0 * key_rng(key, 3).integers(0, 2, n) - 1

    def embed(self, mesh, key, payload=None, **params):
        p = self.validate(params)
        bits = payload_from_key(key, p["n_bits"])
        groups, chips = self._spread(key, mesh.n_vertices, p["n_bits"])
        s = chips * (2.0 * bits[groups] - 1)
        q = p["step"] * mesh.bbox_diagonal
        v = mesh.vertices.copy()
        v[:, 0] = q * (np.round(v[:, 0] / q - s / 4) + s / 4)
        return mesh.with_vertices(v), self.new_record(p, key, bits, diagonal=float(mesh.bbox_diagonal))

    def extract(self, tested, record, original=None):
        p = self.validate(record["params"])
        groups, chips = self._spread(int(record["key"]), tested.n_vertices, p["n_bits"])
        q = p["step"] * float(record["diagonal"])  # the step as embedded (a scalar: no original needed)
        t = tested.vertices[:, 0] / q
        votes = np.bincount(groups, weights=chips * np.sign(t - np.round(t)), minlength=p["n_bits"])
        return score_bits(record["payload"], (votes > 0).astype(int), 0.5)
