"""Triangle arrays checked and repaired: the plain functions under ``watermark.mesh``'s loading.

``validate_arrays`` refuses arrays that are no mesh; ``clean_arrays`` (loading for embedding) and
``as_given_arrays`` (loading for metrics) validate and, for the first, repair (``docs/reliability.md``);
``merge_coincident_vertices`` and ``drop_unreferenced`` are the repairs; ``cross_rows`` and
``unit_rows`` the row-wise vector helpers the mesh properties use. Every function takes and returns
numpy arrays, never a ``Mesh``.
"""
from __future__ import annotations

import numpy as np

from .errors import MeshError
from .mesh_formats import plural


#: Coordinates beyond this magnitude are refused on load: squared distances would overflow float64.
MAX_ABS_COORDINATE = 1e150


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (n, 3) arrays with ``np.cross``'s arithmetic (c0 = a1 b2 - a2 b1,
    ...; the same bits), without its copies."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    np.subtract(a1 * b2, a2 * b1, out=out[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=out[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=out[:, 2])
    return out


def unit_rows(s: np.ndarray) -> np.ndarray:
    """Each row divided by its length; a zero row stays zero (never NaN)."""
    n = np.linalg.norm(s, axis=1, keepdims=True)
    return np.divide(s, n, out=np.zeros_like(s), where=n > 0)


def validate_arrays(vertices: np.ndarray, faces: np.ndarray, where: str = "mesh") -> None:
    """Raise :class:`MeshError` naming ``where`` and the problem when the arrays are no mesh."""
    _check_shapes(vertices, faces, where)
    if len(vertices) == 0:
        raise MeshError(f"{where}: the mesh has no vertices")
    if len(faces) == 0:
        raise MeshError(f"{where}: the mesh has no faces (a point cloud is not a mesh)")
    if not np.isfinite(vertices).all():
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise MeshError(f"{where}: {bad} vertices have NaN or infinite coordinates")
    _check_index_range(faces, len(vertices), where)


