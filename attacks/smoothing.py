"""Smoothing attacks: the benchmark's uniform Laplacian (numpy) and Taubin's λ|μ filter (pymeshlab)."""
from __future__ import annotations

import numpy as np

from watermark.errors import ParameterError
from watermark.mesh import Mesh
from watermark.params import Param

from ._common import at_most_one
from ._pymeshlab import run_filter
from .registry import attack


@attack(
    "smooth_laplacian",
    params=(
        Param("lambda_", "float", 0.1, "λ: step size of each iteration", unit="ratio", low=0.0, low_open=True,
              high=1.0),
        Param("iterations", "int", 10, "N: number of iterations (benchmark levels 5, 10, 30, 50)", unit="count",
              low=0, high=100000),
        Param("fix_boundary", "bool", True, "keep the vertices on a boundary edge in place (Wang 2010: yes)"),
    ),
    family="smoothing",
)
def smooth_laplacian(mesh: Mesh, rng, lambda_, iterations, fix_boundary) -> Mesh:
    """Uniform-weight Laplacian smoothing, boundary fixed (Wang 2010).

    MEPP ``LaplacianSmoothing``: uniform (umbrella) weights,
    simultaneous (Jacobi) update v <- v + λ·(mean of the edge neighbours − v), ``iterations`` times;
    vertices on a boundary edge stay fixed (``fix_boundary``, the benchmark's setting). λ: the
    tool's dialog default is 0.03 (MEPP v1 ``dialSettings_Various_Processing_Smoothing.ui``); the
    published Cho rows fit 0.1 better on our 14.3 k Venus (mean |difference| 0.05-0.07 against
    0.11-0.20; ``docs/benchmark-reproduction.md``, "Smoothing λ"), so the ``wang2010*`` configs say 0.1.
    Not pymeshlab's ``apply_coord_laplacian_smoothing``, which has no λ and uses cotangent weights.
    Reproduces the reference pairs lap0.1x5 / lap0.1x30 bit for bit.
    """
    a = mesh.vertex_adjacency.astype(np.float64)
    deg = np.asarray(a.sum(axis=1)).ravel()
    frozen = deg == 0
    if fix_boundary:
        frozen = frozen | mesh.boundary_vertices
    deg[deg == 0] = 1.0
    x = mesh.vertices.copy()
    for _ in range(iterations):
        d = a @ x / deg[:, None] - x
        d[frozen] = 0.0
        x = x + lambda_ * d
    return mesh.with_vertices(x)


def taubin_mu(lambda_: float, k_pb: float) -> float:
    """μ from Taubin's pass-band relation 1/λ + 1/μ = k_PB, i.e. μ = 1 / (k_PB − 1/λ)."""
    return 1.0 / (k_pb - 1.0 / lambda_)


def _check_taubin(p: dict, where: str) -> dict:
    p = at_most_one(p, ("mu", "k_pb"), ("k_pb", 0.1), where)
    lam = p["lambda_"]
    if p["mu"] is not None and not p["mu"] < -lam:
        raise ParameterError(f"{where}: mu = {p['mu']!r} must be below -lambda_ = {-lam!r} (Taubin: mu < -lambda < 0)")
    if p["k_pb"] is not None and not 0.0 < p["k_pb"] < 1.0 / lam:
        raise ParameterError(
            f"{where}: k_pb = {p['k_pb']!r} must lie in (0, 1/lambda_) = (0, {1.0 / lam:g}) so that mu < -lambda_"
        )
    return p


@attack(
    "smooth_taubin",
    params=(
        Param("lambda_", "float", 0.5, "λ: the positive (shrinking) step", unit="ratio", low=0.0, low_open=True,
              high=1.0),
        Param("mu", "float", None, "μ: the negative (inflating) step; give mu or k_pb, not both", unit="ratio",
              low=-10.0, high=0.0, high_open=True, nullable=True),
        Param("k_pb", "float", None, "pass-band frequency k_PB = 1/λ + 1/μ (default 0.1 when mu is empty)",
              unit="frequency", low=0.0, low_open=True, nullable=True),
        Param("iterations", "int", 10, "number of λ|μ pairs", unit="count", low=0, high=100000),
    ),
    family="smoothing",
    check=_check_taubin,
)
def smooth_taubin(mesh: Mesh, rng, lambda_, mu, k_pb, iterations) -> Mesh:
    """Taubin λ|μ smoothing (pymeshlab), μ given or from the pass band k_PB.

    pymeshlab's ``apply_coord_taubin_smoothing`` (lambda_, mu,
    stepsmoothnum = ``iterations``): each iteration moves every vertex by λ·(mean of neighbours − v),
    then by μ·(mean − v) with the means recomputed (simultaneous updates, uniform weights).
    μ is given, or derived from the pass band: μ = 1/(k_PB − 1/λ) (the seed paper's "k", read as
    Taubin's k_PB with λ = 0.5: k = 0.08, 0.2, 0.4 give μ = −0.521, −0.556, −0.625).
    Two properties of the vcg implementation (checked against a numpy replica in the tests):
    λ and μ are rounded to float32; a vertex on a boundary edge is not fixed but moves towards the
    mean of itself and its boundary-edge neighbours (the boundary is smoothed along itself).
    Not one of the Wang 2010 attacks (the seed paper's).
    """
    if mu is None:
        mu = taubin_mu(lambda_, k_pb)
    if iterations == 0:
        return mesh
    return run_filter(mesh, "apply_coord_taubin_smoothing", lambda_=lambda_, mu=mu, stepsmoothnum=iterations)
