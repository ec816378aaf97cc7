"""The ``Mesh`` value: a triangle mesh as two arrays, with loading, saving and validation.

``vertices`` is float64 (n, 3), ``faces`` is int64 (m, 3). Derived properties (face normals,
areas, vertex adjacency) are computed on first use and cached; a ``Mesh`` is never mutated in
place, attacks and methods return new ones.
"""
from __future__ import annotations

import functools
import itertools
import os
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .errors import MeshError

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


def _check_index_range(faces: np.ndarray, n_vertices: int, where: str) -> None:
    if faces.min() < 0 or faces.max() >= n_vertices:
        raise MeshError(f"{where}: face index out of range (min {faces.min()}, max {faces.max()}, "
                        f"{n_vertices} vertices)")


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


#: Coordinates beyond this magnitude are refused on load: squared distances would overflow float64.
MAX_ABS_COORDINATE = 1e150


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
    reader = {".obj": _read_obj, ".off": _read_off, ".ply": _read_ply, ".stl": _read_stl}[suffix]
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


@dataclass
class _Raw:
    """What a reader found: triangles (polygons already fan-triangulated), and the repair sentence
    saying so when the file had polygons."""

    vertices: np.ndarray
    faces: np.ndarray
    triangulated: str = ""


def _triangulated(n_faces: int, n_triangles: int, n_polygons: int | None) -> str:
    what = "polygon faces" if n_polygons is None else _plural(n_polygons, "polygon face")
    return (f"triangulated {what} (more than 3 corners) as fans from their first corner "
            f"({n_faces} faces became {n_triangles} triangles)")


def _decode_text(data: bytes, path: Path, fmt: str) -> str:
    if b"\x00" in data:
        raise MeshError(f"{path}: not a text {fmt} file (it holds binary data)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")  # comments in a legacy encoding; the numbers are ASCII


def _fan(face_lists: list[list[int]]) -> tuple[np.ndarray, str]:
    """Triangles from corner lists (fans from the first corner), and the repair sentence if any."""
    lengths = np.fromiter(map(len, face_lists), dtype=np.int64, count=len(face_lists))
    if (lengths == 3).all():
        return np.array(face_lists, dtype=np.int64).reshape(-1, 3), ""
    tris = []
    for idx in face_lists:
        tris.extend((idx[0], idx[j], idx[j + 1]) for j in range(1, len(idx) - 1))
    return np.array(tris, dtype=np.int64), _triangulated(len(face_lists), len(tris), int((lengths > 3).sum()))


def _check_indices(face_lists: list[list[int]], lines: list[int], n_vertices: int, path: Path, base: int):
    flat = np.fromiter(itertools.chain.from_iterable(face_lists), dtype=np.int64)
    bad = (flat < 0) | (flat >= n_vertices)
    if bad.any():
        lengths = np.fromiter(map(len, face_lists), dtype=np.int64, count=len(face_lists))
        k = int(np.searchsorted(np.cumsum(lengths), np.flatnonzero(bad)[0], side="right"))
        value = int(flat[np.flatnonzero(bad)[0]]) + base
        raise MeshError(
            f"{path}: line {lines[k]}: face index {value} is out of range: the file has {n_vertices} "
            f"vertices (indices {base}..{n_vertices - 1 + base})"
        )


