"""Strength calibration: find the strength that puts the watermarked mesh at a target distortion.

The Wang et al. 2010 benchmark compares methods at a fixed embedding distortion ("Geometric":
d_MRMS, "Perceptual": MSDM, Lavoué 2006: ``metric: msdm``; ``msdm2`` calibrates on MSDM2). For any
method, ``calibrate`` searches its strength parameter (``alpha`` by default) until the chosen
metric of the watermarked mesh against the original is within ``tolerance`` (relative, default
2 %) of the target, per model and key.

Search: a bracketing bisection on log(strength) (the distortion grows monotonically with the
strength), where each step first tries the secant step of log(distortion) against log(strength)
inside the bracket and falls back to the bisection midpoint when the secant leaves it. For the
methods here distortion is close to proportional to strength, so it converges in 3-5 embeddings.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from watermark.base import Method
from watermark.errors import MeshmarkError
from watermark.mesh import Mesh

from bench.metrics import measure


@dataclass
class Calibration:
    param: str
    strength: float
    metric: str
    target: float
    reached: float
    evaluations: int
    watermarked: Mesh
    record: dict


def calibrate(method: Method, mesh: Mesh, key: int, params: dict, metric: str, target: float,
              param: str = "alpha", tolerance: float = 0.02, max_evaluations: int = 30) -> Calibration:
    spec = {p.name: p for p in method.params}.get(param)
    if spec is None or spec.kind != "float":
        raise MeshmarkError(f"calibration: method {method.name} has no float parameter {param!r}")
    if not target > 0:
        raise MeshmarkError(f"calibration: target {metric} must be > 0, got {target}")
    lo_bound = spec.low if spec.low is not None and spec.low > 0 else 1e-9
    hi_bound = spec.high if spec.high is not None else 1e3
    if spec.high_open:
        hi_bound *= 1 - 1e-9

    def evaluate(s: float):
        wm, rec = method.embed(mesh, key, **dict(params, **{param: s}))
        return measure([metric], mesh, wm)[metric], wm, rec

    s = min(max(float(params.get(param, spec.default) or (lo_bound * hi_bound) ** 0.5), lo_bound), hi_bound)
    lo = hi = None  # (log s, log d) bracket ends: distortion below / above target
    best = None
    for n in range(1, max_evaluations + 1):
        d, wm, rec = evaluate(s)
        if best is None or abs(math.log(max(d, 1e-300) / target)) < abs(math.log(max(best[1], 1e-300) / target)):
            best = (s, d, wm, rec)
        if abs(d / target - 1) <= tolerance:
            return Calibration(param, s, metric, target, d, n, wm, rec)
        point = (math.log(s), math.log(max(d, 1e-300)))
        if d < target:
            lo = point
        else:
            hi = point
        if lo is not None and hi is not None:
            mid = 0.5 * (lo[0] + hi[0])
            slope = (hi[1] - lo[1]) / (hi[0] - lo[0]) if hi[0] != lo[0] else 0.0
            step = lo[0] + (math.log(target) - lo[1]) / slope if slope > 0 else mid
            inside = min(lo[0], hi[0]) < step < max(lo[0], hi[0])
            new = step if inside else mid
        else:  # no bracket yet: assume distortion proportional to strength, at most x100 per step
            ratio = target / max(d, 1e-300)
            new = math.log(s) + math.log(min(max(ratio, 1e-2), 1e2))
        new_s = min(max(math.exp(new), lo_bound), hi_bound)
        if new_s == s:
            break
        s = new_s
    s, d, wm, rec = best
    raise MeshmarkError(
        f"calibration of {method.name}.{param} did not reach {metric} = {target:g} within "
        f"{tolerance:.0%} (closest: {param} = {s:.6g} gives {d:.6g}); the parameter range is "
        f"[{lo_bound:g}, {hi_bound:g}]"
    )
