"""Mesh <-> pymeshlab.MeshSet, and running one pymeshlab filter on a Mesh.

pymeshlab is pinned (2025.7.post1): its filter and parameter names change between releases.
"""
from __future__ import annotations

import numpy as np

from watermark.errors import MeshError
from watermark.mesh import Mesh
from watermark.mesh_arrays import drop_unreferenced


def to_meshset(mesh: Mesh):
    """A new ``pymeshlab.MeshSet`` holding a copy of ``mesh`` as its current mesh."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=mesh.vertices, face_matrix=mesh.faces), mesh.name)
    return ms


def from_meshset(ms, name: str) -> Mesh:
    """The current mesh of ``ms`` as a :class:`Mesh` (unreferenced vertices dropped)."""
    m = ms.current_mesh()
    v = np.asarray(m.vertex_matrix(), dtype=np.float64)
    f = np.asarray(m.face_matrix(), dtype=np.int64)
    v, f = drop_unreferenced(v, f)
    return Mesh(v, f, name)


def run_filter(mesh: Mesh, filter_name: str, **params) -> Mesh:
    """Apply pymeshlab filter ``filter_name`` with ``params`` to a copy of ``mesh``.

    A filter that refuses the mesh (the subdivision filters need an edge-manifold mesh) raises
    MeshError (a MeshmarkError) with pymeshlab's reason, not pymeshlab's own exception type.
    """
    import pymeshlab

    ms = to_meshset(mesh)
    try:
        ms.apply_filter(filter_name, **params)
    except pymeshlab.PyMeshLabException as exc:
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        reason = lines[-1].removeprefix("Details:").strip() if lines else "no reason given"
        raise MeshError(f"pymeshlab filter {filter_name} refused mesh {mesh.name}: {reason}") from None
    return from_meshset(ms, mesh.name)