def _read_obj(data: bytes, path: Path) -> _Raw:
    """Wavefront OBJ: ``v`` (first three numbers) and ``f`` (first index of each corner) only.

    Negative (relative) indices are resolved; texture, normal, group, material and line records
    are ignored. Strict: a vertex that is not numbers, a face corner that is not an index, an
    index 0 or out of range, a face with fewer than 3 corners raise :class:`MeshError`.
    """
    text = _decode_text(data, path, "OBJ")
    if "\\\n" in text:
        text = text.replace("\\\n", " ")  # line continuation
    verts: list[list[float]] = []
    face_lists: list[list[int]] = []
    face_lines: list[int] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if "#" in line:
            line = line[: line.index("#")]
        parts = line.split()
        if not parts:
            continue
        key = parts[0]
        if key == "v":
            try:
                xyz = [float(t) for t in parts[1:4]]
            except ValueError:
                raise MeshError(f"{path}: line {lineno}: vertex {line.strip()[:60]!r} is not three numbers") from None
            if len(xyz) < 3:
                raise MeshError(f"{path}: line {lineno}: a vertex with {len(xyz)} coordinates, 3 needed "
                                f"(truncated file?)")
            verts.append(xyz)
        elif key == "f":
            idx = []
            for t in parts[1:]:
                try:
                    i = int(t.split("/", 1)[0])
                except ValueError:
                    raise MeshError(f"{path}: line {lineno}: face corner {t[:30]!r} is not a vertex index") from None
                if i == 0:
                    raise MeshError(f"{path}: line {lineno}: face index 0 (OBJ indices start at 1)")
                idx.append(i - 1 if i > 0 else len(verts) + i)
            if len(idx) < 3:
                raise MeshError(f"{path}: line {lineno}: a face with {len(idx)} corners, 3 needed (truncated file?)")
            face_lists.append(idx)
            face_lines.append(lineno)
    if not face_lists:
        _no_faces(path, len(verts))
    _check_indices(face_lists, face_lines, len(verts), path, base=1)
    faces, triangulated = _fan(face_lists)
    return _Raw(np.array(verts, dtype=np.float64).reshape(-1, 3), faces, triangulated)


def _no_faces(path: Path, n_vertices: int):
    if n_vertices:
        raise MeshError(f"{path}: {n_vertices} vertices but no faces (a point cloud is not a mesh)")
    raise MeshError(f"{path}: holds no vertices and no faces")


_OFF_KEYWORD = re.compile(r"^(ST)?C?N?(4)?(n)?OFF$")


def _read_off(data: bytes, path: Path) -> _Raw:
    """ASCII OFF (also COFF/NOFF/STOFF...): first three numbers of a vertex line, polygons of any size.

    Strict about counts: fewer data lines than the header declares is a truncated file.
    """
    if data.lstrip()[:10].upper() == b"OFF BINARY":
        raise MeshError(f"{path}: binary OFF is not supported (convert it to ASCII OFF or PLY)")
    text = _decode_text(data, path, "OFF")
    lines = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if "#" in line:
            line = line[: line.index("#")]
        line = line.strip()
        if line:
            lines.append((lineno, line))
    if not lines:
        raise MeshError(f"{path}: holds no OFF header (only comments)")
    first = lines[0][1].split()
    m = _OFF_KEYWORD.match(first[0])
    if not m:
        raise MeshError(f"{path}: not an OFF file (it starts with {first[0][:20]!r}, expected 'OFF')")
    if m.group(2) or m.group(3):
        raise MeshError(f"{path}: {first[0]} (not 3-D) is not supported")
    counts, pos = first[1:], 1
    if counts and counts[0].upper() == "BINARY":
        raise MeshError(f"{path}: binary OFF is not supported (convert it to ASCII OFF or PLY)")
    if not counts:
        if len(lines) < 2:
            raise MeshError(f"{path}: truncated: no 'vertices faces edges' counts after the OFF header")
        counts, pos = lines[1][1].split(), 2
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (ValueError, IndexError):
        raise MeshError(f"{path}: line {lines[pos - 1][0]}: expected the counts 'vertices faces edges', "
                        f"got {' '.join(counts)[:40]!r}") from None
    if nv < 0 or nf < 0:
        raise MeshError(f"{path}: negative counts in the header ({nv} vertices, {nf} faces)")
    body = lines[pos:]
    if len(body) < nv + nf:
        raise MeshError(
            f"{path}: truncated: the header declares {nv} vertices and {nf} faces, the file holds "
            f"{min(len(body), nv)} vertex lines and {max(len(body) - nv, 0)} face lines"
        )
    if nf == 0:
        _no_faces(path, nv)
    vlines, flines = body[:nv], body[nv:nv + nf]
    tokens = " ".join(line for _, line in vlines).split()
    vertices = None
    if len(tokens) == 3 * nv:
        try:
            vertices = np.array(tokens, dtype=np.float64).reshape(nv, 3)
        except ValueError:
            vertices = None
    if vertices is None:  # extra columns (colours, normals) or an error: line by line
        rows = []
        for lineno, line in vlines:
            parts = line.split()
            try:
                xyz = [float(t) for t in parts[:3]]
            except ValueError:
                raise MeshError(f"{path}: line {lineno}: vertex {line[:60]!r} is not three numbers") from None
            if len(xyz) < 3:
                raise MeshError(f"{path}: line {lineno}: a vertex with {len(xyz)} coordinates, 3 needed")
            rows.append(xyz)
        vertices = np.array(rows, dtype=np.float64).reshape(-1, 3)
    face_lists, face_lines = [], []
    for lineno, line in flines:
        parts = line.split()
        try:
            k = int(parts[0])
            idx = [int(t) for t in parts[1:1 + k]]
        except ValueError:
            raise MeshError(f"{path}: line {lineno}: face {line[:60]!r} is not integers") from None
        if k < 3:
            raise MeshError(f"{path}: line {lineno}: a face with {k} corners, 3 needed")
        if len(idx) < k:
            raise MeshError(f"{path}: line {lineno}: the face declares {k} corners but lists {len(idx)} "
                            f"(truncated file?)")
        face_lists.append(idx)
        face_lines.append(lineno)
    _check_indices(face_lists, face_lines, nv, path, base=0)
    faces, triangulated = _fan(face_lists)
    return _Raw(vertices, faces, triangulated)


