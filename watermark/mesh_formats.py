"""Mesh file formats: PLY, OBJ, OFF and STL bytes to triangle arrays and back (``watermark.mesh``
loads, repairs and saves through these).

Readers return a :class:`RawMesh` (float64 vertices, int64 triangles, polygons fan-triangulated)
or raise :class:`~watermark.errors.MeshError` naming the file and the line; writers keep float64
exactly in PLY (``double`` properties), OBJ and OFF (``%.17g``); STL is float32 by definition.
"""
from __future__ import annotations

import gc
import itertools
import re
import struct
from dataclasses import dataclass
from pathlib import Path
import numpy as np

from .errors import MeshError


def plural(n: int, word: str, many: str | None = None) -> str:
    """'1 face', '2 faces'; ``many`` for an irregular plural ('vertex', 'vertices')."""
    return f"{n} {word}" if n == 1 else f"{n} {many or word + 's'}"


@dataclass
class RawMesh:
    """What a reader found: triangles (polygons already fan-triangulated), and the repair sentence
    saying so when the file had polygons."""

    vertices: np.ndarray
    faces: np.ndarray
    triangulated: str = ""


def _triangulated(n_faces: int, n_triangles: int, n_polygons: int | None) -> str:
    what = "polygon faces" if n_polygons is None else plural(n_polygons, "polygon face")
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


def read_obj(data: bytes, path: Path) -> RawMesh:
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
    return RawMesh(np.array(verts, dtype=np.float64).reshape(-1, 3), faces, triangulated)


def _no_faces(path: Path, n_vertices: int):
    if n_vertices:
        raise MeshError(f"{path}: {n_vertices} vertices but no faces (a point cloud is not a mesh)")
    raise MeshError(f"{path}: holds no vertices and no faces")


_OFF_KEYWORD = re.compile(r"^(ST)?C?N?(4)?(n)?OFF$")


def read_off(data: bytes, path: Path) -> RawMesh:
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
    return RawMesh(vertices, faces, triangulated)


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


def read_ply(data: bytes, path: Path) -> RawMesh:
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
        return RawMesh(v, f)
    return RawMesh(v, f, _triangulated(nf, len(f), None if sizes is None else int((sizes > 3).sum())))


def read_stl(data: bytes, path: Path) -> RawMesh:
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
    return RawMesh(v, f)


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
    f = np.asarray(loaded.faces).reshape(-1, 3).astype(np.int64)
    del loaded
    if len(f) > _COLLECT_FROM_FACES:
        # a Trimesh is a web of reference cycles (its visuals, caches and queries point back to it):
        # its colours and caches, about 0.3 GB a million vertices, would wait for the next full collection
        gc.collect()
    if f.size == 0:
        raise MeshError(f"{path}: the mesh has no faces (a point cloud is not a mesh)")
    return v, f


#: Collect the garbage after reading a file of more faces than this with trimesh (a full
#: collection takes about 0.1 s).
_COLLECT_FROM_FACES = 250_000


def write_text_mesh(v: np.ndarray, f: np.ndarray, path: Path, suffix: str) -> None:
    """OFF or OBJ text of vertices ``v`` and triangles ``f``; ``%.17g`` is the shortest fixed
    format that round-trips any float64."""
    with open(path, "w") as fh:
        if suffix == ".off":
            fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
            np.savetxt(fh, v, fmt="%.17g")
            np.savetxt(fh, np.c_[np.full(len(f), 3), f], fmt="%d")
        else:
            np.savetxt(fh, v, fmt="v %.17g %.17g %.17g")
            np.savetxt(fh, f + 1, fmt="f %d %d %d")


_PLY_FACE = np.dtype([("n", "u1"), ("idx", "<i4", (3,))])


def ply_bytes(v: np.ndarray, f: np.ndarray, where: str = "mesh") -> bytes:
    """Binary little-endian PLY with float64 (``double``) vertex properties and int32 indices."""
    if len(v) > np.iinfo(np.int32).max:
        raise MeshError(f"{where}: {len(v)} vertices do not fit PLY int32 indices")
    header = ("ply\nformat binary_little_endian 1.0\ncomment written by meshmark (float64 coordinates)\n"
              f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
              f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    faces = np.empty(len(f), dtype=_PLY_FACE)
    faces["n"] = 3
    faces["idx"] = f
    return header.encode("ascii") + v.astype("<f8").tobytes() + faces.tobytes()


def warn_if_float32_rounds(v: np.ndarray, path: Path) -> None:
    """STL only: refuse coordinates ``v`` float32 cannot hold (they would be written as inf), warn
    when rounding to float32 changes any coordinate."""
    import warnings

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
