"""Per-vertex scalar maps (MSDM2 local values, displacement) written as a coloured PLY.

Binary little-endian PLY: double x, y, z, a float scalar property and uchar red, green, blue from
a matplotlib colour map, so MeshLab/ParaView/Blender show where a watermark is visible. Written
atomically (temporary file + rename). Hand-written because trimesh's PLY export cannot attach a
named float scalar beside the colours in a stable way.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from watermark.mesh import Mesh

from bench.sweep.results import atomic_write


def scalar_colors(values: np.ndarray, cmap: str = "viridis", vmax: float | None = None) -> np.ndarray:
    import matplotlib

    v = np.asarray(values, dtype=np.float64)
    top = float(np.nanmax(v)) if vmax is None else vmax
    t = np.clip(v / top, 0, 1) if top > 0 else np.zeros_like(v)
    rgba = matplotlib.colormaps[cmap](t)
    return (rgba[:, :3] * 255 + 0.5).astype(np.uint8)


def write_scalar_ply(mesh: Mesh, values: np.ndarray, path: str | os.PathLike, name: str = "quality",
                     cmap: str = "viridis") -> Path:
    values = np.asarray(values, dtype=np.float32)
    if values.shape != (mesh.n_vertices,):
        raise ValueError(f"{len(values)} values for {mesh.n_vertices} vertices")
    rgb = scalar_colors(values, cmap)
    vert = np.empty(mesh.n_vertices, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), (name, "<f4"),
                                            ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    vert["x"], vert["y"], vert["z"] = mesh.vertices.T
    vert[name] = values
    vert["red"], vert["green"], vert["blue"] = rgb.T
    face = np.empty(mesh.n_faces, dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"] = 3
    face["i"] = mesh.faces
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {mesh.n_vertices}\nproperty double x\nproperty double y\nproperty double z\n"
        f"property float {name}\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {mesh.n_faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    return atomic_write(path, header.encode("ascii") + vert.tobytes() + face.tobytes())
