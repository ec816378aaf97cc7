"""Headless, deterministic mesh renderings: a small numpy z-buffer rasteriser.

A fixed orthographic camera, every triangle scan-converted at once (vectorised over the pixel
centres of the triangles' bounding boxes, grouped by box size), the nearest surface kept per pixel
(a z-buffer), supersampling for anti-aliasing. Shading is per-face Lambert from a fixed directional
light in camera space (two-sided: a back face is lit as seen). The same mesh and camera always
give the same bytes (no threads, no GPU; on equal depth the lower face id wins).

Why not matplotlib's ``Poly3DCollection``: it is not faster (measured on the 69k-face Bunny, one
520-pixel panel: 0.41 s against 0.25 s here, 0.72 s with the 2x supersampling the figures use), it
orders faces by their centroid depth (painter's algorithm: wrong where faces overlap in depth),
leaves hairline seams between unoutlined faces and draws inside 3-D axes with fixed margins.

A scalar field (per vertex, interpolated with the barycentric coordinates of each pixel, or per
face) can be drawn as a heat map; it is modulated by the shading so the shape stays readable.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from watermark.mesh import Mesh

#: Light direction in camera coordinates (x right, y up, z towards the viewer): upper left front.
LIGHT = np.array([-0.35, 0.45, 0.82])
AMBIENT, DIFFUSE = 0.18, 0.82
BASE_COLOR = np.array([0.86, 0.84, 0.80])
BACKGROUND = np.array([1.0, 1.0, 1.0])
_PAIR_CHUNK = 1 << 21  # (triangle, pixel) candidates processed per step: bounds memory


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class Camera:
    """Orthographic camera: ``axes`` rows are screen right, screen up and towards the viewer.

    ``center`` is the world point at the image centre and ``half_extent`` the world half-size of
    the image's shorter side. Fit it once on a reference mesh and reuse it for every mesh that
    must be compared pixel for pixel (original, watermarked, attacked).
    """

    axes: np.ndarray
    center: np.ndarray
    half_extent: float

    @classmethod
    def fit(cls, mesh: Mesh, forward=(0.0, 0.0, 1.0), up=(0.0, 1.0, 0.0), azimuth: float = 0.0,
            elevation: float = 0.0, margin: float = 1.04) -> "Camera":
        """A camera looking at ``mesh`` from ``forward`` (the direction towards the viewer),
        turned by ``azimuth`` degrees about ``up`` and raised by ``elevation`` degrees."""
        up = _unit(up)
        z = _unit(np.asarray(forward, dtype=np.float64) - np.dot(forward, up) * up)
        a, e = np.radians(azimuth), np.radians(elevation)
        x0 = np.cross(up, z)
        z = np.cos(a) * z + np.sin(a) * x0  # azimuth about up
        x = np.cross(up, z)
        z = np.cos(e) * z + np.sin(e) * up  # elevation towards up
        y = np.cross(z, x)
        axes = np.stack([_unit(x), _unit(y), _unit(z)])
        p = mesh.vertices @ axes.T
        lo, hi = p.min(axis=0), p.max(axis=0)
        center = ((lo + hi) / 2) @ axes
        half = float(max(hi[0] - lo[0], hi[1] - lo[1]) / 2 * margin)
        return cls(axes, center, half)


def rasterize(vertices: np.ndarray, faces: np.ndarray, camera: Camera, width: int, height: int):
    """Nearest face per pixel: ``(face_id, bary)``; face_id -1 is background, bary (h, w, 3).

    The barycentric coordinates and the depth are affine in the pixel position, so each triangle
    gets nine coefficients; triangles are grouped by the size of their pixel bounding box and each
    group is evaluated on its grid of pixel centres by broadcasting. Two passes: the first keeps
    the largest depth per pixel (``np.maximum.at``), the second the triangles that reach it (the
    lowest face id on a tie) and their barycentric coordinates.
    """
    p = (np.asarray(vertices, dtype=np.float64) - camera.center) @ camera.axes.T
    s = min(width, height) / (2 * camera.half_extent)
    f = np.asarray(faces, dtype=np.int64)
    x, y, z = (p[:, 0] * s + width / 2)[f], (height / 2 - p[:, 1] * s)[f], p[:, 2][f]  # (m, 3) corners
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    ok = np.abs(area) > 1e-12
    a = np.where(ok, area, 1.0)
    # w_k(qx, qy) = A_k qx + B_k qy + C_k for corner k, from the edge opposite to it
    i1, i2 = np.array([1, 2, 0]), np.array([2, 0, 1])
    A = (y[:, i1] - y[:, i2]) / a[:, None]
    B = (x[:, i2] - x[:, i1]) / a[:, None]
    C = (x[:, i1] * y[:, i2] - x[:, i2] * y[:, i1]) / a[:, None]
    # pixel centres at i + 0.5: the candidate columns are ceil(min - 0.5) ... floor(max - 0.5)
    cx0 = np.clip(np.ceil(x.min(axis=1) - 0.5), 0, width).astype(np.int64)
    cx1 = np.clip(np.floor(x.max(axis=1) - 0.5), -1, width - 1).astype(np.int64)
    cy0 = np.clip(np.ceil(y.min(axis=1) - 0.5), 0, height).astype(np.int64)
    cy1 = np.clip(np.floor(y.max(axis=1) - 0.5), -1, height - 1).astype(np.int64)
    bw, bh = cx1 - cx0 + 1, cy1 - cy0 + 1
    live = np.flatnonzero(ok & (bw > 0) & (bh > 0))
    size_key = bw[live] * (height + 1) + bh[live]
    order = np.argsort(size_key, kind="stable")
    keys, starts = np.unique(size_key[order], return_index=True)
    groups = np.split(live[order], starts[1:])

    def candidates():
        for key, tri in zip(keys, groups):
            gw, gh = int(key // (height + 1)), int(key % (height + 1))
            for lo in range(0, len(tri), max(1, _PAIR_CHUNK // (gw * gh))):
                t = tri[lo:lo + max(1, _PAIR_CHUNK // (gw * gh))]
                dx, dy = np.meshgrid(np.arange(gw), np.arange(gh))
                px = cx0[t, None] + dx.ravel()[None, :]
                py = cy0[t, None] + dy.ravel()[None, :]
                qx, qy = px + 0.5, py + 0.5
                w = A[t, :, None] * qx[:, None, :] + B[t, :, None] * qy[:, None, :] + C[t, :, None]
                inside = (w >= 0).all(axis=1)  # (T, K)
                ti, ki = np.nonzero(inside)
                bary = w[ti, :, ki]
                depth = np.einsum("ij,ij->i", bary, z[t[ti]])
                yield t[ti], py[ti, ki] * width + px[ti, ki], bary, depth

    n = width * height
    zbuf = np.full(n, -np.inf)
    for _, pix, _, depth in candidates():
        np.maximum.at(zbuf, pix, depth)
    fbuf = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    won = []
    for tri, pix, bary, depth in candidates():
        w = depth == zbuf[pix]
        won.append((tri[w], pix[w], bary[w]))
        np.minimum.at(fbuf, pix[w], tri[w])
    bbuf = np.zeros((n, 3))
    for tri, pix, bary in won:
        w = tri == fbuf[pix]
        bbuf[pix[w]] = bary[w]
    fbuf[fbuf == np.iinfo(np.int64).max] = -1
    return fbuf.reshape(height, width), bbuf.reshape(height, width, 3)


def shading(vertices: np.ndarray, faces: np.ndarray, camera: Camera) -> np.ndarray:
    """Per-face Lambert intensity in [AMBIENT, 1] from the fixed light, two-sided."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]) @ camera.axes.T
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
    n[n[:, 2] < 0] *= -1  # two-sided: a face seen from behind is lit like its front
    return AMBIENT + DIFFUSE * np.clip(n @ _unit(LIGHT), 0.0, 1.0)