def _check_shapes(vertices: np.ndarray, faces: np.ndarray, where: str) -> None:
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise MeshError(f"{where}: vertices must have shape (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(f"{where}: faces must be triangles, shape (m, 3), got {faces.shape}")


def _checked_arrays(vertices, faces, where: str) -> tuple[np.ndarray, np.ndarray]:
    """float64 vertices and int64 faces of the right shapes, at least one face, every index in range."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    _check_shapes(vertices, faces, where)
    if len(faces) == 0:
        raise MeshError(f"{where}: the mesh has no faces (a point cloud is not a mesh)")
    _check_index_range(faces, len(vertices), where)
    return vertices, faces


def _check_magnitude(vertices: np.ndarray, where: str) -> None:
    big = float(np.abs(vertices).max())
    if big > MAX_ABS_COORDINATE:
        raise MeshError(f"{where}: coordinates up to {big:.3g} exceed {MAX_ABS_COORDINATE:g} "
                        f"(squared distances would overflow)")


def repeated_corner(faces: np.ndarray) -> np.ndarray:
    """Per face: True when two of its three corners are the same vertex (no triangle)."""
    return (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])


def _check_index_range(faces: np.ndarray, n_vertices: int, where: str) -> None:
    if faces.min() < 0 or faces.max() >= n_vertices:
        raise MeshError(f"{where}: face index out of range (min {faces.min()}, max {faces.max()}, "
                        f"{n_vertices} vertices)")


def clean_arrays(vertices: np.ndarray, faces: np.ndarray, where: str = "mesh", repairs: list | None = None):
    """Validate and repair triangle arrays; return (vertices, faces).

    Drops unreferenced vertices, merges exactly duplicate vertices (the first occurrence's order
    is kept, so a clean file keeps its vertex ids), drops faces with a repeated corner and
    duplicate faces (same corners, any order), then vertices left unused. Each repair made is
    appended to ``repairs`` as one sentence. Raises :class:`MeshError` (naming ``where``) for
    arrays of the wrong shape, no faces, face indices out of range, NaN/inf or overflowing
    coordinates on a used vertex, or nothing left after the repairs.
    """
    log = repairs if repairs is not None else []
    vertices, faces = _checked_arrays(vertices, faces, where)
    # 1. vertices no face uses (whatever their coordinates)
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    if not used.all():
        finite = np.isfinite(vertices).all(axis=1)
        n_bad = int((~used & ~finite).sum())
        vertices, faces = _drop_unused(vertices, faces, used)
        log.append(f"dropped {plural(int((~used).sum()), 'vertex', 'vertices')} that no face uses"
                   + (f" ({n_bad} with NaN/inf coordinates)" if n_bad else ""))
    # 2. coordinates a face uses must be finite and not overflow when squared
    if not np.isfinite(vertices).all():
        bad = np.flatnonzero(~np.isfinite(vertices).all(axis=1))
        raise MeshError(f"{where}: NaN or infinite coordinates on {plural(len(bad), 'vertex', 'vertices')} "
                        f"used by faces (first: {vertices[bad[0]].tolist()})")
    _check_magnitude(vertices, where)
    # 3. merge vertices with identical coordinates (keep the first occurrence's order)
    vertices, faces, n_merged = merge_coincident_vertices(vertices, faces)
    if n_merged:
        log.append(f"merged {plural(n_merged, 'vertex', 'vertices')} into an earlier "
                   f"vertex with the same coordinates")
    # 4. faces with a repeated corner (not triangles; merging can create them)
    repeated = repeated_corner(faces)
    n_dropped = 0
    if repeated.any():
        faces = faces[~repeated]
        n_dropped += int(repeated.sum())
        log.append(f"dropped {plural(int(repeated.sum()), 'degenerate face')} with a repeated corner")
    # 5. duplicate faces: the same three corners as an earlier face, in any order or orientation
    if len(faces):
        _, first_idx = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
        if len(first_idx) < len(faces):
            keep = np.zeros(len(faces), dtype=bool)
            keep[first_idx] = True
            log.append(f"dropped {plural(len(faces) - len(first_idx), 'duplicate face')} (the same corners "
                       f"as an earlier face)")
            n_dropped += len(faces) - len(first_idx)
            faces = faces[keep]
    if len(faces) == 0:
        raise MeshError(f"{where}: no faces left after dropping {n_dropped} degenerate or duplicate faces")
    # 6. vertices the dropped faces leave unused
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    if not used.all():
        log.append(f"dropped {plural(int((~used).sum()), 'vertex', 'vertices')} left unused by the "
                   f"dropped faces")
        vertices, faces = _drop_unused(vertices, faces, used)
    return vertices, faces


def as_given_arrays(vertices: np.ndarray, faces: np.ndarray, where: str = "mesh",
                    merge_coincident: bool = False, repairs: list | None = None):
    """Validate triangle arrays without repairing them; return (vertices, faces).

    The counterpart of :func:`clean_arrays` for metrics: nothing is merged or dropped but vertices
    with NaN/inf coordinates that no face uses (with ``merge_coincident``, for STL, exactly
    coincident vertices are merged, keeping the first occurrence's order); each change is logged
    in ``repairs``. Raises :class:`MeshError` naming ``where`` for arrays of the wrong shape, no
    faces, indices out of range, NaN/inf or overflowing coordinates on a used vertex, and faces
    that all have a repeated corner (no surface).
    """
    log = repairs if repairs is not None else []
    vertices, faces = _checked_arrays(vertices, faces, where)
    if not np.isfinite(vertices).all():
        used = np.zeros(len(vertices), dtype=bool)
        used[faces.ravel()] = True
        finite = np.isfinite(vertices).all(axis=1)
        bad = np.flatnonzero(~finite & used)
        if len(bad):
            raise MeshError(f"{where}: NaN or infinite coordinates on {plural(len(bad), 'vertex', 'vertices')} "
                            f"used by faces (first: {vertices[bad[0]].tolist()})")
        # unusable and unused: the only vertices the metric loading drops
        vertices, faces = _drop_unused(vertices, faces, finite)
        log.append(f"dropped {plural(int((~finite).sum()), 'vertex', 'vertices')} with NaN/inf "
                   f"coordinates that no face uses")
    rep = repeated_corner(faces)
    if rep.all():  # the repairing loader refuses this too: keep its message
        raise MeshError(f"{where}: no faces left after dropping {len(faces)} degenerate or duplicate faces "
                        f"(every face has a repeated corner: no surface to measure)")
    _check_magnitude(vertices, where)
    if merge_coincident:
        vertices, faces, n_merged = merge_coincident_vertices(vertices, faces)
        if n_merged:
            log.append(f"merged {plural(n_merged, 'coincident STL corner')} "
                       f"(an STL stores each triangle's corners separately)")
    return vertices, faces


def merge_coincident_vertices(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Vertices with exactly the same coordinates merged into the first of them (the others keep
    their order); faces re-indexed. Returns (vertices, faces, how many vertices were merged)."""
    uniq, inverse = np.unique(vertices, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    if len(uniq) == len(vertices):
        return vertices, faces, 0
    first = np.full(len(uniq), len(vertices), dtype=np.int64)
    np.minimum.at(first, inverse, np.arange(len(vertices)))
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return uniq[order], rank[inverse[faces]], len(vertices) - len(uniq)


def _drop_unused(vertices: np.ndarray, faces: np.ndarray, used: np.ndarray):
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces]


def drop_unreferenced(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove vertices that no face uses, renumbering the faces (order of the rest kept)."""
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    return (vertices, faces) if used.all() else _drop_unused(vertices, faces, used)
