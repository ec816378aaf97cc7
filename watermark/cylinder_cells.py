"""The cylindrical cells of a canonical pose and their volume moments (Wang et al. 2011, R3-R5).

Cylindrical coordinates about the principal axis cut into ``n_theta`` sectors and ``n_z`` slices;
each face gives its tetrahedron volume to the cells around it (``assign``), each vertex has a cell
and a deformation-mask weight. ``watermark.wang2011`` documents the readings.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .volume_moments import triple_product, volume_moments

Z_RANGES = ("extent", "moments", "fixed")


@dataclass
class Cells:
    """The cylindrical cells of a pose (R3)."""

    n_theta: int
    n_z: int
    lo: float                # z range of the cells [lo, lo + width] (``z_bounds``); beyond it, the end slices
    width: float
    assign: str              # soft: bilinear weights of the face centroid about the cell centres;
                             # centroid: all to its centroid's cell; corners: 1/3 to each corner's cell
    vertex_cell: np.ndarray  # (n,) cell each vertex lies in
    corner_cell: np.ndarray  # (m, 3) cell of each face's corners
    mask: np.ndarray         # (n,) mask weight of each vertex in its cell (R5)
    samples: tuple = (np.array([1 / 3]), np.array([1 / 3]))  # (a, b): face points c0 + a e1 + b e2 (soft)

    @property
    def n_cells(self) -> int:
        return self.n_theta * self.n_z

    def locate(self, p: np.ndarray):
        """Cell of each point and its fractional position (f_theta, f_z) in [0, 1] in that cell."""
        t = (np.arctan2(p[:, 1], p[:, 0]) + np.pi) / (2 * np.pi) * self.n_theta
        s = (p[:, 2] - self.lo) / self.width * self.n_z
        ct = np.floor(t).astype(np.int64)
        cz = np.floor(s).astype(np.int64)
        ft, fz = t - ct, s - cz
        ct %= self.n_theta
        # beyond the z range a point belongs to the end slice, at its outer border (f_z = 0 or 1)
        fz = np.where(cz >= self.n_z, 1.0, np.where(cz < 0, 0.0, fz))
        cz = np.clip(cz, 0, self.n_z - 1)
        return cz * self.n_theta + ct, ft, np.clip(fz, 0.0, 1.0)

    def assignment(self, corners: np.ndarray, f_idx: np.ndarray | None = None):
        """(k, j) cells and weights that faces with corner positions ``corners`` (k, 3, 3) give
        their moment to; computed from the current positions (a moved centroid moves its weights)."""
        if self.assign == "corners":
            cc = self.corner_cell if f_idx is None else self.corner_cell[f_idx]
            return cc, np.full(cc.shape, 1.0 / 3.0)
        if self.assign == "centroid":
            return self.locate(corners.mean(axis=1))[0][:, None], np.ones((len(corners), 1))
        idx, wgt = self._bilinear(self._sample_points(corners))
        k, n_s = len(corners), len(self.samples[0])
        return idx.reshape(k, 4 * n_s), wgt.reshape(k, 4 * n_s) / n_s

    def add_totals(self, out: np.ndarray, corners: np.ndarray, face_value: np.ndarray,
                   f_idx: np.ndarray | None = None) -> np.ndarray:
        """``out`` (n_cells,) plus every face's ``face_value`` spread over the cells as
        :meth:`assignment` spreads it (``f_idx`` as there), each weight x value added to ``out`` in
        turn: ``np.bincount`` of the assignment's cells bit for bit when ``out`` starts at zero,
        and two calls on one ``out`` add as one ``bincount`` of both lists concatenated. The soft
        assignment runs compiled (``watermark.cylinder_kernels``), without the (points, 4)
        temporaries; the others through numpy."""
        if self.assign != "soft":
            idx, wgt = self.assignment(corners, f_idx)
            np.add.at(out, idx.ravel(), (wgt * face_value[:, None]).ravel())  # in order, as bincount adds
            return out
        from .cylinder_kernels import soft_accumulate

        g = self._sample_points(corners)
        soft_accumulate(out, np.arctan2(g[:, 1], g[:, 0]), np.ascontiguousarray(g[:, 2]),
                        np.ascontiguousarray(face_value, dtype=np.float64), len(self.samples[0]),
                        self.n_theta, self.n_z, float(self.lo), float(self.width))
        return out

    def _sample_points(self, corners: np.ndarray) -> np.ndarray:
        """(k n_s, 3) the sample points of faces with corner positions ``corners``, face by face."""
        a, b = self.samples
        c0 = corners[:, 0]
        return (c0[:, None, :] + a[None, :, None] * (corners[:, 1] - c0)[:, None, :]
                + b[None, :, None] * (corners[:, 2] - c0)[:, None, :]).reshape(-1, 3)

    def _bilinear(self, g: np.ndarray):
        """The 4 cells around each point and its bilinear weights about their centres."""
        nt, nz = self.n_theta, self.n_z
        t = (np.arctan2(g[:, 1], g[:, 0]) + np.pi) / (2 * np.pi) * nt - 0.5
        s = np.clip((g[:, 2] - self.lo) / self.width * nz - 0.5, 0.0, nz - 1.0)
        t0, s0 = np.floor(t), np.minimum(np.floor(s), max(nz - 2, 0))
        a, b = t - t0, s - s0
        t0 = t0.astype(np.int64) % nt
        s0 = s0.astype(np.int64)
        t1, s1 = (t0 + 1) % nt, np.minimum(s0 + 1, nz - 1)
        b = np.where(s1 == s0, 0.0, b)
        idx = np.stack([s0 * nt + t0, s0 * nt + t1, s1 * nt + t0, s1 * nt + t1], axis=1)
        return idx, np.stack([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b], axis=1)


def face_samples(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Centroids of the 4^level triangles of the regular subdivision of a face, as (a, b) with
    point = c0 + a (c1 - c0) + b (c2 - c0): the face is split as midpoint subdivision splits it, so
    a face and its 4 midpoint children share their sample points one level apart."""
    n = 2 ** level
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    up = i + j <= n - 1
    down = i + j <= n - 2
    a = np.r_[(i[up] + 1 / 3) / n, (i[down] + 2 / 3) / n]
    b = np.r_[(j[up] + 1 / 3) / n, (j[down] + 2 / 3) / n]
    return a, b