def _ply_header(data: bytes, path: Path):
    """(format, [(element, count, first property is a list)], offset of the body) of a PLY file."""
    if not data.startswith(b"ply"):
        raise MeshError(f"{path}: not a PLY file (it does not start with 'ply')")
    end = data.find(b"end_header")
    if end < 0:
        raise MeshError(f"{path}: truncated or corrupt PLY: the header has no 'end_header' line")
    nl = data.find(b"\n", end)
    body_at = len(data) if nl < 0 else nl + 1
    fmt, elements = None, []
    for line in data[:end].decode("latin-1").splitlines()[1:]:
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format" and len(parts) >= 2:
            fmt = parts[1]
        elif parts[0] == "element" and len(parts) >= 3:
            try:
                elements.append([parts[1], int(parts[2]), None])
            except ValueError:
                raise MeshError(f"{path}: corrupt PLY header: {line.strip()[:60]!r}") from None
        elif parts[0] == "property" and elements and elements[-1][2] is None:
            elements[-1][2] = len(parts) > 1 and parts[1] == "list"
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshError(f"{path}: corrupt PLY header: format {fmt!r} (ascii or binary_little/big_endian)")
    return fmt, elements, body_at


def _read_ply(data: bytes, path: Path) -> _Raw:
    """PLY (ASCII or binary) through trimesh, after checking the header against the body."""
    fmt, elements, body_at = _ply_header(data, path)
    counts = {name: count for name, count, _ in elements}
    nv, nf = counts.get("vertex", 0), counts.get("face", 0)
    if nf == 0:
        _no_faces(path, nv)
    sizes = None
    if fmt == "ascii":
        lines = [line for line in data[body_at:].decode("latin-1").splitlines() if line.strip()]
        total = sum(c for _, c, _ in elements)
        if len(lines) < total:
            raise MeshError(
                f"{path}: truncated: the header declares {nv} vertices and {nf} faces "
                f"({total} records), the file holds {len(lines)} data lines"
            )
        start = 0
        for name, count, first_is_list in elements:
            if name == "face":
                break
            start += count
        if first_is_list:
            sizes = np.zeros(nf, dtype=np.int64)
            for k, line in enumerate(lines[start:start + nf]):
                parts = line.split()
                try:
                    sizes[k] = int(parts[0])
                except ValueError:
                    raise MeshError(f"{path}: face record {k}: {line[:60]!r} is not integers") from None
                if sizes[k] < 3:
                    raise MeshError(f"{path}: face record {k}: a face with {sizes[k]} corners, 3 needed")
                if len(parts) < 1 + sizes[k]:
                    raise MeshError(f"{path}: face record {k}: declares {sizes[k]} corners but lists "
                                    f"{len(parts) - 1}")
    v, f = _read_with_trimesh(path)
    # ASCII: the triangles the face sizes make; binary: trimesh's count (polygons not counted)
    expected = len(f) if sizes is None else int((sizes - 2).sum())
    if len(f) != expected or len(f) < nf:
        raise MeshError(f"{path}: corrupt PLY: {nf} faces declared, {len(f)} triangles read "
                        f"(faces with fewer than 3 corners?)")
    if len(f) == nf:
        return _Raw(v, f)
    return _Raw(v, f, _triangulated(nf, len(f), None if sizes is None else int((sizes > 3).sum())))


