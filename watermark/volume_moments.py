"""Volume moments of a closed triangle mesh and the canonical pose they define (Wang et al. 2011).

Steps R1 and R2 of ``watermark.wang2011`` (its docstring gives the formulas and the readings):
the moments up to the third order summed over the signed tetrahedra (origin, a, b, c) of the faces
in closed form, and the pose that normalises them (centre of mass at the origin, volume 1, the
principal axes of the second-order moments, each axis's sign fixed by its third-order moment).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import MeshError


def triple_product(a, b, c) -> np.ndarray:
    return np.einsum("ij,ij->i", a, np.cross(b, c))


def volume_moments(v: np.ndarray, f: np.ndarray):
    """Volume, first-order (3,) and second-order (3, 3) moments about the origin (R1).

    Signed: an inward-oriented surface gives a negative volume (and moments of the same sign).
    """
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol = triple_product(a, b, c) / 6.0
    s = a + b + c
    m1 = (vol[:, None] * s).sum(axis=0) / 4.0
    sq = np.einsum("fi,fj->ij", vol[:, None] * a, a) + np.einsum("fi,fj->ij", vol[:, None] * b, b) \
        + np.einsum("fi,fj->ij", vol[:, None] * c, c) + np.einsum("fi,fj->ij", vol[:, None] * s, s)
    return float(vol.sum()), m1, sq / 20.0


def third_moments(u: np.ndarray, f: np.ndarray, vol: np.ndarray) -> np.ndarray:
    """(3,) integral of x_k^3 over the solid for each axis k, from face volumes ``vol`` (R1)."""
    x, y, z = u[f[:, 0]], u[f[:, 1]], u[f[:, 2]]
    h3 = (x ** 3 + y ** 3 + z ** 3 + x * x * (y + z) + y * y * (x + z) + z * z * (x + y) + x * y * z)
    return (vol[:, None] * h3).sum(axis=0) / 20.0


@dataclass
class Frame:
    """The canonical pose (R2): u = (X - centre) @ axes.T / scale; ``sign`` makes the volume positive."""

    centre: np.ndarray
    axes: np.ndarray   # rows: x, y, z of the cylinder frame (z = the chosen principal axis)
    scale: float
    sign: float

    def to_frame(self, x: np.ndarray) -> np.ndarray:
        return (x - self.centre) @ self.axes.T / self.scale

    def to_world(self, u: np.ndarray) -> np.ndarray:
        return u @ self.axes * self.scale + self.centre


def normalise(mesh_vertices: np.ndarray, faces: np.ndarray, axis: str) -> Frame:
    """R2 on the given vertex positions; raises MeshError when the volume vanishes."""
    v = np.asarray(mesh_vertices, dtype=np.float64)
    # moments about the vertex centroid, not the world origin: the same solid, but a model far from
    # the origin (a similarity with a large offset) would lose its second moments to cancellation
    # (m2 / vol - centre centre^T with |centre| >> size); R2 is translation invariant either way
    origin = v.mean(axis=0)
    vol, m1, m2 = volume_moments(v - origin, faces)
    size = float(np.abs(v - origin).max()) or 1.0
    if not abs(vol) > 1e-12 * size ** 3:
        raise MeshError("wang2011_moments: the mesh encloses no volume (open, flat or self-cancelling surface)")
    local = m1 / vol
    centre = origin + local
    cov = m2 / vol - np.outer(local, local)
    evals, evecs = np.linalg.eigh(cov)
    axes = evecs[:, ::-1].T.copy()            # descending: major, middle, minor
    scale = abs(vol) ** (1.0 / 3.0)
    u = (v - centre) @ axes.T / scale
    fvol = triple_product(u[faces[:, 0]], u[faces[:, 1]], u[faces[:, 2]]) / 6.0
    sign = 1.0 if fvol.sum() > 0 else -1.0
    third = sign * third_moments(u, faces, fvol)
    axes[third < 0] *= -1.0
    # cylinder frame rows (x, y, z): z is the principal axis, x, y the other two in order
    order = [1, 2, 0] if axis == "major" else [0, 1, 2]
    axes = axes[order]
    u = (v - centre) @ axes.T / scale
    fvol = triple_product(u[faces[:, 0]], u[faces[:, 1]], u[faces[:, 2]]) / 6.0
    sign = 1.0 if fvol.sum() > 0 else -1.0  # det(axes) may be -1: the orientation sign follows
    return Frame(centre, axes, scale, sign)


def face_terms(x: np.ndarray, with_globals: bool, zz: bool = False) -> np.ndarray:
    """(k, 1 [+ 10 [+ 1]]) per-face terms of faces given by their corners (k, 3, 3): the tetrahedron
    volume [, and its contributions to volume, first-order (3), off-diagonal second-order (3) and
    axial third-order (3) moments [, and the second-order moment along z (``zz``)]] (R1; unsigned:
    the caller applies the orientation sign)."""
    a, b, c = x[:, 0], x[:, 1], x[:, 2]
    vol = triple_product(a, b, c) / 6.0
    if not with_globals:
        return vol[:, None]
    s = a + b + c
    pairs = ((0, 1), (0, 2), (1, 2)) + (((2, 2),) if zz else ())
    sec = [(vol / 20.0) * (a[:, i] * a[:, j] + b[:, i] * b[:, j] + c[:, i] * c[:, j] + s[:, i] * s[:, j])
           for i, j in pairs]
    h3 = a ** 3 + b ** 3 + c ** 3 + a * a * (b + c) + b * b * (a + c) + c * c * (a + b) + a * b * c
    return np.column_stack([vol, vol, vol[:, None] * s / 4.0, *sec[:3], vol[:, None] * h3 / 20.0, *sec[3:]])
