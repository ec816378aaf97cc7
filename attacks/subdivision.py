"""Subdivision attacks: midpoint and Loop (pymeshlab), and Kobbelt's √3 (numpy).

Wang 2010 applies one iteration of each with CGAL (MEPP ``Subdivision``: ``PTQ`` with a linear
mask for midpoint, ``Loop_subdivision``, ``Sqrt3_subdivision``).
"""
from __future__ import annotations

import numpy as np

from watermark.mesh import Mesh
from watermark.params import Param

from ._pymeshlab import run_filter
from .registry import attack

_ITERATIONS = Param("iterations", "int", 1, "subdivision steps (benchmark: 1)", unit="count", low=1, high=6)


def _all_edges_split():
    import pymeshlab

    return pymeshlab.PercentageValue(0)


@attack("subdivide_midpoint", params=(_ITERATIONS,), family="subdivision")
def subdivide_midpoint(mesh: Mesh, rng, iterations) -> Mesh:
    """Midpoint subdivision: every edge split at its middle, nothing moves (pymeshlab).

    1 → 4 triangles, a new vertex at the middle of every edge, nothing
    moves), pymeshlab ``meshing_surface_subdivision_midpoint`` with ``threshold=PercentageValue(0)``
    so that every edge is split (pymeshlab's default leaves edges shorter than 1 % of the diagonal
    whole). Same surface as the input; the input's vertices come first, unchanged. Wang 2010
    (CGAL PTQ with the linear mask) defines the same surface. Reproduces the midpoint1 reference
    pairs bit for bit.
    """
    return run_filter(mesh, "meshing_surface_subdivision_midpoint", iterations=iterations,
                      threshold=_all_edges_split())


@attack("subdivide_loop", params=(_ITERATIONS,), family="subdivision")
def subdivide_loop(mesh: Mesh, rng, iterations) -> Mesh:
    """Loop subdivision with Loop's weights, every edge split (pymeshlab).

    pymeshlab ``meshing_surface_subdivision_loop`` with Loop's original
    weights (``loopweight='Loop'``: an old vertex of valence n moves to (1 − nβ)v + β Σ neighbours,
    β = (5/8 − (3/8 + cos(2π/n)/4)²)/n; an edge point is 3/8 (a + b) + 1/8 (c + d)) and
    ``threshold=PercentageValue(0)`` so that every edge is split. Wang 2010 uses CGAL's
    ``Loop_subdivision`` (the same weights on closed meshes). Boundary rules are vcg's.
    """
    return run_filter(mesh, "meshing_surface_subdivision_loop", loopweight="Loop", iterations=iterations,
                      threshold=_all_edges_split())


def kobbelt_alpha(valence: np.ndarray) -> np.ndarray:
    """Kobbelt's √3 relaxation weight α_n = (4 − 2 cos(2π/n)) / 9."""
    n = np.maximum(valence, 1)
    return (4.0 - 2.0 * np.cos(2.0 * np.pi / n)) / 9.0


def sqrt3_step(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One √3 step on arrays: (n + m) vertices, 3m faces. See :func:`subdivide_sqrt3`."""
    n, m = len(vertices), len(faces)
    # half-edges a -> b of face f, in corner order (0->1, 1->2, 2->0) of every face
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    he_face = np.repeat(np.arange(m), 3)
    key = a * n + b
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    uniq, counts = np.unique(sorted_key, return_counts=True)
    own_count = counts[np.searchsorted(uniq, key)]
    rkey = b * n + a
    pos = np.minimum(np.searchsorted(uniq, rkey), len(uniq) - 1)
    twin_count = np.where(uniq[pos] == rkey, counts[pos], 0)
    # an edge is flipped when it has exactly two faces with opposite orientations
    interior = (own_count == 1) & (twin_count == 1)
    twin_face = np.full(3 * m, -1, dtype=np.int64)
    twin_face[interior] = he_face[order[np.searchsorted(sorted_key, rkey[interior])]]

    # relax the old vertices (Kobbelt); vertices on an unflipped edge stay where they are
    # unique edges as 1-D keys lo * n + hi (the order of Mesh.edges_unique, no row-wise unique)
    ekey = np.unique(np.minimum(a, b) * n + np.maximum(a, b))
    e0, e1 = ekey // n, ekey % n
    valence = np.bincount(np.r_[e0, e1], minlength=n)
    ends, others = np.r_[e0, e1], np.r_[e1, e0]  # summed in np.add.at's order: the same floats
    nb_sum = np.stack([np.bincount(ends, weights=vertices[others, k], minlength=n) for k in range(3)], axis=1)
    alpha = kobbelt_alpha(valence)[:, None]
    relaxed = (1.0 - alpha) * vertices + alpha * nb_sum / np.maximum(valence, 1)[:, None]
    fixed = np.zeros(n, dtype=bool)
    fixed[a[~interior]] = True
    fixed[b[~interior]] = True
    fixed |= valence == 0
    relaxed[fixed] = vertices[fixed]

    centroids = vertices[faces].mean(axis=1)
    mid_f = n + he_face
    mid_twin = n + twin_face
    new_faces = np.where(
        interior[:, None],
        np.c_[a, mid_twin, mid_f],  # the flipped edge: (a, centroid of the twin face, own centroid)
        np.c_[a, b, mid_f],  # an unflipped edge keeps its triangle with its own face's centroid
    )
    return np.vstack([relaxed, centroids]), new_faces


@attack("subdivide_sqrt3", params=(_ITERATIONS,), family="subdivision")
def subdivide_sqrt3(mesh: Mesh, rng, iterations) -> Mesh:
    """Kobbelt's √3 subdivision (numpy): face centroids, relaxed vertices, flipped edges.

    Kobbelt, SIGGRAPH 2000; no installed library has it. Per step,
    a new vertex at the centroid of every face (1 → 3 split); every old vertex of valence n moves
    to (1 − α_n) v + α_n · (mean of its old neighbours), α_n = (4 − 2cos(2π/n))/9 (old positions);
    every old edge shared by exactly two consistently oriented faces is flipped, so that it joins
    the two centroids. A closed mesh with V vertices and F faces becomes V + F vertices and 3F
    faces, consistently oriented. Output order: old vertices, then one centroid per face in face
    order.

    Boundaries (and non-manifold or inconsistently oriented edges) deviate from Kobbelt, whose
    boundary rule splits boundary edges in three every other step: here such an edge is not
    flipped (its face keeps the triangle edge + centroid) and its two endpoints are not relaxed.
    Wang 2010 uses CGAL's ``Sqrt3_subdivision``; on a closed mesh this is the same scheme.
    """
    v, f = mesh.vertices, mesh.faces
    for _ in range(iterations):
        v, f = sqrt3_step(v, f)
    return Mesh(v, f, mesh.name)
