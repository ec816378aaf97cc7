"""Test methods of ``meshmark check`` (tests/test_check.py), imported as a ``--plugin`` file.

``ck_good`` is a well-behaved blind multi-bit method: Cho et al. 2007's Method I
(``watermark.cho2007.ChoMean``) under its own name, 16 bits. The others break one contract each:

- ``ck_keyless``: embeds and extracts with key 0 whatever the key (the payload still comes
  from the key, so only a fixed payload shows that the mark ignores it);
- ``ck_random``: adds a jitter from an unseeded generator (another mesh on every call);
- ``ck_hashed``: adds a jitter seeded by ``hash(str)``: the same mesh twice in one process,
  another in a process with another hash seed;
- ``ck_divisor``: its ``alpha`` is a "safety divisor": the strength used is 0.0025 / alpha, so
  the distortion falls as alpha grows;
- ``ck_online``: opens a connection at every embedding.
"""
from __future__ import annotations

import numpy as np

from watermark.base import load_methods, payload_from_key, register_method

# the built-ins registered first, from their entry points: a built-in module first imported while a
# plugin loads would be registered with the plugin's origin (watermark.plugins.current_origin)
load_methods()
from watermark.cho2007 import ChoMean  # noqa: E402
from watermark.params import Param

_PARAMS = tuple(Param(p.name, p.kind, 16, p.doc, p.unit, low=p.low, high=p.high) if p.name == "n_bits" else p
                for p in ChoMean.params)


class _Wrapped(ChoMean):
    params = _PARAMS
    summary = "test method of meshmark check"

    def _inner(self, params: dict) -> dict:
        return dict(params)

    def embed(self, mesh, key, payload=None, **params):
        wm, record = super().embed(mesh, key, payload, **self._inner(params))
        record["method"] = self.name
        return wm, record

    def extract(self, tested, record, original=None):
        return super().extract(tested, record, original)


@register_method
class Good(_Wrapped):
    name = "ck_good"


@register_method
class Keyless(_Wrapped):
    name = "ck_keyless"

    def embed(self, mesh, key, payload=None, **params):
        bits = payload_from_key(key, self.validate(params)["n_bits"]) if payload is None else payload
        wm, record = super().embed(mesh, 0, bits, **params)
        return wm, dict(record, key=int(key))

    def extract(self, tested, record, original=None):
        return super().extract(tested, dict(record, key=0), original)


@register_method
class Random(_Wrapped):
    name = "ck_random"

    def embed(self, mesh, key, payload=None, **params):
        wm, record = super().embed(mesh, key, payload, **params)
        jitter = np.random.default_rng().standard_normal(wm.vertices.shape) * 1e-9 * wm.bbox_diagonal
        return wm.with_vertices(wm.vertices + jitter), record


@register_method
class Hashed(_Wrapped):
    name = "ck_hashed"

    def embed(self, mesh, key, payload=None, **params):
        wm, record = super().embed(mesh, key, payload, **params)
        rng = np.random.default_rng(hash("meshmark check") & (2**63 - 1))
        return wm.with_vertices(wm.vertices + rng.standard_normal(wm.vertices.shape) * 1e-9 * wm.bbox_diagonal), record


@register_method
class Divisor(_Wrapped):
    name = "ck_divisor"
    # 0.0025 / alpha maps [0.005, 0.5] onto itself: the strength used passes the same declaration
    params = tuple(Param("alpha", "float", 0.05, "safety divisor: strength 0.0025 / alpha", low=0.005, high=0.5)
                   if p.name == "alpha" else p for p in _PARAMS)

    def _inner(self, params: dict) -> dict:
        p = self.validate(params)
        return dict(p, alpha=0.0025 / p["alpha"])


@register_method
class Online(_Wrapped):
    """``ck_online``: tries to fetch something at every embedding (and goes on when it cannot)."""

    name = "ck_online"

    def embed(self, mesh, key, payload=None, **params):
        import socket

        try:
            socket.create_connection(("192.0.2.1", 80), timeout=0.01).close()  # TEST-NET-1: never routed
        except OSError:
            pass
        return super().embed(mesh, key, payload, **params)
