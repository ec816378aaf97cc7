"""The ``Mesh`` value: a triangle mesh as two arrays, with loading and saving (the file formats
themselves are ``watermark.mesh_formats``, the array checks and repairs ``watermark.mesh_arrays``).

``vertices`` is float64 (n, 3), ``faces`` is int64 (m, 3). Derived properties (face normals,
areas, vertex adjacency) are computed on first use and cached; a ``Mesh`` is never mutated in
place, attacks and methods return new ones.
"""
from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .errors import MeshError
from .mesh_arrays import as_given_arrays, clean_arrays, cross_rows, unit_rows, validate_arrays
from .mesh_formats import plural, ply_bytes, read_obj, read_off, read_ply, read_stl, warn_if_float32_rounds, write_text_mesh

#: Built-in model names -> file names inside the installed pymeshlab wheel.
BUILTIN_MODELS = {
    "pymeshlab:bunny": "bunny.obj",
    "pymeshlab:cow": "cow.obj",
    "pymeshlab:bone": "bone.ply",
    "pymeshlab:airplane": "airplane.obj",
}

SUPPORTED_SUFFIXES = (".ply", ".obj", ".off", ".stl")


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh. ``name`` is informative only (file stem or built-in name)."""

    vertices: np.ndarray
    faces: np.ndarray
    name: str = field(default="mesh")

    def __post_init__(self):
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        f = np.ascontiguousarray(self.faces, dtype=np.int64)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        validate_arrays(v, f, where=self.name)
        v.setflags(write=False)
        f.setflags(write=False)

    def __reduce__(self):
        # pickled (sent to a worker) as its arrays and name: the cached derived properties stay behind
        return (Mesh, (self.vertices, self.faces, self.name))

    # -- basic sizes -------------------------------------------------------------------------
    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def with_vertices(self, vertices: np.ndarray) -> "Mesh":
        """Same connectivity, new positions."""
        return Mesh(vertices, self.faces, self.name)

    # -- derived geometry (cached) -----------------------------------------------------------
    @functools.cached_property
    def face_cross(self) -> np.ndarray:
        """(m, 3) cross products (p1 - p0) x (p2 - p0): twice the area times the unit normal."""
        v, f = self.vertices, self.faces
        p0 = v[f[:, 0]]
        return cross_rows(v[f[:, 1]] - p0, v[f[:, 2]] - p0)

    @functools.cached_property
    def face_areas(self) -> np.ndarray:
        return 0.5 * np.linalg.norm(self.face_cross, axis=1)

    @functools.cached_property
    def face_normals(self) -> np.ndarray:
        """Unit face normals; a degenerate face gets the zero vector (never NaN)."""
        return unit_rows(self.face_cross)

    @functools.cached_property
    def bounds(self) -> np.ndarray:
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @functools.cached_property
    def bbox_diagonal(self) -> float:
        return float(np.linalg.norm(self.bounds[1] - self.bounds[0]))

    @functools.cached_property
    def _edge_keys(self) -> tuple[np.ndarray, np.ndarray]:
        """Sorted unique keys ``lo * n + hi`` of the undirected face edges and each key's face count.

        One 1-D int64 sort instead of ``np.unique(axis=0)`` on (3m, 2) rows (which sorts a
        structured view, about 30x slower); the order is the same, lexicographic in (lo, hi).
        """
        f = self.faces
        a = f.ravel()
        b = f[:, [1, 2, 0]].ravel()
        keys = np.minimum(a, b) * self.n_vertices + np.maximum(a, b)
        return np.unique(keys, return_counts=True)

    @functools.cached_property
    def edges_unique(self) -> np.ndarray:
        """(e, 2) sorted unique undirected edges."""
        keys = self._edge_keys[0]
        n = self.n_vertices
        return np.stack([keys // n, keys % n], axis=1)

    @functools.cached_property
    def vertex_adjacency(self) -> sp.csr_matrix:
        """(n, n) symmetric 0/1 adjacency of the edge graph (no diagonal)."""
        e = self.edges_unique
        n = self.n_vertices
        data = np.ones(2 * len(e), dtype=np.int8)
        # (hi, lo) pairs first: coo->csr keeps input order within a row, so every row comes out with
        # its columns ascending (lower neighbours, then higher) and sum_duplicates has nothing to sort
        a = sp.csr_matrix((data, (np.r_[e[:, 1], e[:, 0]], np.r_[e[:, 0], e[:, 1]])), shape=(n, n))
        a.sum_duplicates()
        a.data[:] = 1
        return a

    @functools.cached_property
    def vertex_face_incidence(self) -> sp.csr_matrix:
        """(n, m) 0/1 matrix: entry (i, f) is 1 when vertex i is a corner of face f."""
        m = self.n_faces
        rows = self.faces.ravel()
        cols = np.repeat(np.arange(m), 3)
        a = sp.csr_matrix((np.ones(3 * m, dtype=np.int8), (rows, cols)), shape=(self.n_vertices, m))
        a.sum_duplicates()
        a.data[:] = 1
        return a

    @functools.cached_property
    def boundary_vertices(self) -> np.ndarray:
        """Boolean (n,) mask of vertices on a boundary edge (an edge used by one face only)."""
        keys, counts = self._edge_keys
        once = keys[counts == 1]
        mask = np.zeros(self.n_vertices, dtype=bool)
        mask[once // self.n_vertices] = True
        mask[once % self.n_vertices] = True
        return mask

    @functools.cached_property
    def sha256(self) -> str:
        """Fingerprint of the exact geometry and connectivity (float64 and int64 bytes)."""
        import hashlib

        h = hashlib.sha256()
        h.update(np.int64([self.n_vertices, self.n_faces]).tobytes())
        # the C-contiguous arrays' own buffers: the bytes of tobytes() without copying them
        h.update(memoryview(np.ascontiguousarray(self.vertices)).cast("B"))
        h.update(memoryview(np.ascontiguousarray(self.faces)).cast("B"))
        return h.hexdigest()

    def to_trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices.copy(), self.faces.copy(), process=False)


def builtin_model_path(name: str) -> Path:
    """Path of a built-in sample mesh (``pymeshlab:bunny`` ...) inside the pymeshlab wheel."""
    if name not in BUILTIN_MODELS:
        raise MeshError(f"unknown built-in model {name!r}; known: {', '.join(BUILTIN_MODELS)}")
    import pymeshlab

    p = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / BUILTIN_MODELS[name]
    if not p.is_file():
        raise MeshError(f"{name}: sample mesh {p} is missing from the installed pymeshlab")
    return p


def resolve_model(spec: str, base_dir: str | os.PathLike | None = None) -> Path:
    """A built-in name, or a path (relative paths are taken relative to ``base_dir``)."""
    if spec.startswith("pymeshlab:"):
        return builtin_model_path(spec)
    p = Path(os.path.expanduser(spec))
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    return p


@dataclass
class LoadReport:
    """What loading did to a file (``load_mesh_with_report``).

    ``repairs``: every change made to what the file holds, one sentence each (polygons
    triangulated, vertices merged or dropped, degenerate or duplicate faces dropped); empty when the
    file was taken as it is. ``notes``: facts about the accepted mesh that were *not* changed
    (boundary edges, components, non-manifold edges and vertices, zero-area faces). Both are plain
    strings, ready for a manifest (``to_dict``).
    """

    source: str
    path: str
    format: str
    repairs: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"source": self.source, "path": self.path, "format": self.format,
                "repairs": list(self.repairs), "notes": list(self.notes)}


def load_mesh(spec: str | os.PathLike, base_dir: str | os.PathLike | None = None,
              repair: bool = True) -> Mesh:
    """Load a PLY/OBJ/OFF/STL file or a built-in model as a :class:`Mesh`.

    The same as :func:`load_mesh_with_report` without the report: polygons are triangulated,
    unreferenced vertices dropped, duplicate vertices merged (an STL or a UV-seamed OBJ comes back
    as one connected surface), faces with a repeated corner and duplicate faces dropped. Any
    failure raises :class:`MeshError` with the file name and the problem.

    ``repair=False`` is the loading for **metrics** (``meshmark distortion``): the mesh as given,
    the way Metro and MEPP2 read the file. Polygons are still fan-triangulated, but the vertices
    and faces are otherwise exactly those of the file, in its order: unreferenced and coincident
    vertices, zero-area faces, faces with a repeated corner and duplicate faces are all kept. The
    only exceptions: STL, which stores every triangle with its own three corners, has its exactly
    coincident corners merged (the only reading in which the triangles share edges), and vertices
    with NaN/inf coordinates that no face uses are dropped. Files that cannot be read, NaN/inf or
    overflowing coordinates on a used vertex, files without faces and files whose every face has
    a repeated corner are refused as with ``repair=True``. The default (repairing) loading is the
    one for *embedding*.
    """
    return _load(spec, base_dir, notes=False, repair=repair)


def load_mesh_as_given(spec: str | os.PathLike, base_dir: str | os.PathLike | None = None) -> Mesh:
    """``load_mesh(spec, base_dir, repair=False)``: the mesh a metric measures (see there)."""
    return _load(spec, base_dir, notes=False, repair=False)


def load_mesh_with_report(spec: str | os.PathLike,
                          base_dir: str | os.PathLike | None = None,
                          repair: bool = True) -> tuple[Mesh, LoadReport]:
    """Load like :func:`load_mesh`; also return a :class:`LoadReport` of the repairs and notes.

    With ``repair=False`` (the loading for metrics, see :func:`load_mesh`) the only possible
    repairs are the triangulation of polygons, for STL the merge of coincident corners, and the
    removal of unused vertices with NaN/inf coordinates.

    The repairs, in the order they are made (``docs/reliability.md``):

    1. polygons (more than 3 corners) are triangulated as fans from their first corner;
    2. vertices no face uses are dropped (even with NaN/inf coordinates);
    3. vertices with exactly the coordinates of an earlier vertex are merged into it;
    4. faces with a repeated corner (after merging) are dropped;
    5. faces with the same three corners as an earlier face (any order) are dropped;
    6. vertices left unused by 4-5 are dropped.

    Refused with a :class:`MeshError` naming the file: missing, empty or unreadable files,
    unsupported suffixes, files that do not parse (garbage, truncated, a face with fewer than
    3 corners, an index out of range), NaN/inf coordinates on a vertex a face uses, coordinates
    beyond ``MAX_ABS_COORDINATE``, no faces (a point cloud), no faces left after the repairs.
    """
    return _load(spec, base_dir, notes=True, repair=repair)


def _load(spec, base_dir, notes: bool, repair: bool = True):
    spec = str(spec)
    path = resolve_model(spec, base_dir)
    name = spec if spec.startswith("pymeshlab:") else path.stem
    if not path.exists():
        raise MeshError(f"{path}: no such file")
    if not path.is_file():
        raise MeshError(f"{path}: not a regular file")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise MeshError(f"{path}: unsupported format {suffix!r} (use {', '.join(SUPPORTED_SUFFIXES)})")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MeshError(f"{path}: cannot read: {exc.strerror}") from None
    if not data:
        raise MeshError(f"{path}: the file is empty")
    if not data.strip():
        raise MeshError(f"{path}: the file holds only whitespace")
    report = LoadReport(spec, str(path), suffix.lstrip(".").upper())
    reader = {".obj": read_obj, ".off": read_off, ".ply": read_ply, ".stl": read_stl}[suffix]
    raw = reader(data, path)
    if raw.triangulated:
        report.repairs.append(raw.triangulated)
    if repair:
        vertices, faces = clean_arrays(raw.vertices, raw.faces, where=str(path), repairs=report.repairs)
    else:
        vertices, faces = as_given_arrays(raw.vertices, raw.faces, where=str(path),
                                          merge_coincident=suffix == ".stl", repairs=report.repairs)
    mesh = Mesh(vertices, faces, name)
    if notes:
        report.notes = describe_mesh(mesh)
        return mesh, report
    return mesh


def describe_mesh(mesh: Mesh) -> list[str]:
    """Facts about an accepted mesh that loading leaves as they are (the report's ``notes``).

    Boundary edges (one face), non-manifold edges (more than two faces), non-manifold vertices
    (the faces around the vertex form more than one fan), connected components (more than one),
    zero-area faces (area at most 1e-12 of the squared bounding-box diagonal).
    """
    from scipy.sparse.csgraph import connected_components

    f = mesh.faces
    m = len(f)
    notes = []
    # half-edges a -> b of corner i of face t; undirected key (min, max)
    pos_a = np.tile(np.arange(3), m)
    pos_b = (pos_a + 1) % 3
    face_of = np.repeat(np.arange(m), 3)
    a, b = f.ravel(), f[:, [1, 2, 0]].ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((hi, lo))
    key_lo, key_hi = lo[order], hi[order]
    same_next = (key_lo[1:] == key_lo[:-1]) & (key_hi[1:] == key_hi[:-1])
    starts = np.r_[True, ~same_next]
    group = np.cumsum(starts) - 1
    counts = np.bincount(group)
    n_boundary, n_nm_edge = int((counts == 1).sum()), int((counts > 2).sum())
    if n_boundary:
        notes.append(f"{plural(n_boundary, 'boundary edge')} (the surface is open)")
    if n_nm_edge:
        notes.append(f"{plural(n_nm_edge, 'non-manifold edge')} (more than two faces)")
    # non-manifold vertices: link the two corners at each end of consecutive faces on an edge
    corner = 3 * face_of + np.where(lo == a, pos_a, pos_b)  # corner of the edge's lower vertex
    corner_hi = 3 * face_of + np.where(lo == a, pos_b, pos_a)
    c_lo, c_hi = corner[order], corner_hi[order]
    i = np.flatnonzero(same_next)
    rows = np.r_[c_lo[i], c_hi[i]]
    cols = np.r_[c_lo[i + 1], c_hi[i + 1]]
    graph = sp.csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(3 * m, 3 * m))
    _, label = connected_components(graph, directed=False)
    pairs = np.unique(np.c_[f.ravel(), label], axis=0)
    fans = np.bincount(pairs[:, 0], minlength=mesh.n_vertices)
    n_nm_vertex = int((fans > 1).sum())
    if n_nm_vertex:
        notes.append(f"{plural(n_nm_vertex, 'non-manifold vertex', 'non-manifold vertices')} (the faces "
                     f"around it form several fans)")
    n_comp, _ = connected_components(mesh.vertex_adjacency, directed=False)
    if n_comp > 1:
        notes.append(f"{n_comp} connected components")
    tiny = mesh.face_areas <= 1e-12 * mesh.bbox_diagonal ** 2
    if tiny.any():
        notes.append(f"{plural(int(tiny.sum()), 'zero-area face')} (kept)")
    return notes


def save_mesh(mesh: Mesh, path: str | os.PathLike) -> Path:
    """Write ``mesh`` to ``path`` (format from the suffix), atomically (temp file + rename).

    Every format but STL keeps the float64 coordinates exactly (issue 16: trimesh's PLY exporter
    writes ``float`` properties, i.e. float32, which moved a watermark below the file's precision):

    - PLY: binary little-endian, ``property double x/y/z`` and ``list uchar int vertex_indices``
      (written here, not by trimesh);
    - OBJ / OFF: text with ``%.17g`` per coordinate, which round-trips every float64 exactly;
    - STL: binary STL stores float32 by definition (and no shared vertices); it is written by
      trimesh and a ``UserWarning`` says the coordinates were rounded to float32 when they were.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise MeshError(f"{path}: unsupported format {suffix!r} (use {', '.join(SUPPORTED_SUFFIXES)})")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        if suffix in (".off", ".obj"):
            write_text_mesh(mesh.vertices, mesh.faces, tmp, suffix)
        elif suffix == ".ply":
            tmp.write_bytes(ply_bytes(mesh.vertices, mesh.faces, mesh.name))
        else:
            warn_if_float32_rounds(mesh.vertices, path)
            data = mesh.to_trimesh().export(file_type="stl")
            tmp.write_bytes(data if isinstance(data, bytes) else data.encode())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