def z_bounds(u: np.ndarray, faces: np.ndarray, z_range: str = "extent", z_sigmas: float = 2.5,
             z_half: float = 1.0) -> tuple[float, float]:
    """The z range the slices span, on canonical coordinates ``u`` (R3; a reading, not published).

    ``extent``: the lowest to the highest vertex along the axis. Two vertices decide it, and
    smoothing or an approximating subdivision pulls them in more than the volume shrinks, so
    every slice border moves. ``moments``: the centre of mass along the axis +- ``z_sigmas``
    sigma_z, sigma_z^2 the second-order moment along the axis over the volume (a moment of the
    whole solid, as stable as the pose). ``fixed``: +- ``z_half`` normalised units. A point beyond
    the range belongs to the end slice (``Cells.locate``, ``Cells._bilinear``)."""
    if z_range == "extent":
        z = u[:, 2]
        return float(z.min()), float(z.max())
    if z_range == "fixed":
        return -float(z_half), float(z_half)
    if z_range != "moments":
        raise ValueError(f"z_range must be one of {Z_RANGES}, not {z_range!r}")
    vol, m1, m2 = volume_moments(u, faces)
    c = m1[2] / vol
    sigma = float(np.sqrt(max(m2[2, 2] / vol - c * c, 0.0)))
    return float(c - z_sigmas * sigma), float(c + z_sigmas * sigma)


def cut_cells(u: np.ndarray, faces: np.ndarray, n_theta: int, n_z: int, mask: str, assign: str,
              quadrature: int = 0, z_range: str = "extent", z_sigmas: float = 2.5, z_half: float = 1.0) -> Cells:
    """R3 on canonical coordinates ``u``: the grid over ``z_bounds``, each vertex's cell and mask
    weight (R5)."""
    lo, hi = z_bounds(u, faces, z_range, z_sigmas, z_half)
    cells = Cells(n_theta, n_z, lo, (hi - lo) or 1.0, assign, np.zeros(0, np.int64), np.zeros((0, 3), np.int64),
                  np.zeros(0))
    vc, ft, fz = cells.locate(u)
    cells.vertex_cell = vc
    cells.corner_cell = vc[faces]
    if mask == "sine":
        wz = np.sin(np.pi * fz)
        if z_range != "extent":
            # the outer half of an end slice, and whatever lies beyond the range, is not a border
            # with another cell: the mask stays 1 there, so the clamped tips can move (under
            # ``extent`` the outer border is the model's own tip and the mask tapers to it as before)
            end = (((vc // n_theta) == n_z - 1) & (fz >= 0.5)) | (((vc // n_theta) == 0) & (fz <= 0.5))
            wz = np.where(end, 1.0, wz)
        cells.mask = np.sin(np.pi * ft) * wz
    else:
        cells.mask = np.ones(len(u))
    cells.samples = face_samples(quadrature)
    return cells


def cell_moments(u: np.ndarray, faces: np.ndarray, cells: Cells, sign: float) -> np.ndarray:
    """(n_cells,) zero-order moment of every cell: signed tetrahedron volumes of its faces (R4)."""
    corners = u[faces]
    vol = sign * triple_product(corners[:, 0], corners[:, 1], corners[:, 2]) / 6.0
    return cells.add_totals(np.zeros(cells.n_cells), corners, vol)
