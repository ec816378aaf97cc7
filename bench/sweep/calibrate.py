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
A strength at which the evaluation fails (an attack that destroys the mesh, a method that
refuses the strength) counts as above the target; once such a failure and a point below the
target are within ``tolerance / 2`` of each other in strength, the search ends: the target is
beyond what the strength can do before it fails (a method may slow down near the end of its range:
a Cho 2007 variance embedding takes 51 s at 99 % of its largest alpha, 0.3 s at 15 %).

The same search calibrates an attack (``calibrate_attack``, issue 25): any attack with a float
strength parameter, searched until the attacked mesh is at a target distortion of the watermarked
one, so that a config compares attacks at equal damage (``calibrate:`` on an attack entry).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from watermark.base import Method
from watermark.errors import MeshmarkError
from watermark.mesh import Mesh
from watermark.params import Param

from bench.metrics import measure

from .config import DEFAULT_TOLERANCE


class CalibrationShort(MeshmarkError):
    """The search ended without landing within its tolerance of the target. ``below``: (strength,
    distortion, result, evaluations) of the largest distortion found under the target (None if
    none): the most an attack does up to the target, whether its distortion saturates below it or
    jumps over it (``calibrate_attack(ceiling=True)``)."""

    def __init__(self, message: str, below: tuple | None = None):
        super().__init__(message)
        self.below = below


@dataclass
class Calibration:
    param: str
    strength: float
    metric: str
    target: float
    reached: float
    evaluations: int
    watermarked: Mesh  # the attacked mesh for an attack's calibration
    record: dict | None


def search(evaluate, start: float, bounds: tuple[float, float], target: float, tolerance: float,
           max_evaluations: int, what: str):
    """The strength search of the module docstring, for any ``evaluate(s) -> (distortion, result)``
    that grows with ``s``: returns (s, distortion, result, evaluations) within ``tolerance`` of
    ``target``, or raises a ``MeshmarkError`` naming ``what`` and the closest point."""
    lo_bound, hi_bound = bounds
    s = min(max(start, lo_bound), hi_bound)
    lo = hi = None  # (log s, log d) bracket ends: distortion below / above target
    best = None
    below = None  # (s, d, result) of the largest distortion under the target
    refused_above = False  # the bracket's upper end is a strength that failed (no distortion)
    for n in range(1, max_evaluations + 1):
        d, result = evaluate(s)
        if best is None or abs(math.log(max(d, 1e-300) / target)) < abs(math.log(max(best[1], 1e-300) / target)) \
                or not math.isfinite(best[1]):
            best = (s, d, result)
        if abs(d / target - 1) <= tolerance:
            return s, d, result, n
        if d < target and (below is None or (d, s) > below[1::-1]):  # the larger strength on a tie
            below = (s, d, result)
        point = (math.log(s), math.log(max(d, 1e-300)))
        if d < target:
            lo = point
        else:
            hi = point
            refused_above = not math.isfinite(d)
        if lo is not None and hi is not None:
            if refused_above and hi[0] - lo[0] < math.log1p(tolerance / 2):
                break  # the most the strength can do before it fails: nothing left to search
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
    if best is None or not math.isfinite(best[1]):
        raise MeshmarkError(f"calibration of {what}: every strength tried failed (down to {s:.6g})")
    s, d, _ = best
    why = f"; stronger than {math.exp(hi[0]):.6g} fails" if refused_above and hi is not None else ""
    raise CalibrationShort(f"calibration of {what} did not reach {target:g} within {tolerance:.0%} (closest: "
                           f"{s:.6g} gives {d:.6g}); the parameter range is [{lo_bound:g}, {hi_bound:g}]{why}",
                           below=None if below is None else (*below, n))


def strength_bounds(spec: Param) -> tuple[float, float]:
    """The search range of a float parameter: its declared range (open ends just inside)."""
    lo_bound = spec.low if spec.low is not None and spec.low > 0 else 1e-9
    hi_bound = spec.high if spec.high is not None else 1e3
    if spec.high_open:
        hi_bound *= 1 - 1e-9
    return lo_bound, hi_bound


def calibrate(method: Method, mesh: Mesh, key: int, params: dict, metric: str, target: float,
              param: str = "alpha", tolerance: float = DEFAULT_TOLERANCE, max_evaluations: int = 30) -> Calibration:
    spec = {p.name: p for p in method.params}.get(param)
    if spec is None or spec.kind != "float":
        raise MeshmarkError(f"calibration: method {method.name} has no float parameter {param!r}")
    if not target > 0:
        raise MeshmarkError(f"calibration: target {metric} must be > 0, got {target}")
    bounds = strength_bounds(spec)

    def evaluate(s: float):
        wm, rec = method.embed(mesh, key, **dict(params, **{param: s}))
        return measure([metric], mesh, wm)[metric], (wm, rec)

    start = float(params.get(param, spec.default) or (bounds[0] * bounds[1]) ** 0.5)
    s, d, (wm, rec), n = search(evaluate, start, bounds, target, tolerance, max_evaluations,
                                f"{method.name}.{param} to {metric}")
    return Calibration(param, s, metric, target, d, n, wm, rec)


def calibrate_attack(name: str, mesh: Mesh, seed: int, level: dict, metric: str, target: float, param: str,
                     tolerance: float = DEFAULT_TOLERANCE, attacker=None, max_evaluations: int = 30,
                     ceiling: bool = False) -> Calibration:
    """The attack ``name``'s float parameter ``param`` searched until ``metric`` of the attacked mesh
    against ``mesh`` (the watermarked one, in a sweep) is within ``tolerance`` of ``target``: the
    attacks of a config compared at equal damage. The same search as the embedding's; the seed and
    the other parameters stay fixed (a random attack draws the same numbers at every strength).
    ``watermarked`` of the result is the attacked mesh, ``record`` is None.

    ``ceiling``: when no strength lands within ``tolerance`` of the target, return the most
    damaging point found under the target instead of failing: the attack at the most damage it can
    do up to the target, ``reached`` says how much. That is its plateau when the damage saturates
    below the target (every strength tried stayed under it or failed), and the strength just
    before the jump when the damage jumps over the target."""
    from attacks import apply_attack, get_attack

    spec = {p.name: p for p in get_attack(name).params}.get(param)
    if spec is None or spec.kind != "float":
        raise MeshmarkError(f"calibration: attack {name} has no float parameter {param!r}")

    def evaluate(s: float):
        try:
            attacked = apply_attack(name, mesh, seed, attacker=attacker, **dict(level, **{param: s}))
        except MeshmarkError:  # the attack destroyed the mesh at this strength (no face left): too strong
            return math.inf, None
        return measure([metric], mesh, attacked)[metric], attacked

    bounds = strength_bounds(spec)
    start = float(level.get(param) or (bounds[0] * bounds[1]) ** 0.5)
    try:
        s, d, attacked, n = search(evaluate, start, bounds, target, tolerance, max_evaluations,
                                   f"attack {name}.{param} to {metric}")
    except CalibrationShort as short:
        if not ceiling or short.below is None:
            raise
        s, d, attacked, n = short.below
    return Calibration(param, s, metric, target, d, n, attacked, None)
