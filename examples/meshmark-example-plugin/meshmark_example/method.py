"""``example_radial``: a small non-blind spread-spectrum watermark, written as a plugin would be.

Every vertex moves along its direction from the centroid by ``alpha`` times the mean centroid
distance, with sign ``chip_i * (2 b_g(i) - 1)``: chips are ±1 and ``g`` a balanced vertex-to-bit
map, both drawn from the key. Extraction needs the original's vertex ids (it refuses another
vertex count) and correlates the radial displacement with the chips per bit.

The class is not decorated: the ``meshmark.methods`` entry point in ``pyproject.toml`` registers it.
"""
from __future__ import annotations

import numpy as np

from watermark.base import Method, check_payload, key_rng, payload_from_key, score_bits
from watermark.errors import ParameterError
from watermark.params import Param


class RadialMethod(Method):
    name = "example_radial"
    summary = "example plugin: radial spread-spectrum displacement, non-blind, multi-bit"
    blind = False
    params = (
        Param("alpha", "float", 0.002, "displacement, a share of the mean centroid distance", low=0, low_open=True, high=0.1),
        Param("n_bits", "int", 16, "payload bits", "bits", low=1, high=4096),
        Param("threshold", "float", 0.5, "detected when rho > threshold", low=-1, high=1),
    )

    @staticmethod
    def _directions(vertices: np.ndarray):
        d = vertices - vertices.mean(axis=0)
        r = np.linalg.norm(d, axis=1)
        return d / np.where(r > 0, r, 1.0)[:, None], float(r.mean())

    @staticmethod
    def _chips(key: int, n: int, n_bits: int):
        rng = key_rng(key, 1)
        return rng.choice((-1.0, 1.0), size=n), rng.permutation(np.arange(n) % n_bits)

    def embed(self, mesh, key, payload=None, **params):
        p = self.validate(params)
        bits = payload_from_key(key, p["n_bits"]) if payload is None else check_payload(payload, p["n_bits"])
        u, radius = self._directions(mesh.vertices)
        chips, groups = self._chips(key, mesh.n_vertices, p["n_bits"])
        signs = chips * (2.0 * bits[groups] - 1.0)
        moved = mesh.vertices + (p["alpha"] * radius * signs)[:, None] * u
        record = {"method": self.name, "key": int(key), "payload": bits.tolist(), "params": p,
                  "original": {"sha256": mesh.sha256}}
        return mesh.with_vertices(moved), record

    def extract(self, tested, record, original=None):
        if original is None:
            raise ParameterError("example_radial is non-blind: extraction needs the original mesh")
        if tested.n_vertices != original.n_vertices:
            raise ParameterError(f"example_radial needs the original's {original.n_vertices} vertex ids; "
                                 f"the tested mesh has {tested.n_vertices} vertices")
        p = self.validate(record["params"])
        u, _ = self._directions(original.vertices)
        chips, groups = self._chips(int(record["key"]), original.n_vertices, p["n_bits"])
        radial = np.einsum("ij,ij->i", tested.vertices - original.vertices, u)
        votes = np.bincount(groups, weights=chips * radial, minlength=p["n_bits"])
        return score_bits(record["payload"], (votes > 0).astype(np.int8), p["threshold"])