def _read_stl(data: bytes, path: Path) -> _Raw:
    """Binary STL (size = 84 + 50 n) or ASCII STL (``solid`` ... ``endsolid``) through trimesh."""
    n = struct.unpack("<I", data[80:84])[0] if len(data) >= 84 else None
    if n is not None and len(data) == 84 + 50 * n:
        if n == 0:
            raise MeshError(f"{path}: binary STL with no triangles")
        expected = n
    elif data.lstrip()[:5].lower() == b"solid":
        text = _decode_text(data, path, "STL")
        words = [line.split(None, 1)[0].lower() for line in text.splitlines() if line.strip()]
        facets, corners = words.count("facet"), words.count("vertex")
        if "endsolid" not in words:
            raise MeshError(f"{path}: truncated ASCII STL: no 'endsolid' line")
        if facets == 0:
            raise MeshError(f"{path}: ASCII STL with no facets")
        if corners != 3 * facets:
            raise MeshError(f"{path}: corrupt ASCII STL: {facets} facets but {corners} vertex lines (3 each needed)")
        expected = facets
    else:
        size = "" if n is None else f" (its header declares {n} triangles: {84 + 50 * n} bytes, not {len(data)})"
        raise MeshError(f"{path}: not an STL file, or a truncated one: not ASCII (no 'solid' at the start) "
                        f"and not binary{size}")
    v, f = _read_with_trimesh(path)
    if len(f) != expected:
        raise MeshError(f"{path}: corrupt STL: {expected} facets declared, {len(f)} triangles read")
    return _Raw(v, f)