@dataclass(frozen=True)
class Raster:
    """A mesh rasterised once (``raster``); ``Raster.image`` colours it any number of ways."""

    faces: np.ndarray  # the mesh's faces
    face_id: np.ndarray  # (h*ss, w*ss) nearest face per pixel, -1 for the background
    bary: np.ndarray  # (h*ss, w*ss, 3) barycentric coordinates in that face
    light: np.ndarray  # (m,) per-face Lambert intensity
    supersample: int

    def image(self, vertex_scalars: np.ndarray | None = None, face_scalars: np.ndarray | None = None,
              cmap: str = "inferno", vmin: float | None = None, vmax: float | None = None,
              base_color=BASE_COLOR) -> np.ndarray:
        """An (height, width, 3) uint8 RGB image.

        Plain: per-face Lambert shading of ``base_color``. With ``vertex_scalars`` (interpolated per
        pixel) or ``face_scalars``: the colormap ``cmap`` over [vmin, vmax] (default: the data's
        range), times the shading.
        """
        fid, ss = self.face_id, self.supersample
        hit = fid >= 0
        img = np.empty(fid.shape + (3,))
        img[:] = BACKGROUND
        light = self.light[fid[hit]][:, None]
        if vertex_scalars is None and face_scalars is None:
            img[hit] = light * np.asarray(base_color)
        else:
            import matplotlib

            if vertex_scalars is not None:
                data = np.asarray(vertex_scalars, dtype=np.float64)
                val = np.einsum("ij,ij->i", self.bary[hit], data[self.faces[fid[hit]]])
            else:
                data = np.asarray(face_scalars, dtype=np.float64)
                val = data[fid[hit]]
            lo = float(np.min(data)) if vmin is None else float(vmin)
            hi = float(np.max(data)) if vmax is None else float(vmax)
            t = np.clip((val - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(val)
            img[hit] = matplotlib.colormaps[cmap](t)[:, :3] * (0.35 + 0.65 * light)
        if ss > 1:
            h, w = fid.shape[0] // ss, fid.shape[1] // ss
            img = img.reshape(h, ss, w, ss, 3).mean(axis=(1, 3))
        return np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)


def raster(mesh: Mesh, camera: Camera, width: int = 480, height: int = 480, supersample: int = 2) -> Raster:
    """Rasterise ``mesh`` once at ``supersample`` times the size; colour it with ``Raster.image``."""
    ss = int(supersample)
    fid, bary = rasterize(mesh.vertices, mesh.faces, camera, width * ss, height * ss)
    return Raster(mesh.faces, fid, bary, shading(mesh.vertices, mesh.faces, camera), ss)


def render(mesh: Mesh, camera: Camera, width: int = 480, height: int = 480, supersample: int = 2,
           **colour) -> np.ndarray:
    """An (height, width, 3) uint8 RGB image of ``mesh`` seen by ``camera`` (``Raster.image``'s options)."""
    return raster(mesh, camera, width, height, supersample).image(**colour)


# -- shared by ``meshmark paper`` and ``meshmark leaderboard`` ---------------------------------------
#: Fixed camera per model (looked up by a part of the file name): direction towards the viewer, up.
VIEWS = {
    "spot": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "cow": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "bunny": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
}
HEAT_CMAP = "YlOrRd"


def camera_for(mesh: Mesh, model: str) -> Camera:
    """The fixed view of ``model`` (:data:`VIEWS`, by a part of its name; else from +z, y up)."""
    low = str(model).lower()
    forward, up = next((v for k, v in VIEWS.items() if k in low), ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)))
    return Camera.fit(mesh, forward=forward, up=up)


def heat_scale(values) -> float:
    """Upper end of a shared heat-map scale: the 99.5th percentile of all values (1 when empty or 0)."""
    v = np.concatenate([np.ravel(x) for x in values if x is not None and len(x)]) if len(values) else np.empty(0)
    top = float(np.percentile(v, 99.5)) if len(v) else 1.0
    return top if top > 0 else 1.0


def msdm2_local(reference: Mesh, other: Mesh) -> tuple[np.ndarray, float]:
    """MSDM2 local map on ``other`` (per vertex) and the global MSDM2 (``bench.metrics.msdm2``)."""
    from bench.metrics.msdm2 import msdm2

    d = msdm2(other.vertices, other.faces, reference.vertices, reference.faces)
    return d["local_x"], float(d["msdm2"])
