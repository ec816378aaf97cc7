"""The similarity-invariant reference frame of Sec. 2.1 (Eq. 1, 2).

A frame is an origin ``c`` (Eq. 1: centroid of the region's vertices), an orthonormal basis
``R`` whose rows are u, v, n (Eq. 2), and a unit length ``s`` (the distance between the centroids
of the two halves of the region cut by the plane through ``c`` normal to u, as Sec. 2.1 says).
Frame coordinates ``X = R (p - c) / s`` are exactly invariant to translation, rotation and uniform
scaling of the whole mesh.

Reading adopted (``method-notes.md`` 2.1): the paper's "average normal" fixes only n; u is the
principal direction of the region's vertices projected on the plane normal to n, its sign fixed
by the third moment along it; v = n x u.

:func:`frame_condition` (issue 16, our addition) measures how well that frame is defined against a
perturbation of the coordinates at the storage precision; ``average_normal``'s
``conditioning: guard`` uses it to move the region or refuse (``docs/method.md``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import MeshmarkError


@dataclass(frozen=True)
class Frame:
    origin: np.ndarray  # (3,)
    axes: np.ndarray  # (3, 3): rows u, v, n
    unit: float

    def to_frame(self, points: np.ndarray) -> np.ndarray:
        """World -> frame coordinates (Eq. 2, then division by the unit length)."""
        return (np.asarray(points) - self.origin) @ self.axes.T / self.unit

    def to_world(self, coords: np.ndarray) -> np.ndarray:
        """Frame -> world coordinates (inverse of Eq. 2)."""
        return (np.asarray(coords) * self.unit) @ self.axes + self.origin


def region_faces(faces: np.ndarray, region: np.ndarray, n_vertices: int) -> np.ndarray:
    """Faces whose three corners all lie in ``region`` (so moving other vertices never moves them)."""
    inside = np.zeros(n_vertices, dtype=bool)
    inside[region] = True
    return faces[inside[faces].all(axis=1)]


def compute_frame(points: np.ndarray, tri_points: np.ndarray) -> Frame:
    """Frame of a region from its vertex positions (k, 3) and its faces' corners (f, 3, 3).

    n: area-weighted mean of the region's face normals (sum of the face cross products).
    """
    if len(points) < 3 or len(tri_points) == 0:
        raise MeshmarkError("reference region too small: it needs at least 3 vertices and one face")
    cross = np.cross(tri_points[:, 1] - tri_points[:, 0], tri_points[:, 2] - tri_points[:, 0])
    n = cross.sum(axis=0)
    norm_n = np.linalg.norm(n)
    if not norm_n > 0:
        raise MeshmarkError("reference region has no mean normal (its faces cancel out)")
    n = n / norm_n
    c = points.mean(axis=0)
    d = points - c
    q = d - np.outer(d @ n, n)
    evals, evecs = np.linalg.eigh(q.T @ q)
    u = evecs[:, -1]
    u = u - (u @ n) * n
    u /= np.linalg.norm(u)
    if np.sum((q @ u) ** 3) < 0:
        u = -u
    v = np.cross(n, u)
    side = d @ u >= 0
    if side.all() or (~side).all():
        raise MeshmarkError("reference region cannot be split in two halves along u")
    unit = float(np.linalg.norm(points[side].mean(axis=0) - points[~side].mean(axis=0)))
    if not unit > 0:
        raise MeshmarkError("reference region has zero extent")
    return Frame(c, np.stack([u, v, n]), unit)


def frame_of(vertices: np.ndarray, faces: np.ndarray, region: np.ndarray) -> Frame:
    """Frame of the region ``region`` (vertex ids) of the mesh (vertices, faces)."""
    rf = region_faces(faces, region, len(vertices))
    return compute_frame(vertices[region], vertices[rf])



#: Seeded perturbations of :func:`frame_condition`'s empirical sensitivity.
CONDITION_TRIALS = 8


@dataclass(frozen=True)
class FrameCondition:
    """How well the Sec. 2.1 frame of a region is defined against a coordinate perturbation ``delta``.

    Two analytic margins (how many times ``delta`` the coordinates can move before a discrete
    choice of the frame may flip; the first-order bounds, so conservative) and one measurement:

    - ``sign_margin``: the sign of u is the sign of T = sum t_i^3 (t_i = d_i . u), which the
      perturbation moves by at most sum 3 t_i^2 (delta + |d_i| theta); the margin is their ratio;
    - ``theta``: first-order bound of the rotation of the axes, theta_n + theta_u, with
      theta_n = 4 delta sum_f (|e1| + |e2|) / |sum_f e1 x e2| for the mean normal and
      theta_u = 2 sum |q_i| (delta + |d_i| theta_n) / (lambda_1 - lambda_2) for the principal
      direction (Davis-Kahan; lambda the in-plane moments, infinite when they are equal);
    - ``sensitivity``: the largest change of the frame's mapping over ``CONDITION_TRIALS`` seeded
      uniform perturbations of the region's vertices in [-delta, delta]^3, as a relative radial
      error: max(|dc| / s, |ds| / s, |dR|) (c origin, s unit, R axes; the first two also alone, as
      ``origin_sensitivity`` and ``unit_sensitivity``: a rotation moves no point radially to first
      order, a change of origin or unit does). It catches what the bounds
      do not model: a vertex crossing the plane that splits the region into the two halves of the
      unit length, an eigenvector swap.

    ``gap``: (lambda_1 - lambda_2) / lambda_1, the relative gap of the in-plane principal moments.
    This is our addition (issue 16): the paper does not discuss a symmetric region, where u, its
    sign or the halves are not defined and rounding the file's coordinates moves the frame.
    """

    sign_margin: float
    theta: float
    sensitivity: float
    gap: float
    unit_sensitivity: float = 0.0  # the measured max |ds| / s alone (a radial read error per frame unit)
    origin_sensitivity: float = 0.0  # the measured max |dc| / s alone

    def describe(self) -> str:
        return (f"third-moment sign margin {self.sign_margin:.3g}x the storage rounding, axis rotation "
                f"bound {self.theta:.2g} rad, measured frame sensitivity {self.sensitivity:.2g}, "
                f"in-plane moment gap {self.gap:.2g}")


def frame_condition(vertices: np.ndarray, faces: np.ndarray, region: np.ndarray, delta: float,
                    trials: int = CONDITION_TRIALS, seed: int = 0) -> FrameCondition:
    """:class:`FrameCondition` of :func:`frame_of` on ``region`` under a perturbation of every
    coordinate by up to ``delta`` > 0 (world units). Vectorised but for the ``trials`` frames."""
    if not delta > 0:
        raise ValueError("frame_condition needs a perturbation delta > 0")
    region = np.asarray(region, dtype=np.int64)
    rf = region_faces(faces, region, len(vertices))
    points, tri_points = vertices[region], vertices[rf]
    frame = compute_frame(points, tri_points)
    u, n = frame.axes[0], frame.axes[2]
    e1, e2 = tri_points[:, 1] - tri_points[:, 0], tri_points[:, 2] - tri_points[:, 0]
    total = float(np.linalg.norm(np.cross(e1, e2).sum(axis=0)))
    perim = float((np.linalg.norm(e1, axis=1) + np.linalg.norm(e2, axis=1)).sum())
    theta_n = 4.0 * delta * perim / total
    d = points - frame.origin
    q = d - np.outer(d @ n, n)
    evals = np.linalg.eigvalsh(q.T @ q)
    lam1, lam2 = float(evals[-1]), float(evals[-2])
    dist = np.linalg.norm(d, axis=1)
    d_cov = 2.0 * float((np.linalg.norm(q, axis=1) * (delta + dist * theta_n)).sum())
    theta_u = d_cov / (lam1 - lam2) if lam1 > lam2 else np.inf
    theta = theta_n + theta_u
    t = d @ u
    sign_margin = float(abs(np.sum(t ** 3)) / np.sum(3.0 * t ** 2 * (delta + dist * theta)))
    gap = (lam1 - lam2) / lam1 if lam1 > 0 else 0.0
    rng = np.random.default_rng(seed)
    local = np.full(len(vertices), -1, dtype=np.int64)
    local[region] = np.arange(len(region))
    sens = sens_s = sens_c = 0.0
    for _ in range(trials):
        moved = points + rng.uniform(-delta, delta, size=points.shape)
        try:
            f2 = compute_frame(moved, moved[local[rf]])
        except MeshmarkError:
            sens = sens_s = sens_c = np.inf
            break
        sens_c = max(sens_c, float(np.linalg.norm(f2.origin - frame.origin)) / frame.unit)
        sens_s = max(sens_s, abs(f2.unit - frame.unit) / frame.unit)
        sens = max(sens, sens_c, sens_s, float(np.abs(f2.axes - frame.axes).max()))
    return FrameCondition(sign_margin, float(theta), float(sens), float(gap), float(sens_s), float(sens_c))