def _read_with_trimesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    try:
        loaded = trimesh.load(str(path), process=False, force="mesh", skip_materials=True)
    except Exception as exc:  # trimesh raises many types on garbage input
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise MeshError(f"{path}: cannot be read as {path.suffix.lstrip('.').upper()} "
                        f"(corrupt or truncated?): {msg}") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{path}: holds no triangle mesh")
    v = np.asarray(loaded.vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(loaded.faces).reshape(-1, 3)
    if f.size == 0:
        raise MeshError(f"{path}: the mesh has no faces (a point cloud is not a mesh)")
    return v, f.astype(np.int64)


def _plural(n: int, word: str, many: str | None = None) -> str:
    """'1 face', '2 faces'; ``many`` for an irregular plural ('vertex', 'vertices')."""
    return f"{n} {word}" if n == 1 else f"{n} {many or word + 's'}"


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
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    _check_shapes(vertices, faces, where)
    if len(faces) == 0:
        raise MeshError(f"{where}: the mesh has no faces (a point cloud is not a mesh)")
    _check_index_range(faces, len(vertices), where)
    # 1. vertices no face uses (whatever their coordinates)
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    if not used.all():
        finite = np.isfinite(vertices).all(axis=1)
        n_bad = int((~used & ~finite).sum())
        vertices, faces = _drop_unused(vertices, faces, used)
        log.append(f"dropped {_plural(int((~used).sum()), 'vertex', 'vertices')} that no face uses"
                   + (f" ({n_bad} with NaN/inf coordinates)" if n_bad else ""))
    # 2. coordinates a face uses must be finite and not overflow when squared
    if not np.isfinite(vertices).all():
        bad = np.flatnonzero(~np.isfinite(vertices).all(axis=1))
        raise MeshError(f"{where}: NaN or infinite coordinates on {_plural(len(bad), 'vertex', 'vertices')} "
                        f"used by faces (first: {vertices[bad[0]].tolist()})")
    big = float(np.abs(vertices).max())
    if big > MAX_ABS_COORDINATE:
        raise MeshError(f"{where}: coordinates up to {big:.3g} exceed {MAX_ABS_COORDINATE:g} "
                        f"(squared distances would overflow)")
    # 3. merge vertices with identical coordinates (keep the first occurrence's order)
    vertices, faces, n_merged = merge_coincident_vertices(vertices, faces)
    if n_merged:
        log.append(f"merged {_plural(n_merged, 'vertex', 'vertices')} into an earlier "
                   f"vertex with the same coordinates")
    # 4. faces with a repeated corner (not triangles; merging can create them)
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    n_dropped = 0
    if repeated.any():
        faces = faces[~repeated]
        n_dropped += int(repeated.sum())
        log.append(f"dropped {_plural(int(repeated.sum()), 'degenerate face')} with a repeated corner")
    # 5. duplicate faces: the same three corners as an earlier face, in any order or orientation
    if len(faces):
        _, first_idx = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
        if len(first_idx) < len(faces):
            keep = np.zeros(len(faces), dtype=bool)
            keep[first_idx] = True
            log.append(f"dropped {_plural(len(faces) - len(first_idx), 'duplicate face')} (the same corners "
                       f"as an earlier face)")
            n_dropped += len(faces) - len(first_idx)
            faces = faces[keep]
    if len(faces) == 0:
        raise MeshError(f"{where}: no faces left after dropping {n_dropped} degenerate or duplicate faces")
    # 6. vertices the dropped faces leave unused
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    if not used.all():
        log.append(f"dropped {_plural(int((~used).sum()), 'vertex', 'vertices')} left unused by the "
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
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    _check_shapes(vertices, faces, where)
    if len(faces) == 0:
        raise MeshError(f"{where}: the mesh has no faces (a point cloud is not a mesh)")
    _check_index_range(faces, len(vertices), where)
    if not np.isfinite(vertices).all():
        used = np.zeros(len(vertices), dtype=bool)
        used[faces.ravel()] = True
        finite = np.isfinite(vertices).all(axis=1)
        bad = np.flatnonzero(~finite & used)
        if len(bad):
            raise MeshError(f"{where}: NaN or infinite coordinates on {_plural(len(bad), 'vertex', 'vertices')} "
                            f"used by faces (first: {vertices[bad[0]].tolist()})")
        # unusable and unused: the only vertices the metric loading drops
        vertices, faces = _drop_unused(vertices, faces, finite)
        log.append(f"dropped {_plural(int((~finite).sum()), 'vertex', 'vertices')} with NaN/inf "
                   f"coordinates that no face uses")
    rep = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    if rep.all():  # the repairing loader refuses this too: keep its message
        raise MeshError(f"{where}: no faces left after dropping {len(faces)} degenerate or duplicate faces "
                        f"(every face has a repeated corner: no surface to measure)")
    big = float(np.abs(vertices).max())
    if big > MAX_ABS_COORDINATE:
        raise MeshError(f"{where}: coordinates up to {big:.3g} exceed {MAX_ABS_COORDINATE:g} "
                        f"(squared distances would overflow)")
    if merge_coincident:
        vertices, faces, n_merged = merge_coincident_vertices(vertices, faces)
        if n_merged:
            log.append(f"merged {_plural(n_merged, 'coincident STL corner')} "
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
        notes.append(f"{_plural(n_boundary, 'boundary edge')} (the surface is open)")
    if n_nm_edge:
        notes.append(f"{_plural(n_nm_edge, 'non-manifold edge')} (more than two faces)")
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
        notes.append(f"{_plural(n_nm_vertex, 'non-manifold vertex', 'non-manifold vertices')} (the faces "
                     f"around it form several fans)")
    n_comp, _ = connected_components(mesh.vertex_adjacency, directed=False)
    if n_comp > 1:
        notes.append(f"{n_comp} connected components")
    tiny = mesh.face_areas <= 1e-12 * mesh.bbox_diagonal ** 2
    if tiny.any():
        notes.append(f"{_plural(int(tiny.sum()), 'zero-area face')} (kept)")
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
            _write_text_mesh(mesh, tmp, suffix)
        elif suffix == ".ply":
            tmp.write_bytes(_ply_bytes(mesh))
        else:
            _warn_if_float32_rounds(mesh, path)
            data = mesh.to_trimesh().export(file_type="stl")
            tmp.write_bytes(data if isinstance(data, bytes) else data.encode())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _write_text_mesh(mesh: Mesh, path: Path, suffix: str) -> None:
    """OFF or OBJ text; ``%.17g`` is the shortest fixed format that round-trips any float64."""
    v, f = mesh.vertices, mesh.faces
    with open(path, "w") as fh:
        if suffix == ".off":
            fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
            np.savetxt(fh, v, fmt="%.17g")
            np.savetxt(fh, np.c_[np.full(len(f), 3), f], fmt="%d")
        else:
            np.savetxt(fh, v, fmt="v %.17g %.17g %.17g")
            np.savetxt(fh, f + 1, fmt="f %d %d %d")


_PLY_FACE = np.dtype([("n", "u1"), ("idx", "<i4", (3,))])


def _ply_bytes(mesh: Mesh) -> bytes:
    """Binary little-endian PLY with float64 (``double``) vertex properties and int32 indices."""
    v, f = mesh.vertices, mesh.faces
    if len(v) > np.iinfo(np.int32).max:
        raise MeshError(f"{mesh.name}: {len(v)} vertices do not fit PLY int32 indices")
    header = ("ply\nformat binary_little_endian 1.0\ncomment written by meshmark (float64 coordinates)\n"
              f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
              f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    faces = np.empty(len(f), dtype=_PLY_FACE)
    faces["n"] = 3
    faces["idx"] = f
    return header.encode("ascii") + v.astype("<f8").tobytes() + faces.tobytes()


def _warn_if_float32_rounds(mesh: Mesh, path: Path) -> None:
    """STL only: refuse coordinates float32 cannot hold (they would be written as inf), warn when
    rounding to float32 changes any coordinate."""
    import warnings

    v = mesh.vertices
    big, top = float(np.abs(v).max()), float(np.finfo(np.float32).max)
    if big > top:
        raise MeshError(f"{path}: coordinates up to {big:.3g} exceed float32's range ({top:.3g}), which is "
                        f"all STL stores; use PLY, OBJ or OFF")
    v32 = v.astype(np.float32).astype(np.float64)
    moved = v32 != v
    if moved.any():
        warnings.warn(f"{path}: STL stores float32: {int(moved.any(axis=1).sum())} of {len(v)} vertices were "
                      f"rounded (largest change {float(np.abs(v32 - v).max()):.3g}); "
                      f"use PLY, OBJ or OFF to keep float64", UserWarning, stacklevel=3)
