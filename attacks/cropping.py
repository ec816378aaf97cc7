"""Cropping: keep the part of the mesh on one side of a plane."""
from __future__ import annotations

import numpy as np

from watermark.errors import MeshmarkError
from watermark.mesh import Mesh
from watermark.mesh_arrays import drop_unreferenced
from watermark.params import Param

from ._common import AXIS_DOC, check_direction, unit_direction
from .registry import attack


def _check_crop(p: dict, where: str) -> dict:
    return {**p, "axis": check_direction(p["axis"], f"{where}: parameter 'axis'")}


@attack(
    "crop",
    params=(
        Param("keep", "float", 0.9, "share of the vertices on the kept side of the plane", unit="fraction",
              low=0.0, low_open=True, high=1.0),
        Param("axis", "any", "random", f"normal d of the cutting plane: {AXIS_DOC}; the side with the "
              "smallest <v, d> is kept"),
    ),
    family="cropping",
    random=True,
    check=_check_crop,
)
def crop(mesh: Mesh, rng, keep, axis) -> Mesh:
    """Cropping: keep the share ``keep`` of the vertices on one side of a plane.

    The plane is normal to the unit direction d (``axis``): the k = round(keep · n)
    vertices with the smallest <v, d> are kept (ties by vertex index), i.e. the plane sits at
    the keep-quantile of the vertices along d; a face is kept when all three of its vertices are;
    vertices no kept face uses are dropped, so the result has at most k vertices (fewer by those
    kept vertices whose every face crosses the plane). ``axis='x'`` keeps the low-x part, [-1, 0, 0]
    the high-x part; ``'random'`` draws d uniformly on the sphere from the seed. Wang 2010 lists
    cropping without a definition (*unverified*, not in the MEPP code).
    """
    d = unit_direction(axis, rng)
    k = int(round(keep * mesh.n_vertices))
    kept = np.zeros(mesh.n_vertices, dtype=bool)
    kept[np.argsort(mesh.vertices @ d, kind="stable")[:k]] = True
    faces = mesh.faces[kept[mesh.faces].all(axis=1)]
    if len(faces) == 0:
        raise MeshmarkError(f"attack crop: keep = {keep} leaves no face of {mesh.name}")
    v, f = drop_unreferenced(mesh.vertices, faces)
    return Mesh(v, f, mesh.name)
